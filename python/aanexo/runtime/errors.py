"""The runtime's user-facing errors (one line each, exit status 2 from the command line)."""


class RigError(ValueError):
    """A rig file that cannot be used: the message names the file and the field."""


class SessionError(ValueError):
    """A session that must not start: one line per problem; no torque was sent."""
