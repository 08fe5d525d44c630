"""The words of ``aanexo subject report``: what changed since the first session and since the
previous one, against the session-to-session noise (:func:`summary`), and the whole report as a
:class:`~aanexo.progress.document.Document` (:func:`document`)."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

from aanexo.progress.document import Document
from aanexo.progress.metrics import COLUMNS, Session
from aanexo.progress.series import (
    FUGL_MEYER_CAVEAT,
    HEADLINE,
    METRICS,
    Metric,
    as_number,
    aware,
    capital,
    joints,
    metrics_for,
    names,
)
from aanexo.progress.trend import PAIR_THRESHOLD, Trend


def _times_noise(tr: Trend, change: float) -> str:
    k = tr.in_noise(change)
    if k is None:
        return "no noise estimate (fewer than 3 sessions)"
    if math.isinf(k):
        return "the sessions lie on the trend exactly: no noise to compare with"
    return f"{k:.1f}× the session-to-session noise"


def _line(m: Metric, tr: Trend, name: str | None, since: str) -> str:
    what = capital(m.label + (f", {name}" if name else ""))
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
    weeks = (aware(latest.started) - aware(first.started)).days / 7.0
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
    since_first = [capital(x) for x in since_first]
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
    return since_first, [capital(x) for x in since_prev]


def _fmt(x, fmt: str = ".2f") -> str:
    v = as_number(x)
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
