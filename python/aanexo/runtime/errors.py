"""The runtime's user-facing errors (one line each, exit status 2 from the command line)."""

from aanexo.errors import AanexoError


class RigError(AanexoError):
    """A rig file that cannot be used: the message names the file and the field."""


class SessionError(AanexoError):
    """A session that must not start: one line per problem; no torque was sent."""


class SubjectError(RigError):
    """A subject file (the person's own limits) that cannot be used: the message names the file
    and the field. A :class:`RigError`, so the command line gives it exit status 2."""
