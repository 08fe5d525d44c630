"""The trend figures of ``aanexo subject report``: per joint, the robot's help, the person's own
part and the movement; and the sessions themselves. Each panel: a session's value over the whole
session, its movements (▲ flexion, ▼ extension) and their middle half, the trend and ±1
session-to-session noise about it (matplotlib, drawn off-screen)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aanexo.progress.metrics import Session
from aanexo.progress.series import (
    Metric,
    as_number,
    aware,
    capital,
    joints,
    metrics_for,
    names,
    values,
)
from aanexo.progress.trend import Trend


def _dates(sessions: list[Session]) -> np.ndarray:
    import matplotlib.dates as mdates

    return np.array([mdates.date2num(aware(s.started)) for s in sessions])


def _panel(ax, sessions: list[Session], m: Metric, joint: int | None, tr: Trend | None) -> None:
    import matplotlib.dates as mdates

    x = _dates(sessions)
    y = values(sessions, m.column(joint))
    if m.movement is not None and joint is not None:
        shown = set()
        for xi, s in zip(x, sessions, strict=True):
            rows = [r for r in s.movements if r["joint"] == joint + 1]
            mv = np.array([as_number(r[m.movement]) for r in rows], dtype=float)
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
    ax.set_title(f"{capital(m.label)} (higher: {m.higher})", fontsize=9, loc="left")
    ax.grid(alpha=0.3)
    lo, hi = ax.get_ylim()
    if hi - lo < m.span:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - m.span / 2, mid + m.span / 2
        if m.key not in ("sparc", "ldlj") and lo < 0 <= np.nanmin(y):  # no negative minutes
            lo, hi = 0.0, m.span
        ax.set_ylim(lo, hi)
    if len(x) <= 12:
        ax.set_xticks(x, [f"{aware(s.started):%d %b}" for s in sessions], fontsize=8)
    else:
        ax.xaxis.set_major_locator(mdates.AutoDateLocator(minticks=3, maxticks=10))
        ax.xaxis.set_major_formatter(mdates.DateFormatter("%d %b %Y"))
    if len(x) == 1:
        ax.set_xlim(x[0] - 3, x[0] + 3)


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
                f"{capital(nm.get(j, f'joint {j + 1}'))}: {what}", fontsize=11, x=0.01, ha="left"
            )
            fig.tight_layout()
            p = fig_dir / f"{stem}_j{j + 1}.png"
            save_figure(fig, p)
            made.append((p, f"{capital(nm.get(j, f'joint {j + 1}'))}, {what}. {spread}"))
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
