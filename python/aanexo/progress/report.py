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
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from aanexo.errors import AanexoError
from aanexo.progress.document import Document
from aanexo.progress.metrics import (
    COLUMNS,
    MOVEMENT_COLUMNS,
    Session,
    measure,
    parse_started,
)
from aanexo.progress.trend import PAIR_THRESHOLD, Trend, trend


class ProgressError(AanexoError):
    """Sessions that cannot make one subject's report: one line, exit status 2."""


@dataclass(frozen=True)
class Metric:
    """One metric of the trend: its column (``_jJ`` added per joint), its words and unit, the
    per-movement column of its spread, and what a higher value means."""

    key: str
    label: str
    unit: str
    higher: str
    per_joint: bool = True
    movement: str | None = None
    adapted_only: bool = False
    fmt: str = ".2f"
    #: The smallest span of a figure's axis, in the metric's unit: so that noise of a few
    #: hundredths is not drawn as a slope across the panel.
    span: float = 1.0

    def column(self, joint: int | None) -> str:
        return f"{self.key}_j{joint + 1}" if self.per_joint and joint is not None else self.key

    def _suffix(self, change: bool) -> str:
        if not self.unit:
            return ""
        if self.unit == "%":
            return " points" if change else " %"
        return self.unit if self.unit == "°" else f" {self.unit}"

    def value(self, x: float | None) -> str:
        """A value in the metric's unit: ``23.7 %``, ``0.81 N·m``, ``123.4°``."""
        if x is None or not math.isfinite(x):
            return "—"
        x = float(f"{x:{self.fmt}}") + 0.0  # no "-0.0"
        return f"{x:{self.fmt}}{self._suffix(False)}"

    def change(self, x: float | None) -> str:
        """A change, signed: ``-37.0 points`` (of a percentage), ``+0.45 N·m``."""
        if x is None or not math.isfinite(x):
            return "—"
        x = float(f"{x:{self.fmt}}") + 0.0  # no "-0.0"
        return f"{x:+{self.fmt}}{self._suffix(True)}"


#: The metrics of the trend, in the report's order.
METRICS = (
    Metric(
        "robot_work_share_pct",
        "the robot's share of the work",
        "%",
        "the robot did more of the work",
        movement="robot_work_share_pct",
        fmt=".1f",
        span=10.0,
    ),
    Metric(
        "support_torque_mean_nm",
        "the robot's support torque, mean",
        "N·m",
        "more support",
        movement="support_torque_mean_nm",
        span=0.2,
    ),
    Metric(
        "support_torque_peak_nm",
        "the robot's support torque, peak",
        "N·m",
        "a larger largest support torque",
        span=0.5,
    ),
    Metric(
        "lambda_mean",
        "λ, the controller's tracking gain",
        "1/s",
        "stiffer tracking: more assistance",
        movement="lambda_mean",
        adapted_only=True,
        span=1.0,
    ),
    Metric(
        "person_torque_mean_nm",
        "the person's own torque, mean",
        "N·m",
        "the person pushed harder",
        movement="person_torque_mean_nm",
        span=0.2,
    ),
    Metric(
        "person_work_j",
        "the person's positive work",
        "J",
        "the person moved the arm more",
        fmt=".1f",
        span=1.0,
    ),
    Metric(
        "effort_pct",
        "the person's sEMG effort",
        "%",
        "more muscle activity",
        adapted_only=True,
        fmt=".1f",
        span=10.0,
    ),
    Metric(
        "rom_deg",
        "range of motion reached",
        "°",
        "a larger range",
        movement="amplitude_deg",
        fmt=".1f",
        span=10.0,
    ),
    Metric(
        "error_rms_deg",
        "tracking error, RMS",
        "°",
        "further from the reference",
        movement="error_rms_deg",
        span=1.0,
    ),
    Metric("sparc", "smoothness, SPARC", "", "smoother", movement="sparc", span=0.5),
    Metric("ldlj", "smoothness, LDLJ", "", "smoother", movement="ldlj", span=2.0),
    Metric(
        "session_min",
        "time in session",
        "min",
        "a longer session",
        per_joint=False,
        fmt=".1f",
        span=5.0,
    ),
    Metric(
        "emg_flagged_pct",
        "time with a sEMG quality flag",
        "%",
        "more doubtful sEMG",
        per_joint=False,
        fmt=".1f",
        span=5.0,
    ),
)
#: The metrics the summary's first lines are about: who did the work.
HEADLINE = ("robot_work_share_pct", "person_torque_mean_nm")

