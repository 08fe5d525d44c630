"""A session prepared: a scenario, a rig and (optionally) the person's subject file turned into
the Rust runtime, every check done and nothing sent (:func:`prepare`, :class:`Prepared`). Sessions,
lock-step, the session replay and the report's runtime check all start here."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aanexo import _core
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
    #: The rate check's verdict per joint (:mod:`aanexo.runtime.stability`).
    checks: list = field(default_factory=list)

    @property
    def unstable(self) -> str | None:
        """One line naming the setting, the rate and the smallest value that passes, when the
        rate check finds the controller unstable or under-damped at this rate (None if not)."""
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

    b = build(sc)
    n = b.model.dof
    rig.check_model(n)
    rt_cfg = rig.runtime
    rate = float(rate if rate is not None else rt_cfg["rate_hz"])
    if not (math.isfinite(rate) and rate > 0):
        raise RigError(f"--rate: must be > 0 Hz, got {rate}")
    rig.check_rate(rate)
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
    c = sc.raw["controller"]
    checks = stability.check(
        b.model,
        sc.vector("controller", "theta", n),
        sc.vector("controller", "eta", n),
        sc.vector("controller", "disturbance_bound", n),
        sc.vector("controller", "lambda", n),
        float(c["rho"]),
        b.trajectory,
        rate,
        bandwidth,
        fine,
    )
    warnings += [ch.describe(rate) for ch in checks if not ch.ok]
    names = _core.runtime_row_names(n, list(b.controller.adapted_joints))
    return Prepared(sc, rig, runtime, b, rate, dur, loads, warnings, names, subject, checks)
