"""The experiments of ``aanexo reproduce``: each runs simulations and returns data — the runs'
:class:`~aanexo.sim.Result` objects or a small dataclass — and writes no markdown and no figure.

- :func:`run_all`: the bundled scenarios (the paper's Section 5, or the multi-joint ones);
- :func:`heavier_plant_check`: ``paper-smc`` with the other reading of "20 % uncertainty";
- :func:`runtime_check`: every paper scenario through the real-time runtime's tick;
- :func:`robustness_check`: ``paper-smc`` over random plants, with exact pass-rate intervals;
- :func:`baselines_check`: the four subjects with every built-in law (the paper's and the
  field's baselines), on the same plant and the same sEMG;
- :func:`run`: all of them, as :class:`Experiments`, and :meth:`Experiments.metrics` the
  ``metrics.json`` that holds every number of the report.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aanexo import assemble, laws, sim
from aanexo.scenario import MULTI_JOINT_SCENARIOS, PAPER_SCENARIOS, Scenario

SUBJECTS = {1: "paper-aan-s1", 2: "paper-aan-s2", 3: "paper-aan-s3", 4: "paper-aan-s4"}
RUNTIME_THETA = 2.0  # the boundary layer the 250 Hz runtime needs (docs/runtime.md)
ROBUSTNESS_RUNS = 200  # random plants by default: `make run` in about 70 s on two idle cores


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


@dataclass
class HeavierPlant:
    """Joint 4's error and torque ranges, ``(min, max)``, of ``paper-smc`` on the heavier plant."""

    error: tuple[float, float]
    torque: tuple[float, float]


def heavier_plant_check() -> HeavierPlant:
    """paper-smc with the other reading of "20 % uncertainty": the plant 20 % heavier than the
    model (instead of the model 20 % heavier than the plant)."""
    sc = Scenario.load("paper-smc")
    model = assemble.controller_model(sc)
    heavy = model.scaled([1.2] * model.dof, [1.2] * model.dof)
    b = assemble.build(sc, plant=heavy)
    b.simulation.advance(b.simulation.ticks)
    log = b.simulation.log()
    e = log["q"][:, 3] - log["q_d"][:, 3]
    return HeavierPlant(
        error=(float(e.min()), float(e.max())),
        torque=(float(log["tau"][:, 3].min()), float(log["tau"][:, 3].max())),
    )


@dataclass
class RuntimeRun:
    """One scenario at one θ through the runtime, over its tracking (the lead-in and the run,
    not the final stop): the per-joint ranges, the largest torque step from one tick to the
    next, whether every joint kept within the paper's ±5e−2 rad and ±5 N·m, ``prepare``'s
    warnings and the stop cause of the last tick."""

    scenario: str
    theta: float
    error_min: list[float]
    error_max: list[float]
    torque_min: list[float]
    torque_max: list[float]
    max_torque_step: float
    within_paper_bounds: bool
    warnings: list[str]
    stop: int


@dataclass
class RuntimeCheck:
    """:func:`runtime_check`'s runs by ``NAME@theta=θ``, and paper-smc's tracking at each θ."""

    rate_hz: float
    runs: dict[str, RuntimeRun]
    paper_smc: dict[float, sim.Result]


def runtime_check() -> RuntimeCheck:
    """Every paper scenario through the real-time runtime's tick on simulated RMD-X8 motors
    (the bundled rig ``paper-x8``: 250 Hz, 0.01° fine angles, 0.01 A currents, one tick of
    delay, 0.3 ms reply latency), in lock-step, with the paper's θ and with ``RUNTIME_THETA``.
    The ranges are the tracking's :meth:`~aanexo.sim.Result.compute_metrics`."""
    from aanexo.runtime.exits import CAUSE_END
    from aanexo.runtime.lockstep import lockstep
    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.review import tracking_result
    from aanexo.runtime.rig import Rig

    rate = 0.0
    runs: dict[str, RuntimeRun] = {}
    paper_smc: dict[float, sim.Result] = {}
    for name in PAPER_SCENARIOS:
        for theta in (0.5, RUNTIME_THETA):
            sc = Scenario.load(name).with_overrides({"controller.theta": theta})
            p = prepare(sc, Rig.load("paper-x8"))
            log = lockstep(p)
            r = tracking_result(p.scenario, log)
            m = r.metrics
            rate = p.rate
            runs[f"{name}@theta={theta:g}"] = RuntimeRun(
                scenario=name,
                theta=theta,
                error_min=m["error_min"],
                error_max=m["error_max"],
                torque_min=m["torque_min"],
                torque_max=m["torque_max"],
                max_torque_step=float(np.abs(np.diff(r.tau, axis=0)).max()),
                within_paper_bounds=int(log["cause"][-1]) == CAUSE_END
                and max_abs(m, "error") < 5e-2
                and max_abs(m, "torque") < 5,
                warnings=p.warnings,
                stop=int(log["cause"][-1]),
            )
            if name == "paper-smc":
                paper_smc[theta] = r
    return RuntimeCheck(rate_hz=rate, runs=runs, paper_smc=paper_smc)