FUGL_MEYER_CAVEAT = (
    "These are measurements of the sessions, not a clinical score. Robot-measured kinematics "
    "agree with clinical scales such as the Fugl-Meyer assessment across patients (e.g. "
    "Bosecker et al. 2010; Krebs et al. 2014) but follow the changes within one patient far less "
    "well; and the robot's share of the work and the person's torque depend on the exercise, the "
    "controller's settings and the rig as much as on the person. Compare sessions of one "
    "exercise on one rig, and read a change here as a change in how this person and the robot "
    "shared that exercise."
)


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
    sessions.sort(key=lambda s: _aware(s.started))
    t0 = _aware(sessions[0].started)
    for s in sessions:
        s.row["days"] = (_aware(s.started) - t0).total_seconds() / 86400.0
    return sessions


def _aware(t: datetime) -> datetime:
    return t if t.tzinfo is not None else t.astimezone()


def joints(sessions: list[Session]) -> list[int]:
    """The joints any session moved or adapted (0-based)."""
    return sorted({j for s in sessions for j in s.joints})


def names(sessions: list[Session]) -> dict[int, str]:
    out: dict[int, str] = {}
    for s in sessions:
        for j, nm in enumerate(s.names):
            out.setdefault(j, nm)
    return out


def metrics_for(sessions: list[Session], joint: int | None) -> list[Metric]:
    adapted = {j for s in sessions for j in s.adapted}
    if joint is None:
        return [m for m in METRICS if not m.per_joint]
    return [m for m in METRICS if m.per_joint and (not m.adapted_only or joint in adapted)]


def values(sessions: list[Session], column: str) -> np.ndarray:
    return np.array([_num(s.row.get(column)) for s in sessions], dtype=float)


def _num(x) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def trends(sessions: list[Session]) -> dict[str, Trend | None]:
    """Every metric's trend by its column (``robot_work_share_pct_j4``, ``session_min``)."""
    days = values(sessions, "days")
    out: dict[str, Trend | None] = {}
    for j in [None, *joints(sessions)]:
        for m in metrics_for(sessions, j):
            col = m.column(j)
            out[col] = trend(days, values(sessions, col))
    return out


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
            arr = pa.array([_num(v) for v in vals], type=pa.float64(), from_pandas=True)
        what, unit = describe(c, known)
        arrays.append(arr)
        fields.append(pa.field(c, arr.type, metadata={"description": what, "unit": unit}))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
    csv_path, pq_path = stem.with_suffix(".csv"), stem.with_suffix(".parquet")
    pcsv.write_csv(table, csv_path)
    pq.write_table(table, pq_path)
    return [csv_path, pq_path]


# --- figures -----------------------------------------------------------------------------------


def _dates(sessions: list[Session]) -> np.ndarray:
    import matplotlib.dates as mdates

    return np.array([mdates.date2num(_aware(s.started)) for s in sessions])


