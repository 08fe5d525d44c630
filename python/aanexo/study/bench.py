"""The bench's section of a study report (a study with ``[bench]``, such as ``aan-bench``):
every law on the same simulated persons, ranked by how assist-as-needed it is.

Per task and law, over the runs of each person (their seeds averaged):

- the robot's share of the positive work on the bench's joint (:meth:`aanexo.sim.Result.
  sharing_metrics`) for each tracking person's capability, and the **assist-as-needed index**:
  the slope of that share against capability (least squares; more negative: the robot steps
  back more as the person can do more) and the share at the largest capability over the share
  at the smallest (below 1: it steps back);
- the tracking error (RMS and largest), the person's effort (their torque's RMS), the peak
  torque, the chattering index, smoothness (SPARC, LDLJ) and the time within the error band.

The ranking orders the laws by the share ratio, lowest first, among those that keep every
tracking person's elbow within the band most of the time; the rest follow, marked.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from aanexo.study.spec import Study

#: A law ranks with the others only if its tracking persons' mean time within the error band is
#: at least this (a law that does not track is not "assisting as needed").
TRACKS_FRACTION = 0.5


def _capabilities(study: Study) -> dict[str, float | None]:
    """Each person's label → their capability if they are a plain tracking person (no
    fatigue), else None."""
    axis = next(a for a in study.grid if a.key == study.bench["person"])
    base = study.base.raw.get("person", {})
    out: dict[str, float | None] = {}
    for label, keys in (axis.sets or {}).items():
        kind = keys.get("person.kind", base.get("kind", "tracking"))
        fatigue = keys.get("person.fatigue_rate", base.get("fatigue_rate", 0.0))
        cap = keys.get("person.capability", base.get("capability", 1.0))
        plain = kind == "tracking" and not fatigue and isinstance(cap, int | float)
        out[label] = float(cap) if plain else None
    return out


def _mean(runs: dict, col: str, sel: np.ndarray) -> float:
    if col not in runs or not sel.any():
        return math.nan
    v = np.asarray([np.nan if x is None else x for x in runs[col][sel]], dtype=float)
    return float(np.nanmean(v)) if np.isfinite(v).any() else math.nan


def summarize(study: Study, runs: dict) -> dict[str, Any]:
    """The bench's numbers: per task, per law, per person the means over seeds, and per law
    the assist-as-needed index."""
    b = study.bench
    j = b["joint"]
    law_axis = next(a for a in study.grid if a.key == b["law"])
    person_axis = next(a for a in study.grid if a.key == b["person"])
    task_axis = next((a for a in study.grid if a.key == b["task"]), None)
    tasks = task_axis.values if task_axis else [None]
    caps = _capabilities(study)
    ok = runs["error"] == ""
    cols = {
        "share": f"exo_work_share_j{j}",
        "error_rms": f"error_rms_j{j}",
        "person_rms": f"human_torque_rms_j{j}",
        "chattering": f"chattering_index_j{j}",
        "sparc": f"sparc_j{j}",
        "ldlj": f"ldlj_j{j}",
        "in_band": "in_band_fraction",
        "peak_torque": "max_abs_torque",
    }
    out: dict[str, Any] = {"joint": j, "tasks": {}}
    for task in tasks:
        in_task = ok if task is None else ok & (runs[b["task"]] == task)
        laws: dict[str, Any] = {}
        for law in law_axis.values:
            sel_law = in_task & (runs[b["law"]] == law)
            persons = {}
            for p in person_axis.values:
                sel = sel_law & (runs[b["person"]] == p)
                row = {k: _mean(runs, c, sel) for k, c in cols.items()}
                lo = _mean(runs, f"error_min_j{j}", sel)
                hi = _mean(runs, f"error_max_j{j}", sel)
                row["error_max"] = (
                    max(abs(lo), abs(hi)) if np.isfinite([lo, hi]).all() else math.nan
                )
                row["runs"] = int(sel.sum())
                persons[p] = row
            laws[law] = {"persons": persons, **_index(persons, caps)}
        out["tasks"]["all" if task is None else task] = {"laws": laws, "ranking": _rank(laws)}
    return out


def _index(persons: dict, caps: dict) -> dict[str, Any]:
    """The assist-as-needed index from the tracking persons: slope of the share against
    capability, and the share ratio (largest capability over smallest)."""
    pts = [
        (caps[p], r["share"])
        for p, r in persons.items()
        if caps.get(p) is not None and math.isfinite(r["share"])
    ]
    tracking = [r for p, r in persons.items() if caps.get(p) is not None]
    in_band = float(np.nanmean([r["in_band"] for r in tracking])) if tracking else math.nan
    err = float(np.nanmean([r["error_rms"] for r in tracking])) if tracking else math.nan
    if len(pts) < 2:
        return {
            "slope": math.nan,
            "ratio": math.nan,
            "tracking_in_band": in_band,
            "tracking_error_rms": err,
        }
    x, y = np.array(pts).T
    slope = float(np.polyfit(x, y, 1)[0])
    lo, hi = y[np.argmin(x)], y[np.argmax(x)]
    ratio = float(hi / lo) if lo > 0 else math.nan
    return {"slope": slope, "ratio": ratio, "tracking_in_band": in_band, "tracking_error_rms": err}


def _rank(laws: dict) -> list[str]:
    """Laws by share ratio (lowest first) among those that track; then the others."""

    def key(name):
        r = laws[name]
        tracks = math.isfinite(r["tracking_in_band"]) and r["tracking_in_band"] >= TRACKS_FRACTION
        ratio = r["ratio"] if math.isfinite(r["ratio"]) else math.inf
        return (not tracks, ratio)

    return sorted(laws, key=key)


def _f(x: float, fmt: str = ".3g") -> str:
    return "—" if x is None or not math.isfinite(x) else format(x, fmt)


def section(study: Study, runs: dict, fig_dir: Path) -> tuple[list[str], dict[str, Any]]:
    """The report's lines for the bench and its numbers (for ``summary.json``); writes its
    figures into ``fig_dir``."""
    s = summarize(study, runs)
    figs = figures(study, s, fig_dir)
    j = s["joint"]
    lines = [
        "## The bench: which law assists as needed",
        "",
        f"The robot's share of the positive work on joint {j} against the tracking person's "
        "capability: the **slope** (per unit of capability; more negative, the robot steps back "
        "more as the person can do more) and the **ratio** of the share at the largest "
        "capability to the share at the smallest (below 1: it steps back). Laws are ranked by "
        f"the ratio among those whose tracking persons stay within the error band at least "
        f"{100 * TRACKS_FRACTION:g} % of the time; the others follow, marked ✗. Means over the "
        "seeds of each person. The share counts the robot's work on its own weight too, so even "
        "a transparent law keeps a share with a healthy person.",
        "",
    ]
    for task, t in s["tasks"].items():
        laws = t["laws"]
        lines += [f"### Task: {task}", ""]
        if task in figs:
            lines += [f"![robot share against capability, {task}]({figs[task]})", ""]
        lines += [
            "| rank | law | slope | ratio | error RMS (tracking) | in band (tracking) | "
            "error RMS passive | person's torque RMS N·m | peak torque N·m | chattering | SPARC |",
            "| --- " * 11 + "|",
        ]
        for k, name in enumerate(t["ranking"]):
            r = laws[name]
            ps = r["persons"]
            passive = next((v for p, v in ps.items() if p == "passive"), None)
            tracking = [v for v in ps.values() if v["runs"]]
            mark = "" if r["tracking_in_band"] >= TRACKS_FRACTION else " ✗"
            lines.append(
                f"| {k + 1}{mark} | {name} | {_f(r['slope'], '+.3f')} | {_f(r['ratio'], '.2f')} | "
                f"{_f(r['tracking_error_rms'], '.4f')} | "
                f"{_f(100 * r['tracking_in_band'], '.0f')} % | "
                f"{_f(passive['error_rms'] if passive else math.nan, '.4f')} | "
                f"{_f(np.nanmean([v['person_rms'] for v in tracking]), '.2f')} | "
                f"{_f(np.nanmax([v['peak_torque'] for v in tracking]), '.2f')} | "
                f"{_f(np.nanmean([v['chattering'] for v in tracking]), '.3g')} | "
                f"{_f(np.nanmean([v['sparc'] for v in tracking]), '.2f')} |"
            )
        persons = list(next(iter(laws.values()))["persons"])
        lines += ["", f"Robot's work share on joint {j}, per person:", ""]
        lines.append("| law | " + " | ".join(persons) + " |")
        lines.append("| --- " * (len(persons) + 1) + "|")
        for name in t["ranking"]:
            ps = laws[name]["persons"]
            lines.append(
                f"| {name} | " + " | ".join(_f(ps[p]["share"], ".2f") for p in persons) + " |"
            )
        lines.append("")
    if "error_vs_share" in figs:
        lines += [f"![tracking error against the robot's share]({figs['error_vs_share']})", ""]
    return lines, s


def figures(study: Study, s: dict, fig_dir: Path) -> dict[str, str]:
    """Per task, the robot's share against capability, one line per law; and the tracking
    error against the share, every person, one colour per law."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    caps = _capabilities(study)
    out: dict[str, str] = {}
    j = s["joint"]
    for task, t in s["tasks"].items():
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        for name in t["ranking"]:
            ps = t["laws"][name]["persons"]
            pts = sorted((caps[p], r["share"]) for p, r in ps.items() if caps.get(p) is not None)
            if pts:
                x, y = zip(*pts, strict=True)
                ax.plot(x, y, marker="o", label=name)
        ax.set_xlabel("person's capability")
        ax.set_ylabel(f"robot's share of the positive work, joint {j}")
        ax.set_title(f"Assist as needed? ({task})")
        ax.set_ylim(0, 1.05)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        name = f"bench_share_{task}.png".replace(" ", "_")
        fig.tight_layout()
        fig.savefig(fig_dir / name, dpi=110)
        plt.close(fig)
        out[task] = f"figures/{name}"
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    laws = next(iter(s["tasks"].values()))["ranking"]
    colors = {law: f"C{k % 10}" for k, law in enumerate(laws)}
    for t in s["tasks"].values():
        for name, r in t["laws"].items():
            xs = [v["share"] for v in r["persons"].values()]
            ys = [v["error_rms"] for v in r["persons"].values()]
            ax.scatter(xs, ys, s=14, color=colors[name], label=name)
    handles, labels = ax.get_legend_handles_labels()
    seen = dict(zip(labels, handles, strict=True))
    ax.legend(seen.values(), seen.keys(), fontsize=7, ncol=2)
    ax.set_yscale("log")
    ax.set_xlabel(f"robot's share of the positive work, joint {j}")
    ax.set_ylabel(f"tracking error RMS, joint {j} (rad)")
    ax.set_title("Tracking error against assistance (every person and task)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(fig_dir / "bench_error_vs_share.png", dpi=110)
    plt.close(fig)
    out["error_vs_share"] = "figures/bench_error_vs_share.png"
    return out