def max_abs(metrics: dict, name: str) -> float:
    """The largest absolute value over every joint of a run's ``NAME_min`` and ``NAME_max``
    (``name`` is ``error`` or ``torque``)."""
    return max(-min(metrics[f"{name}_min"]), max(metrics[f"{name}_max"]))


@dataclass
class Criterion:
    """One of the study's criteria over the random plants: the plants that met it, their share,
    and the share's exact (Clopper–Pearson) 95 % interval."""

    bound: str
    passed: int
    rate: float
    ci95: tuple[float, float]


@dataclass
class Robustness:
    """:func:`robustness_check`: the plants, each criterion, the study's own ``summary.json`` and
    the folder holding the study (its ``report.md`` and ``figures/envelope.png``)."""

    runs: int
    criteria: dict[str, Criterion]
    summary: dict[str, Any]
    folder: Path


def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    """The exact two-sided 95 % interval of a proportion ``k / n`` (Clopper–Pearson): with every
    one of ``n`` runs passing, its lower end is 0.025 ** (1 / n)."""
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    return (float(ci.low), float(ci.high))


def robustness_check(out: Path, runs: int = ROBUSTNESS_RUNS, progress: bool = True) -> Robustness:
    """paper-smc over ``runs`` random plants (every link's mass, COM and inertia within ±20 %,
    ``[plant]`` of a study): how many meet the paper's bounds and Section 5.1's ranges, with the
    study (its runs, and the study's own report) in ``out``."""
    import json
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
    summary = json.loads((out / "summary.json").read_text())
    n = summary["runs"]
    criteria = {
        name: Criterion(c["bound"], c["passed"], c["rate"], clopper_pearson(c["passed"], n))
        for name, c in summary["criteria"].items()
    }
    return Robustness(runs=n, criteria=criteria, summary=summary, folder=out)


@dataclass
class BaselineRun:
    """One subject with one law (offline, 1 kHz): its :meth:`~aanexo.sim.Result.compute_metrics`
    and what the section adds from the same arrays — the largest torque and error on any joint,
    the robot's torque impulse ∫|τ| dt over the joints (N·m·s) and the share of the ticks with
    every joint inside the model's position limits."""

    scenario: str
    law: str
    metrics: dict[str, Any]
    peak_torque: float
    max_error: float
    impulse: float
    within_limits_fraction: float
    #: The elbow's error over the run, every ``BASELINE_STRIDE``-th tick, for the figure.
    t: np.ndarray = field(repr=False)
    e4: np.ndarray = field(repr=False)

    def summary(self) -> dict[str, Any]:
        """Its numbers for ``metrics.json``."""
        return {
            **self.metrics,
            "peak_torque": self.peak_torque,
            "max_error": self.max_error,
            "exo_impulse": self.impulse,
            "within_limits_fraction": self.within_limits_fraction,
        }


@dataclass
class Baselines:
    """:func:`baselines_check`: the runs by scenario, then by law (the engine's table's order),
    and the duration each ran (the scenario's own unless shortened)."""

    runs: dict[str, dict[str, BaselineRun]]
    duration_s: float
    #: Whether the runs were cut short of the scenarios' own duration.
    shortened: bool = False
    #: The sEMG calibration (s): full assistance, and the sEMG laws' fallback, until then.
    calibration_s: float = 0.0

    def reads_the_semg(self, law: str) -> bool:
        """Whether ``law``'s tracking differs from subject to subject (the subjects differ only
        in the sEMG): measured, not assumed — the elbow's error and the torque's numbers."""
        rows = [by_law[law] for by_law in self.runs.values()]

        def key(r: BaselineRun) -> tuple:
            return (r.peak_torque, r.max_error, r.impulse, tuple(r.metrics["error_rms"]))

        return any(key(r) != key(rows[0]) or not np.array_equal(r.e4, rows[0].e4) for r in rows[1:])


BASELINE_STRIDE = 10  # ticks: the figure's elbow error at 100 Hz


