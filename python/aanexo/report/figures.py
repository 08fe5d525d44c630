"""The figures of ``aanexo reproduce``, drawn from the experiments' data (nothing here runs a
simulation): the paper's Figures 3–5 and 7–13, the runtime beside the offline run, the
multi-joint scenario and the paper's law beside the baselines. Each function returns the
figure's path relative to the report."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aanexo import sim
from aanexo.fuzzy import FuzzySystem
from aanexo.report.experiments import (
    RUNTIME_THETA,
    SUBJECTS,
    Baselines,
    Experiments,
    RuntimeCheck,
)


@dataclass
class Figures:
    """Relative paths: the paper's figures by number ("3" … "13"), and the two of our own."""

    paper: dict[str, str] = field(default_factory=dict)
    runtime: str | None = None
    multi_joint: str | None = None
    baselines: str | None = None


def draw(exp: Experiments, fig_dir: Path) -> Figures:
    """Every figure the experiments have data for."""
    figs = Figures(paper=paper_figures(exp.paper, fig_dir))
    if exp.runtime is not None:
        figs.runtime = runtime_figure(exp.paper["paper-smc"], exp.runtime, fig_dir)
    if "shoulder-elbow-s2" in exp.multi_joint:
        figs.multi_joint = multi_joint_figure(exp.multi_joint["shoulder-elbow-s2"], fig_dir)
    if exp.baselines is not None:
        figs.baselines = baselines_figure(exp.baselines, fig_dir)
    return figs


def _rel(path: Path) -> str:
    return f"figures/{path.name}"


def paper_figures(results: dict[str, sim.Result], fig_dir: Path) -> dict[str, str]:
    """The paper's Figures 3–5 and 7–13 from its five runs, by figure number."""
    from aanexo import plots

    fig_dir.mkdir(parents=True, exist_ok=True)
    smc = results["paper-smc"]
    made: dict[str, str] = {}

    def path(number: str, name: str) -> Path:
        made[number] = f"figures/{name}"
        return fig_dir / name

    plots.plot_effort(
        results[SUBJECTS[1]].effort_trace(),
        path("3", "fig03_effort_subject1.png"),
        title="Figure 3: adaptive sEMG effort, subject 1, 90 s of elbow flexion",
        unit="mV",
    )
    fis = FuzzySystem.paper()
    plots.plot_surface(fis, path("5", "fig05_fis_surface.png"), xlim=(-0.1, 0.1))
    plots.plot_membership(fis, path("4", "fig04_membership.png"), xlims={0: (-0.1, 0.1)})
    plots.plot_trajectory(smc, path("7", "fig07_trajectory.png"))
    plots.plot_errors(smc, path("8", "fig08_errors.png"))
    plots.plot_torques(smc, path("9", "fig09_torques.png"))
    for s, name in SUBJECTS.items():
        plots.plot_aan(results[name], path(str(9 + s), f"fig{9 + s}_subject{s}.png"))
    return made


def runtime_figure(offline: sim.Result, rt: RuntimeCheck, fig_dir: Path) -> str:
    """paper-smc's joint 4 over the first 20 s: the offline run (1 kHz, ``offline``) beside the
    runtime's at the paper's θ and at ``RUNTIME_THETA``."""
    from aanexo.plots import plt, save_figure

    fig_dir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    k = offline.t <= 20
    kw = {"color": "k", "lw": 1.2, "zorder": 3}
    ax[0].plot(offline.t[k], 1e3 * offline.e[k, 3], label="offline, 1 kHz, θ = 0.5", **kw)
    ax[1].plot(offline.t[k], offline.tau[k, 3], **kw)
    for theta, style in ((0.5, "C3"), (RUNTIME_THETA, "C0")):
        r = rt.paper_smc[theta]
        k = r.t <= 20
        ax[0].plot(r.t[k], 1e3 * r.e[k, 3], style, lw=0.8, label=f"runtime, 250 Hz, θ = {theta:g}")
        ax[1].plot(r.t[k], r.tau[k, 3], style, lw=0.8)
    ax[0].set_ylabel("joint-4 error (mrad)")
    ax[1].set_ylabel("joint-4 torque (N·m)")
    ax[1].set_xlabel("time (s)")
    ax[0].legend(loc="upper right", fontsize=8)
    ax[0].set_title("paper-smc on simulated RMD-X8 motors: the paper's θ chatters at 250 Hz")
    fig.tight_layout()
    path = fig_dir / "runtime_paper_smc.png"
    save_figure(fig, path, dpi=120)
    return _rel(path)


