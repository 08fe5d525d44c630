"""The study report: ``report.md`` and figures from a study's output folder alone.

Error and torque envelopes over all runs, the distributions of the metrics, the pass rate with
its 95 % Wilson interval, the worst runs with their parameters (and the command that re-does
each), and the sensitivity of each metric to each axis: Spearman's rank correlation for numeric
axes, and a table per grid axis.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from aanexo.study.execute import ENVELOPE, RUNS
from aanexo.study.spec import Study, StudyError, parse

#: The metrics the report looks at, per joint where they are per joint.
HEADLINE = ("max_abs_error", "max_abs_torque", "error_rms_j4", "chattering_index_j4")


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95 % Wilson score interval of a proportion ``k / n``."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def load_results(out: str | Path):
    """``(study, runs table as a dict of numpy columns, envelope table or None)``."""
    import pyarrow.parquet as pq

    out = Path(out)
    if not (out / "study.toml").exists() or not (out / RUNS).is_dir():
        raise StudyError(f"{out}: not a study's output folder (no study.toml and runs/)")
    meta = json.loads((out / "study.json").read_text())
    study = parse((out / "study.toml").read_text(), str(out / "study.toml"), Path(meta["base_dir"]))
    study.name = meta.get("study", study.name)  # a name from the file's own name, not the copy's
    parts = sorted((out / RUNS).glob("part-*.parquet"))
    if not parts:
        raise StudyError(f"{out}: no finished runs yet")
    import pyarrow as pa

    runs = pa.concat_tables([pq.read_table(p) for p in parts], promote_options="default")
    runs = runs.sort_by("run_id")
    env_parts = sorted((out / ENVELOPE).glob("part-*.parquet"))
    env = pa.concat_tables([pq.read_table(p) for p in env_parts]) if env_parts else None
    return study, {c: runs[c].to_numpy(zero_copy_only=False) for c in runs.column_names}, env


def envelope_over_runs(env) -> dict[str, np.ndarray]:
    """Per joint and bin over every run: the lowest minimum and highest maximum of error and
    torque, and the median of the runs' bin maxima of |error|."""
    joint = env["joint"].to_numpy()
    b = env["bin"].to_numpy()
    out: dict[str, Any] = {"joints": np.unique(joint)}
    bins, first = np.unique(b, return_index=True)
    out["t"] = env["t"].to_numpy()[first]
    idx = np.searchsorted(bins, b)
    for k in ("e_min", "tau_min"):
        a = np.full((len(bins), len(out["joints"])), np.inf)
        np.minimum.at(a, (idx, joint - 1), env[k].to_numpy())
        out[k] = a
    for k in ("e_max", "tau_max"):
        a = np.full((len(bins), len(out["joints"])), -np.inf)
        np.maximum.at(a, (idx, joint - 1), env[k].to_numpy())
        out[k] = a
    return out


