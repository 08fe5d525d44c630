"""Reading and writing plain numeric CSV tables, with errors that name the file, row and column."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from aanexo.errors import AanexoError


class TableError(AanexoError):
    """A CSV file that cannot be used: the message names the file, row and column."""


def read_csv_columns(path: str | os.PathLike, names: list[str]) -> dict[str, np.ndarray]:
    """The named numeric columns of a CSV file with a header row."""
    p = Path(path)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise TableError(f"{p}: no such file") from None
    except (IsADirectoryError, UnicodeDecodeError):
        raise TableError(f"{p}: not a CSV text file") from None
    if not rows:
        raise TableError(f"{p}: empty file, expected a header row")
    header = [h.strip() for h in rows[0]]
    missing = [n for n in names if n not in header]
    if missing:
        raise TableError(
            f"{p}: no column {', '.join(repr(m) for m in missing)} (columns: {', '.join(header)})"
        )
    index = {n: header.index(n) for n in names}
    out = {n: np.empty(len(rows) - 1) for n in names}
    for r, row in enumerate(rows[1:], start=2):
        for n, c in index.items():
            try:
                out[n][r - 2] = float(row[c])
            except (IndexError, ValueError):
                cell = row[c] if c < len(row) else ""
                raise TableError(f"{p}: row {r}, column '{n}': '{cell}' is not a number") from None
    return out


def write_csv(path: str | os.PathLike, columns: dict[str, np.ndarray]) -> None:
    """Write equal-length columns with a header row; floats at full precision."""
    names = list(columns)
    data = [np.asarray(columns[n]) for n in names]
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*data, strict=True):
            w.writerow(
                [repr(float(v)) if isinstance(v, float | np.floating) else str(v) for v in row]
            )
