"""sEMG recordings from files: CSV (plain, or Delsys Trigno exports), EDF/BDF, C3D analog data."""

from __future__ import annotations

import csv
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aanexo.errors import AanexoError


class RecordingError(AanexoError):
    """A recording that cannot be loaded: the message names the file and what is wrong."""


def channel_index(channels: list[str], which: str | int, source: str) -> int:
    """The index of a channel given by index, exact name, or a unique part of its name
    (case-insensitive); a :class:`RecordingError` naming ``source`` otherwise."""
    if isinstance(which, int | np.integer):
        if not 0 <= which < len(channels):
            raise RecordingError(f"{source}: channel {which} out of range (0..{len(channels) - 1})")
        return int(which)
    s = str(which)
    if s.isdigit() and s not in channels:
        return channel_index(channels, int(s), source)
    if s in channels:
        return channels.index(s)
    hits = [k for k, c in enumerate(channels) if s.lower() in c.lower()]
    if len(hits) == 1:
        return hits[0]
    what = "matches several channels" if hits else "is not a channel"
    raise RecordingError(f"{source}: '{s}' {what} (channels: {', '.join(channels)})")


@dataclass
class Recording:
    """Samples of shape ``(n, channels)`` at ``fs`` Hz, with channel names and units."""

    samples: np.ndarray
    fs: float
    channels: list[str]
    units: list[str]
    timestamps: np.ndarray | None = None
    source: str = ""
    notes: list[str] = field(default_factory=list)
    #: Per channel, the ``(low, high)`` range the format states (EDF/BDF physical minimum and
    #: maximum, C3D analog range), or None: the amplifier's rails, for the clipping check.
    rails: list[tuple[float, float] | None] | None = None

    @property
    def n_samples(self) -> int:
        return self.samples.shape[0]

    @property
    def duration(self) -> float:
        return self.n_samples / self.fs

    @property
    def t(self) -> np.ndarray:
        return (
            self.timestamps if self.timestamps is not None else np.arange(self.n_samples) / self.fs
        )

    def channel_index(self, which: str | int) -> int:
        """A channel by index, exact name, or a unique part of its name (case-insensitive)."""
        return channel_index(self.channels, which, self.source)

    def select(self, which: str | int) -> Recording:
        """The recording of one channel."""
        k = self.channel_index(which)
        return Recording(
            self.samples[:, [k]],
            self.fs,
            [self.channels[k]],
            [self.units[k]],
            self.timestamps,
            self.source,
            list(self.notes),
            None if self.rails is None else [self.rails[k]],
        )

    def rails_of(self, which: str | int = 0) -> tuple[float, float] | None:
        """The stated range of one channel, if the format gives one."""
        return None if self.rails is None else self.rails[self.channel_index(which)]

    def signal(self, which: str | int = 0) -> np.ndarray:
        return self.samples[:, self.channel_index(which)]


_TIME = re.compile(r"^(x\s*\[s\]|time|t|timestamp|time\s*[\[(]s[\])]|time_s|seconds)$", re.I)
_UNIT = re.compile(r"[\[(]\s*(µV|uV|mV|V|g|%)\s*[\])]")


def _unit_of(name: str) -> str:
    m = _UNIT.search(name)
    return m.group(1).replace("uV", "µV") if m else ""


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _rate_from_time(t: np.ndarray, source: str, column: str) -> float:
    if len(t) < 3:
        raise RecordingError(f"{source}: column '{column}' has too few samples to tell the rate")
    dt = np.diff(t)
    step = float(np.median(dt))
    if not step > 0:
        raise RecordingError(f"{source}: column '{column}' does not increase")
    if np.abs(dt - step).max() > 0.05 * step:
        raise RecordingError(
            f"{source}: inconsistent rate in column '{column}': time steps range from "
            f"{dt.min():.6g} to {dt.max():.6g} s"
        )
    # The mean step over the whole column: exported times are rounded, a single step is not.
    return (len(t) - 1) / float(t[-1] - t[0])


