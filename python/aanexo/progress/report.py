"""``aanexo subject report``: is the patient getting better? One subject's sessions, read from
their logs, as a per-session table, trend figures with each session's spread, and a short text
of what changed since the first session and since the previous one, against the
session-to-session noise (docs/progress.md).

:func:`report` does it all: :func:`collect` the logs (folders read whole), :func:`check_subject`
(every log has a subject id and a start time, and one subject's; read from the logs' metadata
before any of them is read whole), :func:`read` each log (:func:`aanexo.progress.metrics.measure`),
then the tables (CSV and Parquet), the figures (PNG), ``report.md`` and a self-contained
``report.html``.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from aanexo.errors import AanexoError
from aanexo.progress.figures import figures
from aanexo.progress.metrics import (
    COLUMNS,
    MOVEMENT_COLUMNS,
    Session,
    measure,
    parse_started,
)
from aanexo.progress.series import as_number, aware, trends
from aanexo.progress.text import document
from aanexo.progress.trend import PAIR_THRESHOLD, Trend


class ProgressError(AanexoError):
    """Sessions that cannot make one subject's report: one line, exit status 2."""


@dataclass
class Written:
    """What :func:`report` wrote, and the numbers it found."""

    out: Path
    markdown: Path
    html: Path
    tables: list[Path]
    figures: list[Path]
    sessions: list[Session]
    trends: dict[str, Trend | None]


def collect(items: Sequence[str | Path]) -> list[Path]:
    """The session logs named: files as given, folders read whole (every ``.mcap`` in them and
    their subfolders); each once."""
    if not items:
        raise ProgressError("no sessions given: name .mcap session logs or folders of them")
    out: list[Path] = []
    seen: set[Path] = set()
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(x for x in p.rglob("*.mcap") if x.is_file())
            if not found:
                raise ProgressError(f"{p}: no .mcap session logs in this folder")
        elif p.is_file():
            found = [p]
        else:
            raise ProgressError(f"{p}: no such file or folder")
        for f in found:
            key = f.resolve()
            if key not in seen:
                seen.add(key)
                out.append(f)
    return out


def check_subject(paths: list[Path], subject: str | None = None) -> str:
    """The one subject whose sessions these are, from the logs' metadata; refuses (one line)
    logs without a subject id or a start time, and the sessions of another subject, naming them.
    ``subject``: whose sessions to expect (default: the subject of most of them)."""
    from aanexo.runtime.review import metadata

    ids: dict[Path, str] = {}
    missing = []
    for p in paths:
        meta = metadata(p)
        sid = str(meta.get("subject_id", "")).strip()
        if not sid:
            missing.append(p)
        else:
            ids[p] = sid
            parse_started(meta.get("started"), p)  # a session without a date cannot be placed
    if missing:
        raise ProgressError(
            f"{_names(missing)}: no subject id in the log (recorded without --subject "
            "SUBJECT.toml): a session of nobody's cannot go into a subject's report"
        )
    counts = Counter(ids.values())
    if subject is None:
        # The subject of most sessions; on a tie, of the first session named.
        top = max(counts.values())
        subject = next(s for s in ids.values() if counts[s] == top)
    foreign = [p for p, s in ids.items() if s != subject]
    if foreign:
        others = sorted({ids[p] for p in foreign})
        mine = len(paths) - len(foreign)
        raise ProgressError(
            f"{_names(foreign)}: subject {', '.join(others)}, not {subject} (the subject of "
            f"{'the other ' + str(mine) if mine else 'none of the'} session"
            f"{'s' if mine != 1 else ''}): a report is of one subject's sessions"
        )
    return subject


def _names(paths: list[Path], most: int = 6) -> str:
    names = [p.name for p in paths]
    if len(names) > most:
        return ", ".join(names[:most]) + f" and {len(names) - most} more"
    return ", ".join(names)


def read(paths: list[Path], progress: Callable[[str], None] | None = None) -> list[Session]:
    """Every log read and measured, in the order of their start times."""
    from aanexo.runtime.review import load

    sessions = []
    for k, p in enumerate(paths):
        rec = load(p)
        s = measure(rec)
        del rec
        sessions.append(s)
        if progress is not None:
            progress(
                f"[{k + 1}/{len(paths)}] {p.name}: {s.started:%Y-%m-%d %H:%M}, "
                f"{s.row['session_min']:.1f} min, {s.row['movements']} movements"
            )
    sessions.sort(key=lambda s: aware(s.started))
    t0 = aware(sessions[0].started)
    for s in sessions:
        s.row["days"] = (aware(s.started) - t0).total_seconds() / 86400.0
    return sessions