def report(out: str | Path) -> Path:
    """Write ``report.md``, ``summary.json`` and ``figures/`` into a study's folder."""
    out = Path(out)
    study, runs, env = load_results(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    n = len(runs["run_id"])
    ok = runs["error"] == ""
    passed = runs["passed"].astype(bool)
    k = int(passed.sum())
    lo, hi = wilson(k, n)
    summary: dict[str, Any] = {
        "study": study.name,
        "runs": n,
        "planned": study.n_runs,
        "passed": k,
        "pass_rate": k / n,
        "pass_rate_ci95": [lo, hi],
        "errors": int((~ok).sum()),
        "criteria": {},
        "wall_time_s_mean": float(np.mean(runs["wall_time_s"][ok])) if ok.any() else None,
    }
    for c in study.criteria:
        kc = int(runs[f"pass_{c.name}"][ok].astype(bool).sum())
        summary["criteria"][c.name] = {
            "bound": f"{c.metric} on joints {c.joints} in [{c.low:g}, {c.high:g}]",
            "passed": kc,
            "rate": kc / n,
            "ci95": list(wilson(kc, n)),
        }
    figs = figures(study, runs, env, fig_dir)
    lines = [
        f"# Study `{study.name}`",
        "",
        f"Base scenario `{study.base.source}`; {n} of {study.n_runs} planned runs finished "
        f"({summary['errors']} raised an error). Re-do any run with "
        f"`aanexo study {out / 'study.toml'} --run ID --out DIR`.",
        "",
        f"**Pass rate: {k}/{n} = {100 * k / n:.1f} %** (95 % Wilson interval "
        f"{100 * lo:.1f}–{100 * hi:.1f} %).",
        "",
        "| criterion | bound | passed | rate (95 % CI) |",
        "| --- | --- | --- | --- |",
    ]
    for name, c in summary["criteria"].items():
        a, b = c["ci95"]
        lines.append(
            f"| {name} | {c['bound']} | {c['passed']}/{n} | "
            f"{100 * c['rate']:.1f} % ({100 * a:.1f}–{100 * b:.1f} %) |"
        )
    lines += ["", "## What was varied", ""]
    for axis in study.grid:
        lines.append(f"- {axis.label}: {axis.values}")
    for axis in study.random:
        lines.append(f"- {axis.label}: {axis.dist} {axis.params}")
    if study.plant_rho is not None:
        lines.append(
            f"- [plant]: every link's mass, COM and principal inertias drawn within "
            f"±{100 * study.plant_rho:g} % (`model.seed` per run)"
        )
        bad = study.plant_notes()
        if bad:
            lines.append(
                f"  - the base model's inertia of {', '.join(bad)} breaks the triangle "
                "inequality: its draws start from the nearest physical body (see `Model.perturbed`)"
            )
    if study.fixed:
        lines.append(f"- fixed for every run: {study.fixed}")
    lines += ["", "## Envelopes over all runs", ""]
    if "envelope" in figs:
        lines += [f"![envelopes]({figs['envelope']})", ""]
    lines += ["## Distributions", "", "| metric | min | 5 % | median | 95 % | max |"]
    lines.append("| --- " * 6 + "|")
    metrics = [m for m in HEADLINE if m in runs]
    for m in metrics:
        v = runs[m][ok].astype(float)
        if len(v):
            q = np.percentile(v, [0, 5, 50, 95, 100])
            lines.append(f"| {m} | " + " | ".join(f"{x:.4g}" for x in q) + " |")
    if "distributions" in figs:
        lines += ["", f"![distributions]({figs['distributions']})"]
    lines += ["", "## The worst runs (largest |error|)", ""]
    keys = study.parameter_keys
    lines.append("| run | " + " | ".join(keys) + " | max abs error | max abs torque | failed |")
    lines.append("| --- " * (len(keys) + 4) + "|")
    order = np.argsort(-np.nan_to_num(runs["max_abs_error"].astype(float), nan=np.inf))
    for i in order[:10]:
        vals = " | ".join(_fmt(runs[key][i]) for key in keys)
        lines.append(
            f"| {runs['run_id'][i]} | {vals} | {runs['max_abs_error'][i]:.4g} | "
            f"{runs['max_abs_torque'][i]:.4g} | {runs['failed'][i] or runs['error'][i] or '—'} |"
        )
    sens = sensitivity(study, runs, metrics)
    summary["sensitivity"] = sens
    if sens:
        lines += [
            "",
            "## Sensitivity",
            "",
            "Spearman's rank correlation of each metric with each numeric parameter "
            "(|ρ| near 1: the metric follows the parameter; p is the two-sided p-value).",
            "",
            "| parameter | " + " | ".join(metrics) + " |",
            "| --- " * (len(metrics) + 1) + "|",
        ]
        for key, row in sens.items():
            cells = [
                f"{row[m]['rho']:+.2f} (p {row[m]['p']:.2g})" if m in row else "—" for m in metrics
            ]
            lines.append(f"| {key} | " + " | ".join(cells) + " |")
    for axis in study.grid:
        lines += ["", f"### By {axis.key}", ""]
        lines += ["| value | runs | pass rate | median max abs error |", "| --- " * 4 + "|"]
        for v in axis.values:
            sel = np.array([_same(x, v) for x in runs[axis.key]]) & ok
            if sel.any():
                lines.append(
                    f"| {_fmt(v)} | {int(sel.sum())} | {100 * passed[sel].mean():.1f} % | "
                    f"{np.median(runs['max_abs_error'][sel].astype(float)):.4g} |"
                )
    lines.append("")
    if study.bench is not None:
        from aanexo.study.bench import section

        bench_lines, summary["bench"] = section(study, runs, fig_dir)
        lines += bench_lines
    (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def preload() -> None:
    """What :func:`report` imports (matplotlib, half a second), loaded ahead: ``aanexo study``
    does it while its workers run."""
    import aanexo.plots  # noqa: F401


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isclose(a, b))


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float | np.floating) else str(v)