def _check_rate(found: float, given: float | None, source: str) -> float:
    if given is None:
        return found
    if abs(found - given) > 0.01 * given:
        raise RecordingError(
            f"{source}: the file's rate is {found:.6g} Hz but fs = {given:.6g} Hz was given"
        )
    return float(given)


def _load_csv(p: Path, fs: float | None) -> Recording:
    try:
        with p.open(newline="", encoding="utf-8-sig") as fh:
            rows = [r for r in csv.reader(fh)]
    except UnicodeDecodeError:
        raise RecordingError(f"{p}: not a text CSV file") from None
    # The header is the last row before the first fully numeric row (Delsys exports put
    # application, date and sensor lines above it).
    start = None
    for k in range(1, len(rows)):
        cells = [c.strip() for c in rows[k]]
        if cells and any(cells) and all(_is_number(c) for c in cells if c):
            start = k
            break
    if start is None:
        raise RecordingError(f"{p}: no numeric data rows under a header row")
    header = [h.strip() for h in rows[start - 1]]
    notes = [",".join(r).strip(", ") for r in rows[: start - 1] if any(c.strip() for c in r)]
    data = rows[start:]
    ncol = len(header)
    table = np.full((len(data), ncol), np.nan)
    last = np.full(ncol, -1)
    for r, row in enumerate(data):
        for c in range(min(ncol, len(row))):
            cell = row[c].strip()
            if cell == "":
                continue
            try:
                table[r, c] = float(cell)
            except ValueError:
                raise RecordingError(
                    f"{p}: row {start + r + 1}, column '{header[c]}': '{cell}' is not a number"
                ) from None
            last[c] = r
    time_cols = [c for c, h in enumerate(header) if _TIME.match(h)]
    chans = [c for c in range(ncol) if c not in time_cols and header[c] != "" and last[c] >= 0]
    if not chans:
        raise RecordingError(f"{p}: no signal columns (header: {', '.join(header)})")

    def time_of(c: int) -> int | None:
        before = [t for t in time_cols if t < c]
        return before[-1] if before else (time_cols[0] if time_cols else None)

    # Keep the channels sampled like the first: same length and the same times (Delsys exports
    # repeat the time column before each sensor's column).
    tcol = time_of(chans[0])
    n = int(last[chans[0]]) + 1

    def same_clock(c: int) -> bool:
        tc = time_of(c)
        if int(last[c]) + 1 != n:
            return False
        return tc == tcol or np.array_equal(table[:n, tc], table[:n, tcol], equal_nan=True)

    chosen = [c for c in chans if same_clock(c)]
    skipped = [header[c] for c in chans if c not in chosen]
    if skipped:
        notes.append(f"skipped channels at another rate or length: {', '.join(skipped)}")
    samples = table[:n, chosen]
    timestamps = None
    if tcol is not None:
        timestamps = table[:n, tcol]
        rate = _check_rate(_rate_from_time(timestamps, str(p), header[tcol]), fs, str(p))
    elif fs is not None:
        rate = float(fs)
    else:
        raise RecordingError(f"{p}: no time column; give the sampling rate (fs= or --fs)")
    return Recording(
        samples,
        rate,
        [header[c] for c in chosen],
        [_unit_of(header[c]) for c in chosen],
        timestamps,
        str(p),
        notes,
    )