def multi_joint_figure(r: sim.Result, fig_dir: Path) -> str:
    """A multi-joint run: each adapted joint's error, effort and λ."""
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
    return _rel(path)


def baselines_figure(bl: Baselines, fig_dir: Path) -> str:
    """Every law on the subjects: (a) the elbow's error over the first repeat on subject 2 (or
    the first subject run), one line per law; (b) each run's elbow RMS error against the
    robot's positive work, one colour per law, one marker per subject (the error on a log
    scale; a run that left the joint range is left out, and the title says so)."""
    from matplotlib.ticker import NullFormatter

    from aanexo.plots import plt, save_figure

    names = list(bl.runs)
    shown = SUBJECTS[2] if SUBJECTS[2] in bl.runs else names[0]
    law_names = list(bl.runs[shown])
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [1.6, 1]})
    clip = 0.1
    for k, law in enumerate(law_names):
        r = bl.runs[shown][law]
        first = r.t <= 18.0  # the elbow's first repeat (17.9 s)
        paper = law == "aan-fuzzy-smc"
        ax[0].plot(
            r.t[first],
            1e3 * np.clip(r.e4[first], -clip, clip),
            color=f"C{k}",
            lw=1.6 if paper else 0.9,
            zorder=5 if paper else 2,
            label=law,
        )
    calib = bl.calibration_s
    if calib and calib < 18.0:
        ax[0].axvline(calib, color="0.3", ls=":", lw=0.8)
        ax[0].text(calib, -95, " calibration ends", fontsize=7, color="0.3")
    ax[0].set_ylim(-1.05e3 * clip, 1.05e3 * clip)
    ax[0].axhspan(-50, 50, color="0.9", zorder=0)
    ax[0].set_xlabel("time (s)")
    ax[0].set_ylabel(f"elbow error (mrad, clipped at ±{1e3 * clip:g})")
    ax[0].set_title(f"(a) {shown}, the first repeat; grey: the paper's ±0.05 rad")
    ax[0].legend(loc="lower left", fontsize=7, ncol=2)
    markers = "osD^v<>p"
    left = []
    for k, law in enumerate(law_names):
        for i, name in enumerate(names):
            run = bl.runs[name][law]
            if run.within_limits_fraction < 1.0:  # it left the joint range: off this scale
                if law not in left:
                    left.append(law)
                continue
            m = run.metrics
            ax[1].scatter(
                m["error_rms"][3],
                sum(m["exo_positive_work"]),
                color=f"C{k}",
                marker=markers[i % len(markers)],
                s=28,
                label=law if i == 0 else None,
            )
    for i, name in enumerate(names):
        ax[1].scatter(
            [], [], facecolors="none", edgecolors="k", marker=markers[i % len(markers)], label=name
        )
    ax[1].set_xscale("log")
    ax[1].set_xlabel("elbow RMS error (rad)")
    ax[1].set_ylabel("robot's positive work, all joints (J)")
    ax[1].xaxis.set_minor_formatter(NullFormatter())
    out = f"\nnot shown, out of the joint range: {', '.join(left)}" if left else ""
    ax[1].set_title(f"(b) each run: error against the robot's work{out}", fontsize=9)
    ax[1].legend(fontsize=6, loc="upper left", ncol=2)
    for a in ax:
        a.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig_dir.mkdir(parents=True, exist_ok=True)
    path = fig_dir / "baselines.png"
    save_figure(fig, path, dpi=120)
    return _rel(path)
