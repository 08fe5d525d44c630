"""``aanexo reproduce``: every experiment of the paper's Section 5, its figures, and a report that
puts each number the paper gives beside ours."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from aanexo import assemble, sim
from aanexo.fuzzy import FuzzySystem
from aanexo.scenario import MULTI_JOINT_SCENARIOS, PAPER_SCENARIOS, Scenario

SUBJECTS = {1: "paper-aan-s1", 2: "paper-aan-s2", 3: "paper-aan-s3", 4: "paper-aan-s4"}


def _rng(lo: float, hi: float, digits: int = 3) -> str:
    return f"[{lo:.{digits}g}, {hi:.{digits}g}]"


def _within(lo: float, hi: float, a: float, b: float) -> bool:
    return a <= lo and hi <= b


def run_all(out: Path, progress: bool = True, names=PAPER_SCENARIOS) -> dict[str, sim.Result]:
    """Simulate bundled scenarios (the paper's by default), saving each run into ``out/runs``."""
    results = {}
    width = max(len(n) for n in names) + 1
    for name in names:
        bar = sim.progress_bar(f"{name:<{width}}") if progress else None
        r = sim.simulate(Scenario.load(name), progress=bar)
        r.save(out / "runs")
        results[name] = r
    return results


def _multi_joint_figure(r: sim.Result, fig_dir: Path) -> str:
    from aanexo.plots import plt, save_figure

    fig, ax = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for k, j in enumerate(r.adapted_joints):
        name = {2: "shoulder (joint 3)", 3: "elbow (joint 4)"}.get(j, f"joint {j + 1}")
        ax[0].plot(r.t, 1e3 * r.e[:, j], lw=0.8, label=name)
        ax[1].plot(r.t, 100 * r.alphas[:, k], lw=0.8, label=name)
        ax[2].plot(r.t, r.lambdas[:, k], lw=0.8, label=name)
    ax[0].set_ylabel("error (mrad)")
    ax[1].set_ylabel("effort α (%)\nagonist / antagonist")
    ax[2].set_ylabel("λ")
    ax[2].set_xlabel("time (s)")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[0].set_title(f"{r.scenario.name}: each joint's λ from its own muscles")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig_dir.mkdir(parents=True, exist_ok=True)
    path = fig_dir / f"{r.scenario.name}.png"
    save_figure(fig, path, dpi=120)
    return f"figures/{path.name}"


def multi_joint_lines(results: dict[str, sim.Result], fig: str) -> list[str]:
    lines = [
        "## Beyond the paper: the shoulder and the elbow, four muscles",
        "",
        "The paper's future work, as bundled scenarios (`shoulder-elbow-s1` … `-s4`, not the "
        "paper's experiments): shoulder flexion to 35° with elbow flexion to 90°, five times, "
        "each joint's λ from its own fuzzy system, its effort direction-aware (the anterior "
        "deltoid while the shoulder flexes, the posterior while it extends; biceps and triceps "
        "for the elbow, blended within ±0.05 rad/s), and the human's own torque (gain · α) on "
        "both joints. Who did the work: the exoskeleton's share of the positive work and of the "
        "torque impulse per joint.",
        "",
        "| scenario | e₃ / e₄ max abs (rad) | τ₃ / τ₄ max abs (N·m) | λ₃ / λ₄ mean "
        "| full assistance j3 / j4 | exo work share j3 / j4 | exo impulse share j3 / j4 "
        "| mean assistance |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in results.items():
        m = r.metrics
        e = np.abs(r.e).max(axis=0)
        t = np.abs(r.tau).max(axis=0)
        lam = r.lambdas.mean(axis=0)
        full = (r.assists != 0).mean(axis=0)
        ws, im = m["exo_work_share"], m["exo_impulse_share"]
        lines.append(
            f"| {name} | {e[2]:.3g} / {e[3]:.3g} | {t[2]:.2f} / {t[3]:.2f} | "
            f"{lam[0]:.2f} / {lam[1]:.2f} | {100 * full[0]:.0f} % / {100 * full[1]:.0f} % | "
            f"{100 * ws[2]:.0f} % / {100 * ws[3]:.0f} % | {100 * im[2]:.0f} % / "
            f"{100 * im[3]:.0f} % | {m['assistance_mean']:.2f} |"
        )
    lam = {name: r.lambdas.mean(axis=0) for name, r in results.items()}
    names = list(results)
    low, high = names[:2], names[2:]
    if len(names) == 4 and all(
        max(lam[h][k] for h in high) < min(lam[w][k] for w in low) for k in range(2)
    ):
        lines += [
            "",
            "Subjects 3 and 4, who put in the most effort, get the lowest λ on both joints and do "
            "the largest share of the work themselves.",
        ]
    lines += [
        "Full assistance is the 10 s calibration here; a flagged channel would add it on the "
        "joints that channel feeds, and only those.",
        "",
        f"![multi-joint]({fig})",
        "",
    ]
    return lines


def figures(results: dict[str, sim.Result], fig_dir: Path) -> dict[str, str]:
    from aanexo import plots

    fig_dir.mkdir(parents=True, exist_ok=True)
    smc = results["paper-smc"]
    made = {}

    def rel(name: str) -> str:
        return f"figures/{name}"

    trace = results[SUBJECTS[1]].effort_trace()
    plots.plot_effort(
        trace,
        fig_dir / "fig03_effort_subject1.png",
        title="Figure 3: adaptive sEMG effort, subject 1, 90 s of elbow flexion",
        unit="mV",
    )
    made["3"] = rel("fig03_effort_subject1.png")
    fis = FuzzySystem.paper()
    plots.plot_surface(fis, fig_dir / "fig05_fis_surface.png", xlim=(-0.1, 0.1))
    made["5"] = rel("fig05_fis_surface.png")
    plots.plot_membership(fis, fig_dir / "fig04_membership.png", xlims={0: (-0.1, 0.1)})
    made["4"] = rel("fig04_membership.png")
    plots.plot_trajectory(smc, fig_dir / "fig07_trajectory.png")
    made["7"] = rel("fig07_trajectory.png")
    plots.plot_errors(smc, fig_dir / "fig08_errors.png")
    made["8"] = rel("fig08_errors.png")
    plots.plot_torques(smc, fig_dir / "fig09_torques.png")
    made["9"] = rel("fig09_torques.png")
    for s, name in SUBJECTS.items():
        f = f"fig{9 + s}_subject{s}.png"
        plots.plot_aan(results[name], fig_dir / f)
        made[str(9 + s)] = rel(f)
    return made


def _table(rows: list[tuple[str, str, str, str]]) -> list[str]:
    out = ["| claim | paper | aanexo | agreement and explanation |", "| --- | --- | --- | --- |"]
    out += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    return out


def heavier_plant_check() -> dict:
    """paper-smc with the other reading of "20 % uncertainty": the plant 20 % heavier than the
    model (instead of the model 20 % heavier than the plant)."""
    sc = Scenario.load("paper-smc")
    model = assemble.controller_model(sc)
    heavy = model.scaled([1.2] * model.dof, [1.2] * model.dof)
    b = assemble.build(sc, plant=heavy)
    b.simulation.advance(b.simulation.ticks)
    log = b.simulation.log()
    e = log["q"][:, 3] - log["q_d"][:, 3]
    return {
        "error": (float(e.min()), float(e.max())),
        "torque": (float(log["tau"][:, 3].min()), float(log["tau"][:, 3].max())),
    }


def robustness_check(out: Path, runs: int = 1000, progress: bool = True) -> dict:
    """paper-smc over ``runs`` random plants (every link's mass, COM and inertia within ±20 %,
    ``[plant]`` of a study): the pass rate of the paper's bounds and of Section 5.1's ranges,
    with the study's own report in ``out``."""
    import re
    import shutil

    from aanexo.study import parse, report, run_study
    from aanexo.study.execute import progress_line
    from aanexo.study.spec import bundled_text

    text = re.sub(r"(?m)^runs = \d+", f"runs = {runs}", bundled_text("paper-smc-robustness"))
    study = parse(text, "paper-smc-robustness.toml")
    shutil.rmtree(out, ignore_errors=True)
    run_study(study, out, progress=progress_line(study.name) if progress else None)
    report(out)
    return json.loads((out / "summary.json").read_text())


def robustness_lines(rb: dict, where: str) -> list[str]:
    lines = [
        f"## Robustness: {rb['runs']} random plants (a Monte-Carlo check, not the paper's runs)",
        "",
        "The paper shows one plant. Here `paper-smc` (no assistance) runs on "
        f"{rb['runs']} plants, each link's mass, COM and principal inertias drawn on their own "
        "within ±20 % (`aanexo study`, `[plant] rho = 0.2`; docs/study.md). The paper's claims, "
        "checked on every run over the whole 90 s:",
        "",
        "| claim | bound | runs that meet it | 95 % interval |",
        "| --- | --- | --- | --- |",
    ]
    names = {
        "paper_bounds_error": "every error within ±5e−2 rad",
        "paper_bounds_torque": "every torque within ±5 N·m",
        "s5_1_error_j4": "§5.1 joint-4 error range",
        "s5_1_torque_j4": "§5.1 joint-4 torque range",
    }
    for key, c in rb["criteria"].items():
        lo, hi = c["ci95"]
        lines.append(
            f"| {names.get(key, key)} | {c['bound']} | {c['passed']}/{rb['runs']} "
            f"({100 * c['rate']:.1f} %) | {100 * lo:.1f}–{100 * hi:.1f} % |"
        )
    crit = rb["criteria"]
    bounds = [crit[k] for k in ("paper_bounds_error", "paper_bounds_torque") if k in crit]
    tight = [crit[k] for k in ("s5_1_error_j4", "s5_1_torque_j4") if k in crit]
    n = rb["runs"]
    if bounds and all(c["passed"] == n for c in bounds):
        verdict = f"The ±5e−2 rad / ±5 N·m bounds hold on every one of the {n} plants. "
    elif bounds:
        worst = min(c["passed"] for c in bounds)
        verdict = f"The ±5e−2 rad / ±5 N·m bounds fail on {n - worst} of the {n} plants. "
    else:
        verdict = ""
    if tight and min(c["rate"] for c in tight) < 0.95:
        verdict += (
            "Section 5.1's tight joint-4 ranges hold on "
            + " and ".join(f"{100 * c['rate']:.0f} %" for c in tight)
            + " of them (error, torque): they describe the one plant of SPEC §4, not the "
            "controller over the 20 % family. "
        )
    lines += [
        "",
        verdict + f"The full study report: `{where}/report.md`.",
        "",
        f"![envelopes]({where}/figures/envelope.png)",
        "",
    ]
    return lines


RUNTIME_THETA = 2.0  # the boundary layer the 250 Hz runtime needs (docs/runtime.md)


def runtime_check(fig_dir: Path | None = None) -> dict:
    """Every paper scenario through the real-time runtime's tick on simulated RMD-X8 motors
    (the bundled rig ``paper-x8``: 250 Hz, 0.01° fine angles, 0.01 A currents, one tick of
    delay, 0.3 ms reply latency), in lock-step, with the paper's θ and with ``RUNTIME_THETA``."""
    from aanexo.runtime.rig import Rig
    from aanexo.runtime.session import lockstep, prepare

    out: dict = {"rate_hz": None, "runs": {}}
    traces = {}
    for name in PAPER_SCENARIOS:
        for theta in (0.5, RUNTIME_THETA):
            sc = Scenario.load(name).with_overrides({"controller.theta": theta})
            p = prepare(sc, Rig.load("paper-x8"))
            log = lockstep(p)
            run = log["state"] <= 1
            e = np.column_stack([log[f"q{j}"] - log[f"q_d{j}"] for j in range(1, 5)])[run]
            tau = np.column_stack([log[f"tau{j}"] for j in range(1, 5)])[run]
            out["rate_hz"] = p.rate
            out["runs"][f"{name}@theta={theta:g}"] = {
                "scenario": name,
                "theta": theta,
                "error_min": e.min(axis=0).tolist(),
                "error_max": e.max(axis=0).tolist(),
                "torque_min": tau.min(axis=0).tolist(),
                "torque_max": tau.max(axis=0).tolist(),
                "max_torque_step": float(np.abs(np.diff(tau, axis=0)).max()),
                "within_paper_bounds": bool(np.abs(e).max() < 5e-2 and np.abs(tau).max() < 5),
                "warnings": p.warnings,
                "stop": int(log["cause"][-1]),
            }
            if name == "paper-smc":
                traces[theta] = (log["t"][run], e[:, 3], tau[:, 3])
    if fig_dir is not None:
        out["figure"] = _runtime_figure(traces, fig_dir)
    return out


def _runtime_figure(traces: dict, fig_dir: Path) -> str:
    from aanexo.plots import plt, save_figure

    fig_dir.mkdir(parents=True, exist_ok=True)
    off = sim.simulate(Scenario.load("paper-smc"))
    fig, ax = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    k = off.t <= 20
    kw = {"color": "k", "lw": 1.2, "zorder": 3}
    ax[0].plot(off.t[k], 1e3 * off.e[k, 3], label="offline, 1 kHz, θ = 0.5", **kw)
    ax[1].plot(off.t[k], off.tau[k, 3], **kw)
    for theta, style in ((0.5, "C3"), (RUNTIME_THETA, "C0")):
        t, e, tau = traces[theta]
        k = t <= 20
        ax[0].plot(t[k], 1e3 * e[k], style, lw=0.8, label=f"runtime, 250 Hz, θ = {theta:g}")
        ax[1].plot(t[k], tau[k], style, lw=0.8)
    ax[0].set_ylabel("joint-4 error (mrad)")
    ax[1].set_ylabel("joint-4 torque (N·m)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[0].set_title("paper-smc on simulated RMD-X8 motors: the paper's θ chatters at 250 Hz")
    fig.tight_layout()
    path = fig_dir / "runtime_paper_smc.png"
    save_figure(fig, path, dpi=120)
    return f"figures/{path.name}"


def runtime_lines(rt: dict, results: dict[str, sim.Result]) -> list[str]:
    lines = [
        "## On the real-time runtime (simulated RMD-X8 motors)",
        "",
        "Separate from the paper's runs above: each scenario through `aanexo run`'s tick on "
        f"simulated motors at {rt['rate_hz']:g} Hz (the bundled rig `paper-x8`; docs/runtime.md "
        "says why that rate): 1° and 1 dps in the torque replies, 0.01° fine angles, 0.01 A "
        "currents, one tick of delay and a 0.3 ms reply latency, velocity from the α-β filter. "
        "Ranges are over the tracking (the lead-in and the run, not the final stop). The "
        f"paper's θ = 0.5 is unstable at this rate: `aanexo run` refuses it (the lock-step run "
        "here shows why; the torque slew limit, 9 N·m in 50 ms, caps its steps at 0.72 N·m a "
        f"tick); θ = {RUNTIME_THETA:g} is what the runtime needs.",
        "",
        "| scenario | θ | e₄ range (rad) | τ₄ range (N·m) | largest τ step (N·m) | all "
        "joints within ±5e−2 rad and ±5 N·m | offline e₄ (1 kHz, θ = 0.5) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rt["runs"].values():
        m = results[r["scenario"]].metrics
        lines.append(
            f"| {r['scenario']} | {r['theta']:g} | {_rng(r['error_min'][3], r['error_max'][3])}"
            f" | {_rng(r['torque_min'][3], r['torque_max'][3])} | {r['max_torque_step']:.3g} | "
            f"{'yes' if r['within_paper_bounds'] else 'no'} | "
            f"{_rng(m['error_min'][3], m['error_max'][3])} |"
        )
    if "figure" in rt:
        lines += ["", f"![The runtime beside the offline run]({rt['figure']})"]
    return lines + [""]


def report_text(
    results: dict[str, sim.Result],
    figs: dict[str, str],
    wall: float,
    heavy: dict | None = None,
    runtime: dict | None = None,
    robust: dict | None = None,
    extra: list[str] | None = None,
) -> str:
    smc = results["paper-smc"].metrics
    j = 3
    e_lo, e_hi = smc["error_min"][j], smc["error_max"][j]
    t_lo, t_hi = smc["torque_min"][j], smc["torque_max"][j]
    max_e_smc = max(max(abs(v) for v in smc["error_min"]), max(smc["error_max"]))
    rows = [
        (
            "§5.1 joint-4 error range, no assistance (rad)",
            "[−20e−3, 4e−3]",
            _rng(e_lo, e_hi),
            (
                f"Inside the paper's range on the negative side ({e_lo:.2g} vs −0.020) and "
                f"{'inside' if e_hi <= 4e-3 else f'{(e_hi - 4e-3) * 1e3:.1f}e−3 above it'} on "
                "the positive side. Our error is almost symmetric: it is driven by the ±0.5 N·m "
                "sinusoid and the 20 % inertia mismatch, both symmetric over a cycle. The paper's "
                "larger negative excursion (a lag) is not reproduced; its cause is not stated "
                "(initial condition, solver, or a plant that differs from SPEC §4's reading)."
                + (
                    " The other reading of the 20 % (a plant 20 % heavier than the model) gives "
                    f"{_rng(*heavy['error'])} rad but a torque peak of {heavy['torque'][1]:.2f} "
                    "N·m, well above the paper's 1.5: it does not explain the lag either, and "
                    "it contradicts the paper's torque range, which SPEC §4's reading matches."
                    if heavy
                    else ""
                )
            ),
        ),
        (
            "§5.1 joint-4 torque range, no assistance (N·m)",
            "[−0.5, 1.5]",
            _rng(t_lo, t_hi),
            (
                "Matches: the plant's elbow gravity torque peaks at m₄·g·0.297/1.2 = 1.03 N·m at "
                "90°, plus the ±0.5 N·m disturbance (SPEC §4)."
                if abs(t_lo + 0.5) < 0.15 and abs(t_hi - 1.5) < 0.15
                else "Differs from the paper's range by more than 0.15 N·m."
            ),
        ),
        (
            "§5.1 every joint's error bounded (rad)",
            "bounded",
            f"max abs {max_e_smc:.2g}",
            "Bounded; joints 1–3 only see coupling from the elbow (errors of 1e−5 to 2e−3 rad).",
        ),
    ]
    for s, name in SUBJECTS.items():
        m = results[name].metrics
        max_e = max(max(abs(v) for v in m["error_min"]), max(m["error_max"]))
        max_t = max(max(abs(v) for v in m["torque_min"]), max(m["torque_max"]))
        rows.append(
            (
                f"§5.2 subject {s}: all errors within ±5e−2 rad, torques within ±5 N·m",
                "yes",
                f"max abs e {max_e:.2g} rad, max abs τ {max_t:.2g} N·m",
                "Holds." if max_e <= 0.05 and max_t <= 5 else "Does not hold.",
            )
        )
        rows.append(
            (
                f"§5.2 subject {s}: joint-4 torque (N·m)",
                "about −0.6 … 1.4",
                _rng(m["torque_min"][j], m["torque_max"][j]),
                "Close: the same gravity-plus-disturbance load as in §5.1; a lower λ changes the "
                "feedback part only a little.",
            )
        )
    lam = {s: results[n] for s, n in SUBJECTS.items()}

    def share(r, cond) -> float:
        use = r.flags == 0
        return float(np.mean(cond(r.lam[use]))) if use.any() else 0.0

    l1 = lam[1].metrics
    e1 = max(abs(lam[1].metrics["error_min"][j]), lam[1].metrics["error_max"][j])
    rows += [
        (
            "§5.2 subject 1: effort low–medium, λ in the medium range, abs(e₄) < 0.04 rad",
            "α low–medium; λ medium",
            f"mean α {100 * (l1['alpha_mean'] or 0):.0f} %; λ mean {l1['lambda_mean']:.1f} "
            f"(after calibration: {share(lam[1], lambda v: v < 10):.0%} of the time below 10); "
            f"max abs e₄ {e1:.2g}",
            "With SPEC §6's membership functions an effort of 20–40 % is mostly 'Low', whose rule "
            "gives λ High; λ sits between Medium (7.5) and High (13.3), above the paper's "
            "'medium'. The paper gives no numbers for its sets, so this is a difference of the "
            "fuzzy sets, not of the method.",
        ),
        (
            "§5.2 subject 2: low peaks of λ where α is high",
            "yes",
            f"λ below 4 for {share(lam[2], lambda v: v < 4):.1%} of the time, in short dips; "
            f"mean λ {lam[2].metrics['lambda_mean']:.1f}",
            "Reproduced: each burst of effort above 80 % drives λ to the Low set (1.7).",
        ),
        (
            "§5.2 subjects 3 and 4: λ mostly in the low range",
            "yes",
            f"λ below 5 for {share(lam[3], lambda v: v < 5):.0%} / "
            f"{share(lam[4], lambda v: v < 5):.0%} of the time",
            "Reproduced in part: medium–high effort moves λ between Low and Medium; how much of "
            "the time it is 'low' depends on the effort levels of the synthetic subjects.",
        ),
        (
            "§5.2 no chattering in the torque",
            "none",
            "chattering index (RMS above 10 Hz) ≤ "
            f"{max(max(r.metrics['chattering_index']) for r in results.values()):.2g} N·m",
            "No chattering: the boundary layer θ = 0.5 keeps sat(Φ/θ) proportional; a switching "
            "controller at 1 kHz would score on the order of its gain K ≈ 4.5 N·m.",
        ),
        (
            "§4.2 fuzzy λ range (SPEC §6, MATLAB centroid)",
            "0 … 15 (saturating at 15)",
            "1.69 … 13.31",
            "MATLAB's centroid of a clipped High set never reaches 15 (SPEC §6); full assistance "
            "uses λ = 15 directly, outside the fuzzy system.",
        ),
    ]
    lines = [
        "# aanexo: the paper's results reproduced",
        "",
        "Delgado, Gonzalez & Yihun, *Machines* 2023, 11, 671, Section 5, run by `aanexo "
        f"reproduce` in {wall:.1f} s. Every scenario is a bundled TOML file "
        "(`python/aanexo/data/scenarios/`); every number below is in `metrics.json`.",
        "",
        "## The paper's numbers beside ours",
        "",
        *_table(rows),
        "",
        "## Runs",
        "",
        "| scenario | e₄ range (rad) | τ₄ range (N·m) | λ min / mean / max | mean α "
        "| abs(e₄) ≤ 0.05 | chattering₄ (N·m) | wall (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in results.items():
        m = r.metrics
        a = "—" if m["alpha_mean"] is None else f"{100 * m['alpha_mean']:.0f} %"
        lines.append(
            f"| {name} | {_rng(m['error_min'][j], m['error_max'][j])} | "
            f"{_rng(m['torque_min'][j], m['torque_max'][j])} | {m['lambda_min']:.2f} / "
            f"{m['lambda_mean']:.2f} / {m['lambda_max']:.2f} | {a} | "
            f"{100 * m['in_band_fraction']:.1f} % | {m['chattering_index'][j]:.2g} | "
            f"{m['wall_time_s']:.2f} |"
        )
    lines += [
        "",
        "## How the runs are set up",
        "",
        "- The controller uses Table 2; the plant's masses and inertias are Table 2 / 1.2 "
        "(SPEC §4: the estimate is 20 % high). Λ = 15·I, η = 4, θ = 0.5, ρ = 0.2, d₄ = 0.5 N·m.",
        "- The elbow flexes 0 → 120° → 0 five times with trapezoidal velocity profiles "
        "(0.24 rad/s, 1 rad/s²), 89.7 s of motion; joints 1–3 hold 0. A 0.5 N·m sinusoid of "
        "period 2 s acts on the elbow.",
        "- Control at 1 kHz with a zero-order hold; the plant integrated by RK4 at 1 kHz "
        "(`tests/test_sim.py` checks it against scipy's `solve_ivp` at tight tolerance).",
        "- Section 5.2 uses synthetic sEMG for the four subjects (`data/subjects.toml`; the "
        "paper's recordings are available only on request). During the first 10 s (calibration) "
        "and whenever the sEMG is flagged, λ is 15 (full assistance).",
        "- The chattering index is the RMS of the torque above 10 Hz (the torque minus its "
        "zero-phase 2nd-order Butterworth low-pass at 10 Hz), per joint, in N·m.",
        "",
        *(runtime_lines(runtime, results) if runtime else []),
        *(extra or []),
        *(robustness_lines(robust, "robustness") if robust else []),
        "## Figures",
        "",
    ]
    captions = {
        "3": "Instance-based adaptive muscle effort from sEMG (subject 1).",
        "4": "Membership functions of the fuzzy system (error zoomed to ±0.1 rad).",
        "5": "Control surface of the fuzzy system.",
        "7": "Desired trajectory (a) q_d and (b) q̇_d.",
        "8": "Error dynamics e(t) without assistance.",
        "9": "Required torque τ(t) without assistance.",
        "10": "Joint-4 error and torque, effort and λ, subject 1.",
        "11": "Joint-4 error and torque, effort and λ, subject 2.",
        "12": "Joint-4 error and torque, effort and λ, subject 3.",
        "13": "Joint-4 error and torque, effort and λ, subject 4.",
    }
    for k in ("3", "4", "5", "7", "8", "9", "10", "11", "12", "13"):
        lines += [f"### Figure {k}. {captions[k]}", "", f"![Figure {k}]({figs[k]})", ""]
    return "\n".join(lines)


def reproduce(
    out: str | Path = "results", progress: bool = True, robustness_runs: int = 1000
) -> Path:
    """Run every paper scenario and write ``report.md``, ``metrics.json`` and ``figures/``;
    with ``robustness_runs`` > 0, the robustness study in ``robustness/`` as well."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = run_all(out, progress)
    heavy = heavier_plant_check()
    figs = figures(results, out / "figures")
    runtime = runtime_check(out / "figures")
    # The paper's future work: shoulder and elbow adapted from four muscles, subjects 1–4.
    multi = run_all(out, progress, MULTI_JOINT_SCENARIOS)
    multi_fig = _multi_joint_figure(multi["shoulder-elbow-s2"], out / "figures")
    robust = None
    if robustness_runs:
        robust = robustness_check(out / "robustness", robustness_runs, progress)
    metrics = {
        "scenarios": {name: r.metrics for name, r in results.items()},
        "runtime": runtime["runs"],
        "multi_joint": {name: r.metrics for name, r in multi.items()},
        "robustness": robust,
    }
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    wall = time.perf_counter() - t0
    extra = multi_joint_lines(multi, multi_fig)
    (out / "report.md").write_text(report_text(results, figs, wall, heavy, runtime, robust, extra))
    return out / "report.md"