def baseline_run(name: str, law: str, r: sim.Result) -> BaselineRun:
    """A finished run of ``name`` with ``law`` as the section keeps it."""
    from aanexo.runtime.subject import effective_limits

    lims = effective_limits(assemble.controller_model(r.scenario), None)
    lo, hi = np.array([x[0] for x in lims]), np.array([x[1] for x in lims])
    inside = np.all((r.q >= lo) & (r.q <= hi), axis=1)
    dt = float(r.t[1] - r.t[0])
    return BaselineRun(
        scenario=name,
        law=law,
        metrics=r.metrics,
        peak_torque=float(np.abs(r.tau).max()),
        max_error=float(np.abs(r.e).max()),
        impulse=float(np.abs(r.tau).sum() * dt),
        within_limits_fraction=float(inside.mean()),
        t=r.t[::BASELINE_STRIDE].copy(),
        e4=r.e[::BASELINE_STRIDE, 3].copy(),
    )


def baselines_check(
    paper: dict[str, sim.Result],
    names: tuple[str, ...] | None = None,
    duration: float | None = None,
    progress: bool = True,
) -> Baselines:
    """Each subject's scenario (``names``, by default the four) with every built-in law
    (``laws.BUILT_IN``, the engine's table) at its defaults: the same plant, disturbance and
    sEMG, only ``controller.law`` changed. The paper's own law is the paper's run
    (``paper[name]``) when it ran for the whole scenario; ``duration`` shortens every run."""
    runs: dict[str, dict[str, BaselineRun]] = {}
    ran = 0.0
    for name in tuple(SUBJECTS.values()) if names is None else names:
        runs[name] = {}
        for law in laws.BUILT_IN:
            over: dict[str, Any] = {"controller.law": law}
            if duration is not None:
                over["scenario.duration"] = duration
            r = paper.get(name) if law == laws.DEFAULT_LAW and duration is None else None
            if r is None:
                bar = sim.progress_bar(f"{name} {law:<17}") if progress else None
                r = sim.simulate(Scenario.load(name).with_overrides(over), progress=bar)
            runs[name][law] = baseline_run(name, law, r)
            ran = float(r.metrics["sim_time_s"])
    calib = float(Scenario.load(next(iter(runs))).raw["emg"]["calibration_s"]) if runs else 0.0
    return Baselines(runs=runs, duration_s=ran, shortened=duration is not None, calibration_s=calib)


@dataclass
class Experiments:
    """Everything ``aanexo reproduce`` ran; the parts left out are ``None`` or empty."""

    paper: dict[str, sim.Result]
    heavier_plant: HeavierPlant | None = None
    runtime: RuntimeCheck | None = None
    multi_joint: dict[str, sim.Result] = field(default_factory=dict)
    robustness: Robustness | None = None
    baselines: Baselines | None = None

    def metrics(self) -> dict[str, Any]:
        """``metrics.json``: every scenario's metrics, the runtime's runs, the multi-joint
        scenarios' metrics, the robustness study's summary (each criterion with its
        Clopper–Pearson interval beside the study's Wilson ``ci95``) and every subject's run
        with every law."""
        rb = None
        if self.robustness is not None:
            rb = dict(self.robustness.summary)
            rb["criteria"] = {
                name: {**c, "ci95_clopper_pearson": list(self.robustness.criteria[name].ci95)}
                for name, c in rb["criteria"].items()
            }
        return {
            "scenarios": {name: r.metrics for name, r in self.paper.items()},
            "runtime": (
                {k: dataclasses.asdict(v) for k, v in self.runtime.runs.items()}
                if self.runtime
                else None
            ),
            "multi_joint": {name: r.metrics for name, r in self.multi_joint.items()},
            "robustness": rb,
            "baselines": (
                {
                    name: {law: r.summary() for law, r in by_law.items()}
                    for name, by_law in self.baselines.runs.items()
                }
                if self.baselines
                else None
            ),
        }


def run(out: Path, progress: bool = True, robustness_runs: int = ROBUSTNESS_RUNS) -> Experiments:
    """Every experiment of the report, the runs saved into ``out/runs`` and the robustness study
    (with ``robustness_runs`` > 0) into ``out/robustness``."""
    paper = run_all(out, progress)
    heavy = heavier_plant_check()
    runtime = runtime_check()
    # The paper's future work: shoulder and elbow adapted from four muscles, subjects 1–4.
    multi = run_all(out, progress, MULTI_JOINT_SCENARIOS)
    robust = None
    if robustness_runs:
        robust = robustness_check(out / "robustness", robustness_runs, progress)
    baselines = baselines_check(paper, progress=progress)
    return Experiments(paper, heavy, runtime, multi, robust, baselines)
