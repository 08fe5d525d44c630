"""Reading the text files users hand us, with one-line errors that name the file."""

from __future__ import annotations

import math
import os
import tomllib
from importlib import resources
from pathlib import Path


def read_text(path: str | os.PathLike, error: type[Exception], what: str) -> str:
    """The file's text, or ``error("PATH: why")`` for a missing file, a folder, a binary file or
    an unreadable one; ``what`` names what was expected (``"a model file"``)."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{p}: no such file") from None
    except IsADirectoryError:
        raise error(f"{p}: is a directory, expected {what}") from None
    except UnicodeDecodeError:
        raise error(f"{p}: not a text file") from None
    except OSError as e:
        raise error(f"{p}: cannot read ({e.strerror})") from None


def read_toml(
    path: str | os.PathLike,
    bundled: tuple[str, ...],
    folder: str,
    error: type[Exception],
    what: str,
) -> tuple[str, str]:
    """``(text, source)`` of a ``.toml`` file, or of a file bundled in ``aanexo/data/FOLDER``
    by one of the ``bundled`` names; ``error`` in one line naming the file otherwise."""
    if str(path) in bundled:
        res = resources.files("aanexo.data").joinpath(folder, f"{path}.toml")
        return res.read_text("utf-8"), str(path)
    p = Path(path)
    if p.suffix.lower() != ".toml":
        raise error(f"{p}: expected a .toml {what}")
    return read_text(p, error, f"a {what}"), str(p)


def parse_toml(text: str, source: str, error: type[Exception]) -> dict:
    """The TOML document, or ``error("SOURCE: invalid TOML: why")``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{source}: invalid TOML: {e}") from None


def finite(v, where: str, error: type[Exception]) -> float:
    """``v`` as a finite float (a TOML integer may be too large for one), or ``error``."""
    try:
        x = float(v)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise error(f"{where}: must be finite, got {v}")
    return x
