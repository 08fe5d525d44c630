"""A session prepared: a scenario, a rig and (optionally) the person's subject file turned into
the Rust runtime, every check done and nothing sent (:func:`prepare`, :class:`Prepared`). Sessions,
lock-step, the session replay and the report's runtime check all start here.

The rate check follows the law's analysis (``_core.control_laws()``): a sliding mode's boundary
layer (:func:`aanexo.runtime.stability.check`), PD gains (:func:`aanexo.runtime.stability.
pd_check`); a law that declares no gains (a Python law) gets a warning that it was not analysed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aanexo import _core, laws
from aanexo.runtime import stability
from aanexo.runtime.errors import SessionError
from aanexo.runtime.preflight import check_limb
from aanexo.runtime.rig import Rig, RigError
from aanexo.runtime.subject import Subject, effective_limits
from aanexo.scenario import Scenario, ScenarioError, check_period


@dataclass
class Prepared:
    """A session ready to run: the scenario (the rig's sEMG settings in it), the rig, the Rust
    runtime built for them, what :func:`aanexo.assemble.build` made of the scenario (``built``),
    the rate and duration, each bus's load, the warnings, the log row's column ``names``, the
    subject and the rate check's verdicts."""

    scenario: Scenario
    rig: Rig
    runtime: _core.Runtime
    built: object
    rate: float
    duration: float
    loads: list
    warnings: list[str]
    names: list[str]
    subject: Subject | None = None
    #: The rate check's verdict per joint (:mod:`aanexo.runtime.stability`): ``JointCheck`` for
    #: a sliding mode, ``PdCheck`` for PD; none for a law it cannot analyse.
    checks: list = field(default_factory=list)
    #: The law's analysis kind: ``sliding-mode``, ``pd`` or ``""`` (not analysed).
    analysis: str = ""
    #: The law's compute budget per tick in a real-time session, s (``[runtime] law_budget_ms``,
    #: by default ``LAW_BUDGET_SHARE`` of the tick) for a Python law; None for a built-in law
    #: (timed, not budgeted: its time is the engine's, microseconds).
    law_budget_s: float | None = None

    @property
    def law(self) -> str:
        """The control law, as ``[controller] law`` names it."""
        return self.scenario.law

    @property
    def unstable(self) -> str | None:
        """One line naming the setting, the rate and the value that passes, when the rate check
        refuses the law at this rate (None if not): a sliding mode or a PD loop unstable or
        under-damped (one that rings chatters on the person's arm: on the paper's elbow at
        250 Hz the default ``kd = 4`` rings, and in lock-step the elbow met its soft limit
        within a second)."""
        if self.analysis == "pd":
            return self._pd_refused()
        bad = [c for c in self.checks if not c.ok]
        if not bad:
            return None
        theta = self.scenario.raw["controller"]["theta"]
        needed = [c.theta_passing for c in bad]
        what = "; ".join(c.describe(self.rate, hint=False) for c in bad)
        if any(x is None for x in needed):
            fix = "no boundary layer makes it stable: lower lambda or the gains, or raise the rate"
        elif isinstance(theta, list):
            passing = [
                max([float(t)] + [c.theta_passing for c in bad if c.joint == j + 1])
                for j, t in enumerate(theta)
            ]
            fix = f"the smallest that passes: --set controller.theta={_toml_list(passing)}"
        else:
            fix = f"the smallest that passes: --set controller.theta={_round_up(max(needed))}"
            if all(c.theta_needed is not None for c in bad):
                best = _round_up(max(c.theta_needed for c in bad))
                fix += f" ({best} for a damping ratio of {stability.TARGET_DAMPING})"
        return f"controller.theta = {theta} is refused at {self.rate:g} Hz: {what}; {fix}"

    def _pd_refused(self) -> str | None:
        if all(c.ok for c in self.checks):
            return None
        bad = [c for c in self.checks if not c.ok]
        what = "; ".join(c.describe(self.rate, hint=False) for c in bad)
        given = self.scenario.raw["controller"]["kd"]
        kd = f"[{', '.join(f'{x:g}' for x in given)}]" if isinstance(given, list) else f"{given:g}"
        if any(c.kd_hint is None for c in bad):
            fix = (
                f"no kd damps it to {stability.MIN_DAMPING} at this kp: lower kp or raise the rate"
            )
        else:
            hints = [c.kd if c.ok or c.kd_hint is None else c.kd_hint for c in self.checks]
            given = ",".join(f"{x:g}" for x in hints)
            fix = f"the nearest kd that passes: --set controller.kd=[{given}]"
        return f"controller.kd = {kd} is refused at {self.rate:g} Hz: {what}; {fix}"

    def simulated_motors(self, q0, faults=()) -> _core.SimMotors:
        """The rig's motors simulated on the scenario's plant (its disturbances and simulated
        person, and the arm ``faults`` add) from the pose ``q0``, with the motor ``faults``
        injected."""
        from aanexo.runtime.faults import Fault

        b = self.built
        motors = self.rig.by_joint
        sim = _core.SimMotors(
            Fault.plant(b.plant, faults),
            b.disturbances,
            [m.as_config() for m in motors],
            q0,
            human=b.human,
            person=None if b.person is None else {**b.person, "dt": 1.0 / self.rate},
        )
        for f in faults:
            f.apply(sim, len(motors))
        return sim

    def start(self, q0) -> float:
        """Start the runtime from the measured pose ``q0``: the trajectory joined from it, then
        run for the duration. Returns the lead-in, s."""
        sc, n = self.scenario, self.built.model.dof
        return self.runtime.start(
            q0,
            sc.vector("trajectory", "v_max", n),
            sc.vector("trajectory", "a_max", n),
            self.duration,
        )


def _round_up(x: float) -> str:
    """``x`` rounded up to two significant digits, as text."""
    e = math.floor(math.log10(x)) - 1
    v = math.ceil(x / 10**e - 1e-9) * 10**e
    return f"{v:.{max(0, -e)}f}"


def _toml_list(xs: list[float]) -> str:
    return "[" + ",".join(_round_up(x) for x in xs) + "]"


def prepare(
    sc: Scenario,
    rig: Rig,
    rate: float | None = None,
    duration: float | None = None,
    subject: Subject | None = None,
) -> Prepared:
    """Check everything and build the runtime; sends nothing. With a ``subject``, the joint
    limits are the intersection of the model's and the person's, and a trajectory that leaves
    the person's range of motion is refused."""
    from aanexo.assemble import build

    if rig.emg and sc.has_emg:
        # The bench's amplifier and electrodes: their rails and noise floor, not the scenario's.
        sc = sc.with_overrides({f"emg.{k}": v for k, v in rig.emg.items()})

    rt_cfg = rig.runtime
    rate = float(rate if rate is not None else rt_cfg["rate_hz"])
    if not (math.isfinite(rate) and rate > 0):
        raise RigError(f"--rate: must be > 0 Hz, got {rate}")
    rig.check_rate(rate)
    b = build(sc, law_dt=1.0 / rate)  # a Python law is made for the runtime's tick
    n = b.model.dof
    rig.check_model(n)
    if sc.raw["trajectory"]["kind"] == "fourier":
        try:
            check_period(
                sc.raw["trajectory"]["period_s"], rate, f"{sc.source}: trajectory.period_s"
            )
        except ScenarioError as e:
            raise SessionError(str(e)) from None
    if subject is not None:
        subject.check_model(n)
    limits = effective_limits(b.model, subject)
    safety = rig.safety_config(limits)
    fine, status = int(rt_cfg["fine_every"]), int(rt_cfg["status_every"])
    motors = rig.by_joint
    try:
        loads = _core.schedule_load(
            rate, fine, status, [m.bus - 1 for m in motors], [float(x.bitrate) for x in rig.buses]
        )
    except ValueError as e:
        raise RigError(f"{rig.source}: {e}") from None
    try:
        runtime = _core.Runtime(
            b.controller,
            motors=[m.as_config() for m in motors],
            n_buses=len(rig.buses),
            safety=safety,
            schedule={"rate_hz": rate, "fine_every": fine, "status_every": status},
            velocity_bandwidth_hz=float(rt_cfg["velocity_bandwidth_hz"]),
            limits=limits,
        )
    except ValueError as e:
        raise RigError(f"{rig.source}: {e}") from None
    dur = float(duration if duration is not None else sc.duration)
    if not (math.isfinite(dur) and dur > 0):
        raise ScenarioError(f"--duration: must be > 0 s, got {dur}")
    ts = np.arange(0.0, max(b.trajectory.duration, 0.1), 0.05)
    qs, qds, _ = b.trajectory.sample(ts)
    if subject is not None:
        subject.check_path(qs, safety["soft_margin"])
    bandwidth = float(rt_cfg["velocity_bandwidth_hz"])
    warnings = check_limb(sc, rig, b.model, limits, safety, runtime, qs, qds, rate, bandwidth)
    analysis, checks, note = rate_check(sc, b, rate, bandwidth, fine)
    warnings += [ch.describe(rate) for ch in checks if not ch.ok] + ([note] if note else [])
    budget = None
    if laws.is_python(sc.law):
        ms = rt_cfg.get("law_budget_ms")
        budget = ms / 1000.0 if ms is not None else _core.LAW_BUDGET_SHARE / rate
    names = _core.runtime_row_names(
        n, list(b.controller.adapted_joints), list(b.controller.signal_names)
    )
    return Prepared(
        sc, rig, runtime, b, rate, dur, loads, warnings, names, subject, checks, analysis, budget
    )


def rate_check(sc: Scenario, b, rate: float, bandwidth: float, fine: int):
    """The rate check the law declares (``_core.control_laws()``'s ``analysis``): ``(analysis,
    checks, note)`` with the per-joint verdicts, and for a law it cannot analyse a warning that
    says so (never silence)."""
    law, n = sc.law, b.model.dof
    analysis = "" if laws.is_python(law) else laws.BUILT_IN[law]["analysis"]
    if analysis == "sliding-mode":
        checks = stability.check(
            b.model,
            sc.vector("controller", "theta", n),
            sc.vector("controller", "eta", n),
            sc.vector("controller", "disturbance_bound", n),
            sc.vector("controller", "lambda", n),
            float(sc.raw["controller"]["rho"]),
            b.trajectory,
            rate,
            bandwidth,
            fine,
        )
        return analysis, checks, None
    if analysis == "pd":
        kp, kd = sc.vector("controller", "kp", n), sc.vector("controller", "kd", n)
        return (
            analysis,
            stability.pd_check(b.model, kp, kd, b.trajectory, rate, bandwidth, fine),
            None,
        )
    which = ", ".join(k for k, v in laws.BUILT_IN.items() if v["analysis"])
    why = "a Python law declares no gains" if laws.is_python(law) else "it declares no gains"
    return (
        "",
        [],
        f"controller.law = {law}: the rate check cannot analyse this law ({why}; it analyses "
        f"{which}): its stability at {rate:g} Hz with one tick of delay is not checked; the "
        "supervisor, the slew and torque limits, the limit shield and the output guard bound it "
        "as they bound any law",
    )