def sensitivity(study: Study, runs: dict, metrics: list[str]) -> dict[str, dict]:
    """Spearman's ρ of each metric with each numeric parameter that varies (scipy.stats, a
    second to import, is loaded only then: a study of plants alone has none)."""
    ok = runs["error"] == ""
    out: dict[str, dict] = {}
    for key in study.parameter_keys:
        if key == "model.seed":
            continue  # a seed is a label, not a quantity
        x = runs[key][ok]
        if x.dtype.kind not in "fiu" or len(np.unique(x)) < 3:
            continue
        from scipy.stats import spearmanr

        row = {}
        for m in metrics:
            y = runs[m][ok].astype(float)
            res = spearmanr(x.astype(float), y)
            if np.isfinite(res.statistic):
                row[m] = {"rho": float(res.statistic), "p": float(res.pvalue)}
        out[key] = row
    return out


def figures(study: Study, runs: dict, env, fig_dir: Path) -> dict[str, str]:
    """Draw the envelopes and the distributions into ``fig_dir``. Where processes fork, the
    envelopes (the larger figure: half a second) are drawn in a child process while this one
    draws the distributions."""
    import gc
    import multiprocessing

    preload()  # matplotlib, loaded once before the fork

    draw = {}
    if env is not None and env.num_rows:
        ev = envelope_over_runs(env)
        n = len(runs["run_id"])
        title = f"{study.name}: min/max over {n} runs (dashed: the paper's bounds)"
        draw["envelope"] = lambda path: envelope_figure(ev, title, path)
    ok = runs["error"] == ""
    metrics = [m for m in HEADLINE if m in runs]
    if ok.any() and metrics:
        values = {m: runs[m][ok].astype(float) for m in metrics}
        draw["distributions"] = lambda path: distributions_figure(values, path)
    path = {name: fig_dir / f"{name}.png" for name in draw}
    child = None
    if len(draw) == 2 and "fork" in multiprocessing.get_all_start_methods():
        # Garbage collected here, not in the child: an object whose destructor is a foreign
        # library's (a Lab Streaming Layer inlet left unreachable) crashed a forked child that
        # collected it without the library's threads.
        gc.collect()
        ctx = multiprocessing.get_context("fork")
        child = ctx.Process(target=draw["envelope"], args=(path["envelope"],))
        child.start()
    for name, f in draw.items():
        if not (child and name == "envelope"):
            f(path[name])
    if child:
        child.join()
        if child.exitcode != 0:  # the child failed: draw it here (and see why)
            draw["envelope"](path["envelope"])
    return {name: f"figures/{name}.png" for name in draw}


def envelope_figure(ev: dict[str, np.ndarray], title: str, path: Path) -> None:
    """Per joint, the error and torque envelopes over all runs (:func:`envelope_over_runs`)
    beside the paper's bounds."""
    from aanexo.plots import fixed_margins, plt, save_figure

    nj = len(ev["joints"])
    fig, axes = plt.subplots(2, nj, figsize=(3.6 * nj, 5.4), sharex=True, squeeze=False)
    for j in range(nj):
        for row, (key, unit, bound) in enumerate((("e", "rad", 0.05), ("tau", "N·m", 5.0))):
            ax = axes[row][j]
            low, high = ev[f"{key}_min"][:, j], ev[f"{key}_max"][:, j]
            ax.fill_between(ev["t"], low, high, alpha=0.4, label="all runs")
            for b in (-bound, bound):
                ax.axhline(b, color="r", lw=0.8, ls="--")
            # y given: matplotlib then skips placing the title above the tick labels (slow).
            name = "error" if key == "e" else "torque"
            ax.set_title(f"{name}, joint {j + 1}", fontsize=9, y=1.0)
            ax.set_ylabel(unit)
            ax.grid(alpha=0.3)
            ax.locator_params(nbins=4)  # fewer ticks: a quarter of the drawing time
            if row == 1:
                ax.set_xlabel("t (s)")
    fig.suptitle(title)
    fixed_margins(fig, top=0.75)
    save_figure(fig, path)


def distributions_figure(values: dict[str, np.ndarray], path: Path) -> None:
    """A histogram per metric over the runs that finished."""
    from aanexo.plots import fixed_margins, plt, save_figure

    fig, axes = plt.subplots(1, len(values), figsize=(3.6 * len(values), 3.2), squeeze=False)
    for ax, (m, v) in zip(axes[0], values.items(), strict=True):
        ax.hist(v, bins=min(40, max(5, len(v) // 5)))
        ax.set_title(m, fontsize=9, y=1.0)
        ax.grid(alpha=0.3)
        ax.locator_params(nbins=4)
    fixed_margins(fig, left=0.45, top=0.35, wspace=0.3)
    save_figure(fig, path)