def _load_edf(p: Path, fs: float | None) -> Recording:
    with p.open("rb") as fh:
        head = fh.read(8)
    is_bdf = head == b"\xffBIOSEMI"
    if not (is_bdf or head == b"0       "):
        raise RecordingError(f"{p}: not an EDF or BDF file (its header starts {head!r})")
    import pyedflib

    try:
        f = pyedflib.EdfReader(str(p))
    except OSError as e:
        raise RecordingError(f"{p}: cannot read as EDF/BDF ({e})") from None
    try:
        labels = [s.strip() for s in f.getSignalLabels()]
        rates = [float(f.getSampleFrequency(k)) for k in range(f.signals_in_file)]
        units = [f.getPhysicalDimension(k).strip() for k in range(f.signals_in_file)]
        chosen = [k for k in range(len(labels)) if rates[k] == rates[0]]
        samples = np.column_stack([f.readSignal(k) for k in chosen])
        ranges = [(f.getPhysicalMinimum(k), f.getPhysicalMaximum(k)) for k in chosen]
    finally:
        f.close()
    rails = [(min(a, b), max(a, b)) if a != b else None for a, b in ranges]
    notes = []
    if len(chosen) < len(labels):
        others = [labels[k] for k in range(len(labels)) if k not in chosen]
        notes.append(f"skipped channels at another rate: {', '.join(others)}")
    rate = _check_rate(rates[0], fs, str(p))
    return Recording(
        samples,
        rate,
        [labels[k] for k in chosen],
        [units[k] for k in chosen],
        None,
        str(p),
        notes,
        rails,
    )


def _load_c3d(p: Path, fs: float | None) -> Recording:
    with p.open("rb") as fh:
        head = fh.read(2)
    if len(head) < 2 or head[1] != 0x50:
        raise RecordingError(f"{p}: not a C3D file (no C3D header)")
    import ezc3d

    try:
        c = ezc3d.c3d(str(p))
    except Exception as e:  # ezc3d raises plain exceptions for damaged files
        raise RecordingError(f"{p}: cannot read as C3D ({e})") from None
    analogs = np.asarray(c["data"]["analogs"])
    if analogs.size == 0:
        raise RecordingError(f"{p}: the C3D file has no analog channels")
    samples = analogs[0].T.astype(float)
    params = c["parameters"]["ANALOG"]
    labels = [str(s).strip() for s in params["LABELS"]["value"]]
    units = [str(s).strip() for s in params.get("UNITS", {}).get("value", [""] * len(labels))]
    units += [""] * (len(labels) - len(units))
    rate = _check_rate(float(c["header"]["analogs"]["frame_rate"]), fs, str(p))
    rails = _c3d_rails(params, len(labels))
    return Recording(samples, rate, labels, units[: len(labels)], None, str(p), [], rails)


def _c3d_rails(params: dict, n: int) -> list[tuple[float, float] | None] | None:
    """The converter's range in physical units: ANALOG:BITS (and FORMAT, SIGNED by default)
    give the raw range, and the value is ``(raw - OFFSET) * SCALE * GEN_SCALE``, as ezc3d
    scales it. None when the file does not state BITS."""

    def values(key: str, default: float) -> list[float]:
        v = np.atleast_1d(np.asarray(params.get(key, {}).get("value", [default]), dtype=float))
        return list(np.resize(v, n)) if v.size else [default] * n

    try:
        bits = int(values("BITS", 0)[0])
        fmt = list(params.get("FORMAT", {}).get("value", [])) or ["SIGNED"]
        unsigned = str(fmt[0]).strip().upper() == "UNSIGNED"
        gen = values("GEN_SCALE", 1.0)[0]
        scale, offset = values("SCALE", 1.0), values("OFFSET", 0.0)
    except (TypeError, ValueError):
        return None
    if not 1 < bits <= 32:
        return None
    lo, hi = (0, 2**bits - 1) if unsigned else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
    out: list[tuple[float, float] | None] = []
    for sc, off in zip(scale, offset, strict=True):
        a, b = float((lo - off) * sc * gen), float((hi - off) * sc * gen)
        out.append((min(a, b), max(a, b)) if a != b else None)
    return out