def _panel(ax, sessions: list[Session], m: Metric, joint: int | None, tr: Trend | None) -> None:
    import matplotlib.dates as mdates

    x = _dates(sessions)
    y = values(sessions, m.column(joint))
    if m.movement is not None and joint is not None:
        shown = set()
        for xi, s in zip(x, sessions, strict=True):
            rows = [r for r in s.movements if r["joint"] == joint + 1]
            mv = np.array([_num(r[m.movement]) for r in rows], dtype=float)
            way = np.array([r["direction"] for r in rows])
            for d, marker, word in ((1, "^", "flexion"), (-1, "v", "extension")):
                sel = np.isfinite(mv) & (way == d)
                if sel.any():
                    ax.plot(
                        np.full(int(sel.sum()), xi) + 0.35 * d,
                        mv[sel],
                        marker,
                        color="0.6",
                        ms=4,
                        ls="none",
                        zorder=1,
                        label=None if word in shown else f"a movement: {word}",
                    )
                    shown.add(word)
            fin = mv[np.isfinite(mv)]
            if len(fin):
                lo, hi = np.percentile(fin, [25, 75])
                ax.vlines(xi, lo, hi, color="C0", alpha=0.35, lw=7, zorder=2)
    ok = np.isfinite(y)
    ax.plot(x[ok], y[ok], "-o", color="C0", ms=6, lw=1.2, zorder=3, label="session")
    if tr is not None and tr.slope is not None and ok.sum() >= 3:
        days = values(sessions, "days")[ok]
        xs = days if tr.per == "week" else np.arange(ok.sum(), dtype=float)
        fit = np.polyfit(xs, y[ok], 1)
        line = np.polyval(fit, xs)
        style = "--" if tr.trend_beyond_noise else ":"
        ax.plot(x[ok], line, style, color="C1", lw=1.5, zorder=4)
        ax.fill_between(x[ok], line - tr.noise, line + tr.noise, color="C1", alpha=0.12, lw=0)
        verdict = "beyond the noise" if tr.trend_beyond_noise else "within the noise"
        ax.set_title(
            f"trend {m.change(tr.slope)} a {tr.per}: {verdict}", fontsize=8, loc="right", color="C1"
        )
    ax.set_ylabel(m.unit or "score", fontsize=8)
    ax.set_title(f"{_capital(m.label)} (higher: {m.higher})", fontsize=9, loc="left")
    ax.grid(alpha=0.3)
    lo, hi = ax.get_ylim()
    if hi - lo < m.span:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - m.span / 2, mid + m.span / 2
        if m.key not in ("sparc", "ldlj") and lo < 0 <= np.nanmin(y):  # no negative minutes
            lo, hi = 0.0, m.span
        ax.set_ylim(lo, hi)
    if len(x) <= 12:
        ax.set_xticks(x, [f"{_aware(s.started):%d %b}" for s in sessions], fontsize=8)
    else:
        ax.xaxis.set_major_locator(mdates.AutoDateLocator(minticks=3, maxticks=10))
        ax.xaxis.set_major_formatter(mdates.DateFormatter("%d %b %Y"))
    if len(x) == 1:
        ax.set_xlim(x[0] - 3, x[0] + 3)


def _capital(text: str) -> str:
    """The first letter in capitals, when it has one (λ stays λ)."""
    return text[0].upper() + text[1:] if text[:1].isascii() else text


def figures(
    sessions: list[Session], tr: dict[str, Trend | None], fig_dir: Path
) -> list[tuple[Path, str]]:
    """The trend figures: per joint, who did the work, the person, the movement; and the
    sessions themselves. Returns (path, caption) each."""
    from aanexo.plots import plt, save_figure

    fig_dir.mkdir(parents=True, exist_ok=True)
    nm = names(sessions)
    made = []
    groups = (
        (
            "assistance",
            "the robot's help",
            ("robot_work_share_pct", "support_torque_mean_nm", "lambda_mean"),
        ),
        (
            "person",
            "the person's own part",
            ("person_torque_mean_nm", "person_work_j", "effort_pct"),
        ),
        ("movement", "the movement", ("rom_deg", "error_rms_deg", "sparc", "ldlj")),
    )
    spread = (
        "Each session: its value over the whole session (blue), its movements (grey: ▲ "
        "flexion, ▼ extension) and their middle half (blue bar); orange: the trend over the "
        "sessions (dashed when beyond the noise, dotted when not) and ±1 session-to-session "
        "noise about it."
    )
    for j in joints(sessions):
        available = {m.key: m for m in metrics_for(sessions, j)}
        for stem, what, keys in groups:
            ms = [available[k] for k in keys if k in available]
            if not ms:
                continue
            fig, axes = plt.subplots(
                len(ms), 1, figsize=(9, 2.5 * len(ms)), sharex=True, squeeze=False
            )
            for ax, m in zip(axes[:, 0], ms, strict=True):
                _panel(ax, sessions, m, j, tr.get(m.column(j)))
            handles, labels = axes[0, 0].get_legend_handles_labels()
            if len(handles) > 1:
                fig.legend(handles, labels, loc="upper right", fontsize=8, ncol=3, frameon=False)
            fig.suptitle(
                f"{_capital(nm.get(j, f'joint {j + 1}'))}: {what}", fontsize=11, x=0.01, ha="left"
            )
            fig.tight_layout()
            p = fig_dir / f"{stem}_j{j + 1}.png"
            save_figure(fig, p)
            made.append((p, f"{_capital(nm.get(j, f'joint {j + 1}'))}, {what}. {spread}"))
    ms = metrics_for(sessions, None)
    fig, axes = plt.subplots(len(ms), 1, figsize=(9, 2.5 * len(ms)), sharex=True, squeeze=False)
    for ax, m in zip(axes[:, 0], ms, strict=True):
        _panel(ax, sessions, m, None, tr.get(m.column(None)))
    x = _dates(sessions)
    early = [k for k, s in enumerate(sessions) if s.row.get("ended_early")]
    if early:
        ax0 = axes[0, 0]
        ax0.plot(
            x[early],
            values(sessions, "session_min")[early],
            "x",
            color="C3",
            ms=10,
            mew=2,
            label="stopped before the end",
        )
        ax0.legend(fontsize=8, loc="lower right")
    fig.suptitle("The sessions", fontsize=11, x=0.01, ha="left")
    fig.tight_layout()
    p = fig_dir / "sessions.png"
    save_figure(fig, p)
    made.append(
        (
            p,
            "The sessions: their length (red ×: stopped before the end of the exercise) "
            "and the time their sEMG carried a quality flag.",
        )
    )
    return made


