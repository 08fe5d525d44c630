"""The figures of ``aanexo reproduce``, drawn from the experiments' data (nothing here runs a
simulation): the paper's Figures 3–5 and 7–13, the runtime beside the offline run, and the
multi-joint scenario. Each function returns the figure's path relative to the report."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from aanexo import sim
from aanexo.fuzzy import FuzzySystem
from aanexo.report.experiments import RUNTIME_THETA, SUBJECTS, Experiments, RuntimeCheck


@dataclass
class Figures:
    """Relative paths: the paper's figures by number ("3" … "13"), and the two of our own."""

    paper: dict[str, str] = field(default_factory=dict)
    runtime: str | None = None
    multi_joint: str | None = None


def draw(exp: Experiments, fig_dir: Path) -> Figures:
    """Every figure the experiments have data for."""
    figs = Figures(paper=paper_figures(exp.paper, fig_dir))
    if exp.runtime is not None:
        figs.runtime = runtime_figure(exp.paper["paper-smc"], exp.runtime, fig_dir)
    if "shoulder-elbow-s2" in exp.multi_joint:
        figs.multi_joint = multi_joint_figure(exp.multi_joint["shoulder-elbow-s2"], fig_dir)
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