# --- tables ------------------------------------------------------------------------------------


def _ordered(rows: list[dict], known: dict[str, tuple[str, str]]) -> list[str]:
    """The columns of ``rows`` in the glossary's order (a per-joint column by its pattern), then
    any other in order of appearance."""
    seen: list[str] = []
    for r in rows:
        for k in r:
            if k not in seen:
                seen.append(k)

    def rank(col: str) -> tuple[int, int, str]:
        pattern = _pattern(col)
        keys = list(known)
        joint = int(col.rsplit("_j", 1)[1]) if pattern.endswith("_jJ") else 0
        return (keys.index(pattern) if pattern in keys else len(keys), joint, col)

    return sorted(seen, key=rank)


def _pattern(col: str) -> str:
    head, sep, tail = col.rpartition("_j")
    if sep and tail.isdigit():
        return f"{head}_jJ"
    if col.startswith("emg_flagged_s_"):
        return "emg_flagged_s_FLAG"
    return col


def describe(col: str, known: dict[str, tuple[str, str]] = COLUMNS) -> tuple[str, str]:
    """What a table column is, and its unit."""
    pat = _pattern(col)
    what, unit = known.get(pat, ("", ""))
    if pat.endswith("_jJ"):
        what = f"{what} (joint {col.rsplit('_j', 1)[1]})"
    elif pat == "emg_flagged_s_FLAG":
        what = f"{what}: {col[len('emg_flagged_s_') :].replace('_', ' ')}"
    return what, unit


def write_tables(rows: list[dict], stem: Path, known: dict[str, tuple[str, str]]) -> list[Path]:
    """``STEM.csv`` and ``STEM.parquet``: one row each, the columns by name (a value a session
    does not have is empty in the CSV, null in Parquet; each Parquet field carries its
    description and unit as metadata)."""
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    cols = _ordered(rows, known)
    arrays, fields = [], []
    for c in cols:
        vals = [r.get(c) for r in rows]
        if all(v is None or isinstance(v, str) for v in vals):
            arr = pa.array(vals, type=pa.string())
        elif all(v is None or isinstance(v, bool | int) for v in vals):
            arr = pa.array(vals, type=pa.int64())
        else:
            arr = pa.array([as_number(v) for v in vals], type=pa.float64(), from_pandas=True)
        what, unit = describe(c, known)
        arrays.append(arr)
        fields.append(pa.field(c, arr.type, metadata={"description": what, "unit": unit}))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
    csv_path, pq_path = stem.with_suffix(".csv"), stem.with_suffix(".parquet")
    pcsv.write_csv(table, csv_path)
    pq.write_table(table, pq_path)
    return [csv_path, pq_path]


# --- all of it ---------------------------------------------------------------------------------


def report(
    items: Sequence[str | Path],
    out: str | Path,
    subject: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> Written:
    """The subject's progress report from their session logs (files, or folders read whole)
    into ``out``: ``report.md``, ``report.html`` (self-contained), ``sessions.csv`` /
    ``.parquet``, ``movements.csv`` / ``.parquet``, ``trend.json`` and ``figures/``."""
    paths = collect(items)
    sid = check_subject(paths, subject)
    if progress is not None:
        progress(f"subject {sid}: {len(paths)} session log{'s' if len(paths) != 1 else ''}")
    sessions = read(paths, progress)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tr = trends(sessions)
    tables = write_tables([s.row for s in sessions], out / "sessions", COLUMNS)
    moves = [mv for s in sessions for mv in s.movements]
    if moves:
        tables += write_tables(moves, out / "movements", MOVEMENT_COLUMNS)
    (out / "trend.json").write_text(
        json.dumps(
            {
                "subject_id": sid,
                "sessions": [s.row["session"] for s in sessions],
                "dates": [s.row["started"] for s in sessions],
                "pair_threshold_noise": PAIR_THRESHOLD,
                "trends": {k: (None if v is None else v.as_dict()) for k, v in tr.items()},
            },
            indent=2,
        )
    )
    figs = figures(sessions, tr, out / "figures")
    doc = document(sessions, tr, figs)
    md = out / "report.md"
    md.write_text(doc.markdown(out))
    html = out / "report.html"
    html.write_text(doc.html())
    return Written(out, md, html, tables, [p for p, _ in figs], sessions, tr)