# --- the text ----------------------------------------------------------------------------------


def _times_noise(tr: Trend, change: float) -> str:
    k = tr.in_noise(change)
    if k is None:
        return "no noise estimate (fewer than 3 sessions)"
    if math.isinf(k):
        return "the sessions lie on the trend exactly: no noise to compare with"
    return f"{k:.1f}× the session-to-session noise"


def _line(m: Metric, tr: Trend, name: str | None, since: str) -> str:
    what = _capital(m.label + (f", {name}" if name else ""))
    if since == "first":
        a, b, d, beyond = tr.first, tr.latest, tr.change_since_first, tr.first_beyond_noise
    else:
        a, b, d, beyond = tr.previous, tr.latest, tr.change_since_previous, tr.previous_beyond_noise
    s = f"{what}: {m.value(a)} → {m.value(b)} ({m.change(d)}; {_times_noise(tr, d)}"
    if beyond is not None:
        s += ", beyond it" if beyond else ", within it"
    return s + ")"


def summary(sessions: list[Session], tr: dict[str, Trend | None]) -> tuple[list[str], list[str]]:
    """Two short lists of sentences: since the first session, since the previous one."""
    nm = names(sessions)
    first, latest = sessions[0], sessions[-1]
    prev = sessions[-2] if len(sessions) > 1 else None
    since_first: list[str] = []
    since_prev: list[str] = []
    if prev is None:
        return (["one session: nothing to compare it with yet."], [])
    beyond, within, undecided = [], [], []
    for j in [*joints(sessions), None]:
        for m in metrics_for(sessions, j):
            t = tr.get(m.column(j))
            if t is None:
                continue
            label = m.label + (f", {nm.get(j, f'joint {j + 1}')}" if j is not None else "")
            if t.trend_beyond_noise is None:
                undecided.append((m, t, j))
            elif t.trend_beyond_noise:
                beyond.append((m, t, j, label))
            elif m.key not in HEADLINE:
                within.append(label)
    if len(sessions) < 3:
        since_first.append(
            f"only two sessions ({first.started:%Y-%m-%d} and {latest.started:%Y-%m-%d}): "
            "the changes below have no session-to-session noise to be compared with."
        )
        for m, t, j in undecided:
            if m.key in HEADLINE or j is None:
                since_first.append(_line(m, t, nm.get(j) if j is not None else None, "first") + ".")
        return since_first, since_prev
    weeks = (_aware(latest.started) - _aware(first.started)).days / 7.0
    span = (
        f"Over {len(sessions)} sessions, {first.started:%Y-%m-%d} to {latest.started:%Y-%m-%d} "
        f"({weeks:.1f} weeks): "
    )
    if beyond:
        since_first.append(
            span
            + "a trend beyond the session-to-session noise in "
            + "; ".join(lab for *_, lab in beyond)
            + "."
        )
    else:
        since_first.append(span + "no trend beyond the session-to-session noise in any metric.")
    # The headline metrics first, then the others whose trend is beyond the noise.
    order = sorted(beyond, key=lambda b: (b[0].key not in HEADLINE, METRICS.index(b[0])))
    for m, t, j, _ in order:
        since_first.append(
            _line(m, t, nm.get(j) if j is not None else None, "first")
            + f"; trend {m.change(t.slope)} a {t.per} (95 % CI {m.change(t.slope_ci[0])} to "
            f"{m.change(t.slope_ci[1])})."
        )
    for j in joints(sessions):
        for key in HEADLINE:
            m = next(x for x in METRICS if x.key == key)
            t = tr.get(m.column(j))
            if t is not None and t.trend_beyond_noise is False:
                since_first.append(
                    _line(m, t, nm.get(j), "first")
                    + f"; trend {m.change(t.slope)} a {t.per} (95 % CI "
                    f"{m.change(t.slope_ci[0])} to {m.change(t.slope_ci[1])}): "
                    "no change beyond the noise."
                )
    if within:
        since_first.append("Within the noise: " + "; ".join(within) + ".")
    since_first = [_capital(x) for x in since_first]
    changed = []
    for j in [*joints(sessions), None]:
        for m in metrics_for(sessions, j):
            t = tr.get(m.column(j))
            if t is not None and t.previous_beyond_noise:
                changed.append(_line(m, t, nm.get(j) if j is not None else None, "previous"))
    if changed:
        since_prev.append(
            f"Since the previous session ({prev.started:%Y-%m-%d}), beyond "
            f"{PAIR_THRESHOLD:.1f}× the noise: " + "; ".join(changed) + "."
        )
    else:
        since_prev.append(
            f"Since the previous session ({prev.started:%Y-%m-%d}) nothing changed by more than "
            f"{PAIR_THRESHOLD:.1f}× the session-to-session noise (the 95 % band of a difference "
            "of two sessions)."
        )
    for j in joints(sessions):
        for key in HEADLINE:
            m = next(x for x in METRICS if x.key == key)
            t = tr.get(m.column(j))
            if t is not None:
                since_prev.append(_line(m, t, nm.get(j), "previous") + ".")
    return since_first, [_capital(x) for x in since_prev]


