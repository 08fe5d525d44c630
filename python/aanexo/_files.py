"""Reading the text files users hand us, with one-line errors that name the file."""

from __future__ import annotations

import os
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