def _load_xdf(p: Path, fs: float | None, stream: str | None = None) -> Recording:
    """An XDF file recorded by LabRecorder: the stream named ``stream`` (its name or type), or
    the one of type EMG, or the only one."""
    import pyxdf

    try:
        streams, _ = pyxdf.load_xdf(str(p))
    except Exception as e:  # noqa: BLE001 - pyxdf raises many kinds for a damaged file
        raise RecordingError(f"{p}: cannot read as XDF ({e})") from None

    def first(info, key, default=""):
        v = info.get(key, [default])
        return v[0] if isinstance(v, list) and v else default

    def describe(s):
        return f"{first(s['info'], 'name')} (type {first(s['info'], 'type')})"

    numeric = [s for s in streams if np.asarray(s["time_series"]).dtype.kind in "fiu"]
    if stream is not None:
        hits = [
            s for s in numeric if stream in (first(s["info"], "name"), first(s["info"], "type"))
        ]
    else:
        hits = [s for s in numeric if first(s["info"], "type").lower() == "emg"] or (
            numeric if len(numeric) == 1 else []
        )
    if len(hits) != 1:
        what = f"'{stream}'" if stream else "an EMG stream"
        raise RecordingError(
            f"{p}: {'no' if not hits else 'more than one'} {what} "
            f"(streams: {', '.join(describe(s) for s in streams) or 'none'})"
        )
    s = hits[0]
    info = s["info"]
    x = np.asarray(s["time_series"], dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    labels = [f"ch{k + 1}" for k in range(x.shape[1])]
    units = [""] * x.shape[1]
    rails: list[tuple[float, float] | None] | None = None
    try:
        chans = info["desc"][0]["channels"][0]["channel"]
        labels = [c.get("label", [labels[k]])[0] for k, c in enumerate(chans)][: x.shape[1]]
        units = [c.get("unit", [""])[0] for c in chans][: x.shape[1]]
        rails = [_xdf_rails(c) for c in chans][: x.shape[1]]
        rails = rails if any(rails) and len(rails) == x.shape[1] else None
    except (KeyError, IndexError, TypeError):
        pass
    rate = _check_rate(float(first(info, "nominal_srate", "0")), fs, str(p))
    stamps = np.asarray(s["time_stamps"], dtype=float)
    t = stamps - stamps[0] if len(stamps) else None
    return Recording(x, rate, labels, units, t, str(p), [f"stream {describe(s)}"], rails)


def _xdf_rails(chan: dict) -> tuple[float, float] | None:
    """A channel's ``physical_min`` / ``physical_max`` (as ``aanexo.emg.lsl.channel_rails``)."""
    try:
        lo, hi = float(chan["physical_min"][0]), float(chan["physical_max"][0])
    except (KeyError, IndexError, TypeError, ValueError):
        return None
    return (lo, hi) if lo < hi else None


LOADERS = {
    ".csv": _load_csv,
    ".xdf": _load_xdf,
    ".txt": _load_csv,
    ".edf": _load_edf,
    ".bdf": _load_edf,
    ".c3d": _load_c3d,
}


def load(
    path: str | os.PathLike,
    channel: str | int | None = None,
    fs: float | None = None,
    stream: str | None = None,
) -> Recording:
    """Load an sEMG recording: CSV (a time column, or give ``fs``; one column per channel; Delsys
    Trigno exports), EDF/BDF, C3D analog channels, or an XDF file from LabRecorder (``stream``
    names the stream by name or type; by default the EMG one). ``channel`` keeps one channel
    (index, name or a unique part of it)."""
    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: no such file")
    if p.is_dir():
        raise RecordingError(f"{p}: is a directory, expected a recording")
    loader = LOADERS.get(p.suffix.lower())
    if loader is None:
        raise RecordingError(
            f"{p}: unknown recording type '{p.suffix}' (expected one of: {', '.join(LOADERS)})"
        )
    if fs is not None and not (np.isfinite(fs) and fs > 0):
        raise RecordingError(f"fs: must be a positive rate in Hz, got {fs}")
    rec = loader(p, fs, stream) if loader is _load_xdf else loader(p, fs)
    return rec.select(channel) if channel is not None else rec