def _fmt(x, fmt: str = ".2f") -> str:
    v = _num(x)
    return "—" if not math.isfinite(v) else f"{v:{fmt}}"


def document(
    sessions: list[Session], tr: dict[str, Trend | None], figs: list[tuple[Path, str]]
) -> Document:
    nm = names(sessions)
    sid = sessions[0].subject_id
    first, latest = sessions[0], sessions[-1]
    doc = Document(f"Progress of subject {sid}")
    scen = Counter(s.scenario for s in sessions)
    doc.p(
        f"{len(sessions)} session{'s' if len(sessions) != 1 else ''} from "
        f"{first.started:%Y-%m-%d} to {latest.started:%Y-%m-%d}; exercise "
        + ", ".join(f"`{k}` ({v})" for k, v in scen.most_common())
        + "; joints measured: "
        + ", ".join(nm.get(j, f"joint {j + 1}") for j in joints(sessions))
        + "."
    )
    doc.note(FUGL_MEYER_CAVEAT)
    if len(scen) > 1:
        doc.note(
            "The sessions ran different exercises: their numbers compare different tasks as "
            "much as the person. Report one exercise's sessions together to see the person."
        )
    since_first, since_prev = summary(sessions, tr)
    doc.h2("What changed")
    doc.h3("Since the first session")
    doc.ul(since_first)
    if since_prev:
        doc.h3("Since the previous session")
        doc.ul(since_prev)
    doc.p(
        "How to read: the session-to-session noise is how far the sessions scatter about their "
        "trend line; a trend is beyond it when its 95 % confidence interval excludes zero, and a "
        f"difference between two sessions when it exceeds {PAIR_THRESHOLD:.1f}× the noise. With "
        "this many metrics, about one in twenty trends is 'beyond the noise' by chance alone. "
        "λ and the tracking error answer the person's own pushing as well as their weakness: a "
        "person who pushes the arm off the reference raises the error and, through the fuzzy "
        "system, λ. Read them beside the share of the work and the person's torque."
    )
    doc.h2("Trends")
    rows = []
    for j in [*joints(sessions), None]:
        for m in metrics_for(sessions, j):
            t = tr.get(m.column(j))
            where = nm.get(j, f"joint {j + 1}") if j is not None else "session"
            if t is None:
                rows.append([m.label, where, "—", "—", "—", "—", "—", "—"])
                continue
            slope = (
                "—"
                if t.slope is None
                else f"{m.change(t.slope)} a {t.per} ({m.change(t.slope_ci[0])} to "
                f"{m.change(t.slope_ci[1])})"
            )
            verdict = (
                "—"
                if t.trend_beyond_noise is None
                else ("beyond the noise" if t.trend_beyond_noise else "within the noise")
            )
            k = t.in_noise(t.change_since_first)
            rows.append(
                [
                    m.label,
                    where,
                    m.value(t.first),
                    m.value(t.latest),
                    m.change(t.change_since_first) + ("" if k is None else f" ({k:.1f}σ)"),
                    "—" if t.noise is None else m.value(t.noise),
                    slope,
                    verdict,
                ]
            )
    doc.table(
        [
            "metric",
            "joint",
            "first",
            "latest",
            "change (× noise σ)",
            "noise σ",
            "trend (95 % CI)",
            "trend",
        ],
        rows,
        align="llrrrrrl",
    )
    for p, caption in figs:
        doc.figure(p, caption)
    doc.h2("Sessions")
    for j in joints(sessions):
        ms = metrics_for(sessions, j)
        doc.h3(nm.get(j, f"joint {j + 1}"))
        header = ["date"] + [f"{m.label}" + (f" ({m.unit})" if m.unit else "") for m in ms]
        body = [
            [s.row["date"]] + [_fmt(s.row.get(m.column(j)), m.fmt) for m in ms] for s in sessions
        ]
        doc.table(header, body)
    doc.h3("Time, stops and sEMG")
    doc.table(
        [
            "date",
            "log",
            "time in session (min)",
            "movements",
            "sEMG flagged (s)",
            "stop",
            "warnings",
        ],
        [
            [
                s.row["date"],
                f"`{s.row['session']}`" + ("" if s.row["complete_log"] else " (cut short)"),
                _fmt(s.row["session_min"], ".1f"),
                str(s.row["movements"]),
                _fmt(s.row["emg_flagged_s"], ".1f"),
                s.row["stop"] + ("" if not s.row["ended_early"] else " — before the end"),
                str(s.row["warnings"]),
            ]
            for s in sessions
        ],
        align="llrrrll",
    )
    early = [s for s in sessions if s.row["ended_early"]]
    doc.p(
        f"{len(early)} of {len(sessions)} sessions stopped before the end of their exercise"
        + (
            ": "
            + "; ".join(
                f"{s.row['date']}: {s.row['stop']} at {s.row['stop_t_s']:.1f} s" for s in early
            )
            if early
            else ""
        )
        + "."
    )
    notes = [f"`{s.row['session']}`: {n}" for s in sessions for n in s.notes]
    if notes:
        doc.h3("Notes on the logs")
        doc.ul(notes)
    doc.h2("The numbers")
    doc.p(
        "Every number comes from the session logs alone; `sessions.csv` and `sessions.parquet` "
        "hold the per-session table, `movements.csv` and `movements.parquet` one row a "
        "movement, `trend.json` the trends. The robot's share of the work and the person's "
        "torque use the momentum observer's estimate `tau_ext`, which holds everything the "
        "controller's model does not explain (the person, and the model's own error): it is "
        "comparable between sessions on one rig and model, not an absolute measure. The range "
        "of motion is the range the joint reached with the robot's help along the exercise's "
        "reference, not an unassisted active range. See docs/progress.md."
    )
    doc.table(
        ["column", "what it is", "unit"],
        [[f"`{k}`", w, u] for k, (w, u) in COLUMNS.items()],
        align="lll",
    )
    return doc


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
