"""The one base of every user-facing error.

A :class:`AanexoError` is a mistake in what the user gave (a file, an argument, a rig that must
not start): its message is one line naming what was wrong, and the command line prints it and
exits with status 2. The base lives in the compiled module, so the engine's own errors
(:class:`~aanexo._core.ModelError`, :class:`~aanexo._core.FisError`) are ones too.
"""

from aanexo._core import AanexoError, FisError, ModelError

__all__ = ["AanexoError", "FisError", "ModelError"]
