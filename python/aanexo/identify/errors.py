"""The identification's user-facing error (one line, exit status 2 from the command line)."""

from aanexo.errors import AanexoError


class IdentifyError(AanexoError):
    """Data or settings the identification cannot use: the message names the file and why."""
