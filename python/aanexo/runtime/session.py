"""A session: the assist-as-needed controller driving the rig's motors in real time.

:func:`prepare` turns a scenario, a rig and (optionally) the person's subject file into a runtime
(every check done, nothing sent); :class:`Session` refuses a controller that the rate check
finds unstable, probes the motors, refuses to start on any problem, sets up the loop, re-reads
every joint's angle, writes the comm-loss timeout and checks every motor's echo of it, runs the
fixed-rate loop immediately after, and stops the way the supervisor says. Python here does only
the I/O and the timing; each tick is one call into Rust (:class:`aanexo._core.Runtime`).

The loop: absolute deadlines from the monotonic clock (no drift), a sleep then a short spin
before each, the garbage collector off, SCHED_FIFO, one CPU and locked memory when permitted.
Every way out — the end, a stop, a signal (SIGINT, SIGTERM, SIGHUP, SIGQUIT), an exception, a
log that cannot be written — ends with 0x80 on every motor, retried until each motor's echo
confirms it (bounded); the summary and the exit status say which motors did not. Nothing on the
stop path writes to a terminal or pipe in a way that can fail: a closed stderr or stdout (a
``| tee`` that Ctrl-C took too) only silences the messages.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aanexo import __version__, _core
from aanexo.runtime import stability
from aanexo.runtime.bus import Frames, MotorServer, open_bus, virtual_pair
from aanexo.runtime.emg_source import EmgSource, open_source
from aanexo.runtime.errors import SessionError
from aanexo.runtime.log import SessionLog
from aanexo.runtime.rig import Rig, RigError
from aanexo.runtime.subject import Subject, effective_limits
from aanexo.scenario import Scenario, ScenarioError, check_period

# The exit statuses of `aanexo run` (docs/runtime.md, "Exit statuses").
EXIT_END = 0  # the trajectory (or --duration) ended; controlled stop
EXIT_BAD_INPUT = 2  # a bad file or argument, or a refused start: no torque was ever sent
EXIT_STOPPED = 3  # a category-1 stop before the end (Ctrl-C, q, a signal, a soft limit, ...)
EXIT_FAULT = 4  # a category-0 stop (lost feedback, a motor error, a hard limit, NaN, a stall, ...)
EXIT_UNCONFIRMED = 5  # otherwise 0 or 3, but a motor did not confirm its shutdown (0x80)

CAUSE_USER, CAUSE_TERM, CAUSE_LOG, CAUSE_EXCEPTION = 2, 3, 7, 15
SPIN_S = 3e-4
PROBE_S = 0.15
#: The 0xB3 echoes are awaited this long at most, s (the first tick follows at once).
ARM_WAIT_S = 0.02
#: 0x80 is sent this many times at most, each time to the motors whose echo has not come, with
#: this wait (s) for the echoes.
SHUTDOWN_TRIES, SHUTDOWN_WAIT_S = 5, 0.02
#: A joint that moved more than this (degrees) between the checks and the first torque refuses
#: the start.
POSE_MOVED_DEG = 3.0
STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")


@dataclass
class Fault:
    """A fault injected on simulated motors (``--fault``), for dry runs and tests."""

    kind: str  # silent, error, stuck, frozen, nan, exception
    motor: int  # 1-based (0 for the loop's own faults)
    at: float
    bits: int = 0x0010

    MOTOR_KINDS = ("silent", "error", "stuck", "frozen")

    @classmethod
    def parse(cls, spec: str) -> Fault:
        """``silent:M@T``, ``error:M@T[:BITS]``, ``stuck:M@T``, ``frozen:M@T`` (only the 0x92
        angle stops), ``nan@T``, ``exception@T``."""
        try:
            head, _, rest = spec.partition("@")
            kind, _, motor = head.partition(":")
            at, _, bits = rest.partition(":")
            if kind in ("nan", "exception") and not motor:
                return cls(kind, 0, float(at))
            if kind in cls.MOTOR_KINDS:
                return cls(kind, int(motor), float(at), int(bits, 0) if bits else 0x0010)
        except ValueError:
            pass
        raise ScenarioError(
            f"--fault: expected silent:M@T, error:M@T[:BITS], stuck:M@T, frozen:M@T, nan@T or "
            f"exception@T, got '{spec}'"
        )

    @property
    def on_motor(self) -> bool:
        return self.kind in self.MOTOR_KINDS

    def apply(self, sim, n_motors: int) -> None:
        """Inject a motor fault into simulated motors (the loop's own faults are not theirs)."""
        if not self.on_motor:
            return
        if not 1 <= self.motor <= n_motors:
            raise ScenarioError(f"--fault: no motor {self.motor} (1..{n_motors})")
        kw = {
            "silent": "silent_at",
            "error": "error_at",
            "stuck": "stuck_at",
            "frozen": "frozen_at",
        }[self.kind]
        extra = {"error_bits": self.bits} if self.kind == "error" else {}
        sim.set_fault(self.motor - 1, **{kw: self.at}, **extra)


class InjectedFault(RuntimeError):
    """The exception ``--fault exception@T`` raises inside the loop."""


@dataclass
class Prepared:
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
    motors = sorted(rig.motors, key=lambda m: m.joint)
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
    warnings = _check_limb(sc, rig, b.model, limits, safety, runtime, qs, qds, rate, bandwidth)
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


#: A rest pose where gravity still pulls a joint with more than this (N*m) is not a rest: the
#: limb would fall from it when the torque ramps out.
REST_GRAVITY_NM = 0.2


def _check_limb(sc, rig, model, limits, safety, runtime, qs, qds, rate, bandwidth) -> list[str]:
    """What the limb will meet, checked before anything is sent: the trajectory inside the
    soft limits and within the velocity limits (the model's and the subject's), the torque
    limits able to carry the limb's weight along it, the controlled stop's law stable at the
    rate, and a rest pose where the limb rests. Raises a one-line error; returns warnings."""
    margin = safety["soft_margin"]
    fine = int(rig.runtime["fine_every"])
    for j, (lo, hi, vel, _) in enumerate(limits):
        q, v = qs[:, j], np.abs(qds[:, j])
        if q.min() < lo + margin or q.max() > hi - margin:
            raise ScenarioError(
                f"{sc.name}: trajectory: joint {j + 1} goes to "
                f"{np.rad2deg(q.min() if q.min() < lo + margin else q.max()):.1f} deg, outside "
                f"its soft limits {np.rad2deg(lo + margin):.1f}..{np.rad2deg(hi - margin):.1f} "
                "deg (the limits less soft_margin_deg)"
            )
        if v.max() > vel:
            raise ScenarioError(
                f"{sc.name}: trajectory: joint {j + 1} moves at up to {np.rad2deg(v.max()):.0f} "
                f"deg/s, faster than its velocity limit {np.rad2deg(vel):.0f} deg/s"
            )
    caps = runtime.torque_limits
    for j in range(model.dof):
        need = max(abs(model.gravity(q)[j]) for q in qs[:: max(1, len(qs) // 200)])
        if need > caps[j]:
            raise RigError(
                f"{sc.name}: joint {j + 1} needs up to {need:.2f} N*m to carry the limb's weight "
                f"on this trajectory, more than its torque limit {caps[j]:.2f} N*m (the model's, "
                "the motor's and the subject's): the arm could not be held"
            )
    rest = np.asarray(runtime.rest_pose)
    poses = [*qs[:: max(1, len(qs) // 50)], rest]
    bad = stability.stop_law_check(
        model, safety["hold_kp"], safety["hold_kd"], poses, rate, bandwidth, fine
    )
    if bad:
        j, radius, zeta = bad[0]
        state = "unstable" if radius >= 1 else f"damped only {zeta:.2f}"
        # The smallest damping that passes at this stiffness (a heavier limb needs more).
        kds = np.arange(np.ceil(safety["hold_kd"] * 2) / 2 + 0.5, 50.01, 0.5)
        fix = next(
            (
                kd
                for kd in kds
                if not stability.stop_law_check(
                    model, safety["hold_kp"], kd, poses, rate, bandwidth, fine
                )
            ),
            None,
        )
        hint = f"; hold_kd = {fix:g} passes" if fix is not None else ""
        raise RigError(
            f"{rig.source}: safety.hold_kp = {safety['hold_kp']:g}, hold_kd = "
            f"{safety['hold_kd']:g}: the controlled stop's law is {state} at {rate:g} Hz on "
            f"joint {j} (needs a damping ratio of {stability.MIN_DAMPING}): the stop would drop "
            f"the limb{hint}"
        )
    load = np.abs(model.gravity(rest))
    heavy = [j for j in range(model.dof) if load[j] > REST_GRAVITY_NM]
    if not heavy:
        return []
    where = ", ".join(f"joint {j + 1} {load[j]:.2f} N*m" for j in heavy)
    pose = " ".join(f"{np.rad2deg(x):.1f}" for x in rest)
    if rig.safety.get("rest_pose_deg") is None:
        raise RigError(
            f"{rig.source}: safety.rest_pose_deg: the default rest pose [{pose}] deg (the zero "
            f"pose moved inside the limits) still carries weight ({where}): the limb would fall "
            "from it when the torque ramps out; give a rest pose where it is supported"
        )
    return [
        f"the rest pose [{pose}] deg carries weight ({where}): the limb must be supported there "
        "(a table, a sling) before the torque ramps out"
    ]


def _set_realtime() -> list[str]:
    """SCHED_FIFO, one CPU, locked memory where permitted; the warnings where not."""
    notes = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    except (OSError, AttributeError) as e:
        notes.append(f"no SCHED_FIFO ({getattr(e, 'strerror', e)}): expect more jitter")
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
    except (OSError, AttributeError) as e:
        notes.append(f"no CPU affinity ({getattr(e, 'strerror', e)})")
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(1 | 2) != 0:  # MCL_CURRENT | MCL_FUTURE
            notes.append(f"memory not locked ({os.strerror(ctypes.get_errno())})")
    except (OSError, AttributeError) as e:
        notes.append(f"memory not locked ({e})")
    return notes


def _restore_scheduler() -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (OSError, AttributeError):
        pass


@dataclass
class Summary:
    duration_s: float = 0.0
    ticks: int = 0
    misses: int = 0
    late_replies: int = 0
    lead_in_s: float = 0.0
    state: str = ""
    cause: str = ""
    category: int = 255
    exit_status: int = EXIT_END
    period_us: dict = field(default_factory=dict)
    wake_us: dict = field(default_factory=dict)
    compute_us: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    log: str = ""
    warnings: list = field(default_factory=list)
    max_error: list = field(default_factory=list)
    max_torque: list = field(default_factory=list)
    emg_samples: int = 0
    exception: str = ""
    #: Motors (1-based) whose 0x80 echo never came: they may still have torque.
    unconfirmed: list = field(default_factory=list)
    log_error: str = ""

    def lines(self) -> list[str]:
        def pct(d):
            return "  ".join(f"{k} {v:.0f}" for k, v in d.items())

        out = [
            f"session: {self.duration_s:.2f} s, {self.ticks} ticks, {self.misses} deadline "
            f"misses, {self.late_replies} late replies; lead-in {self.lead_in_s:.2f} s",
            f"period jitter (us): {pct(self.period_us)}",
            f"wake-up latency (us): {pct(self.wake_us)}",
            f"tick compute (us): {pct(self.compute_us)}",
            "while tracking: max |error| (mrad): "
            + " ".join(f"{1e3 * e:.1f}" for e in self.max_error)
            + "   max |torque| (N m): "
            + " ".join(f"{t:.2f}" for t in self.max_torque),
            f"stop: {self.cause} (category {self.category}); " + self.motors_line(),
        ]
        if self.log_error:
            out.append(f"log: {self.log_error}")
        if self.exception:
            out.append(f"exception: {self.exception}")
        if self.log:
            out.append(f"log: {self.log}")
        return out

    def motors_line(self) -> str:
        if not self.unconfirmed:
            return "motors off (every 0x80 confirmed)"
        return (
            f"{_motor_list(self.unconfirmed)} did NOT confirm the shutdown (0x80): it may still "
            "have torque; switch the power off"
        )


def _motor_list(ms: list[int]) -> str:
    return ("motor " if len(ms) == 1 else "motors ") + ", ".join(map(str, ms))


def percentiles(x: np.ndarray) -> dict[str, float]:
    """p50, p99, p99.9 and max (empty for no values)."""
    if not len(x):
        return {}
    p = np.percentile(x, [50, 99, 99.9])
    return {"p50": float(p[0]), "p99": float(p[1]), "p99.9": float(p[2]), "max": float(np.max(x))}


class Pacer:
    """Fixed-rate deadlines on a clock: absolute (no drift), a sleep then a short spin before
    each; a tick that overran its next deadline skips the ticks it swallowed."""

    def __init__(self, clock: Callable[[], float], start: float, period: float):
        self.clock, self.start, self.period = clock, start, period
        self.k = 0  # deadlines, skipped ones included

    @property
    def deadline(self) -> float:
        return self.start + self.k * self.period

    @property
    def t(self) -> float:
        """The tick's place on the schedule (session time)."""
        return self.k * self.period

    def wait(self) -> float:
        """Sleep, then spin, to the deadline; returns when the tick began."""
        deadline = self.deadline
        now = self.clock()
        if now < deadline - SPIN_S:
            time.sleep(deadline - SPIN_S - now)
        while self.clock() < deadline:
            time.sleep(0)  # spin, but let other threads take the GIL
        return self.clock()

    def advance(self) -> int:
        """On to the next deadline; returns how many were skipped (missed)."""
        self.k += 1
        behind = int((self.clock() - self.start) / self.period) - self.k
        if behind > 0:
            self.k += behind
            return behind
        return 0


class TickTimes:
    """When each tick began, how late and for how long it ran (the first ``cap`` ticks)."""

    def __init__(self, cap: int, period: float):
        self.cap, self.period, self.n = cap, period, 0
        self.wake = np.zeros(cap)
        self.compute = np.zeros(cap)
        self.starts = np.zeros(cap)
        self.numbers = np.zeros(cap, dtype=np.int64)

    def record(self, k: int, deadline: float, begin: float, end: float) -> tuple:
        """Record a tick; returns the log's timing ``(period_us, wake_us, compute_us, miss)``."""
        i = self.n
        if i < self.cap:
            self.wake[i], self.compute[i], self.starts[i], self.numbers[i] = (
                begin - deadline,
                end - begin,
                begin,
                k,
            )
        self.n += 1
        per = (begin - self.starts[i - 1]) * 1e6 if 0 < i < self.cap else self.period * 1e6
        miss = int(end > deadline + self.period)
        return per, (begin - deadline) * 1e6, (end - begin) * 1e6, miss

    def summarize(self, summary: Summary) -> None:
        m = min(self.n, self.cap)
        w, c = self.wake[:m] * 1e6, self.compute[:m] * 1e6
        # The period between ticks that ran one after the other (a skipped tick is a miss).
        next_one = np.diff(self.numbers[:m]) == 1
        per = np.abs(np.diff(self.starts[:m])[next_one] - self.period) * 1e6
        summary.period_us, summary.wake_us, summary.compute_us = (
            percentiles(per),
            percentiles(w),
            percentiles(c),
        )
        summary.ticks = self.n


class Session:
    """One session on real (``motors="can"``) or simulated (``"sim"``) motors.

    Refuses (``ScenarioError``, exit 2, before anything is sent) a controller that the rate check
    finds unstable or under-damped at the session's rate."""

    def __init__(
        self,
        prep: Prepared,
        motors: str = "sim",
        emg: str | None = None,
        emg_channel=None,
        log: str | Path | None = None,
        faults: list[Fault] | None = None,
        realtime: bool = True,
        status=sys.stderr,
        confirm=None,
        live: int | None = None,
    ):
        if motors not in ("can", "sim"):
            raise ScenarioError(f"--motors: expected can or sim, got '{motors}'")
        refused = prep.unstable
        if refused:
            raise ScenarioError(refused)
        self.motors = motors
        self.faults = faults or []
        if self.faults and motors != "sim":
            raise ScenarioError("--fault: only with --motors sim")
        self.emg: EmgSource = open_source(
            emg, prep.scenario, prep.built, prep.duration + 60.0, emg_channel
        )
        stated = getattr(self.emg, "rails", None)
        if stated is not None and not prep.scenario.raw["emg"]["rails"]:
            # The stream's metadata states the amplifier's range, and neither the scenario nor
            # the rig did: the pipeline's clipping check uses it.
            prep = prepare(
                prep.scenario.with_overrides({"emg.rails": list(stated)}),
                prep.rig,
                prep.rate,
                prep.duration,
                prep.subject,
            )
            prep.warnings.append(f"{self.emg.name}: rails {list(stated)} from the stream")
        self.p = prep
        self.log_path = Path(log) if log else None
        self.realtime = realtime
        self.status = status
        self.confirm = confirm
        self.stop_requests: list[tuple[int, int]] = []
        self.events: list[tuple[float, str, str]] = []
        self.server: MotorServer | None = None
        self.sim: _core.SimMotors | None = None
        self.t0 = 0.0
        self.loop_start = math.inf
        self.logw: SessionLog | None = None
        self.live_port = live
        self.live = None
        self.pose_deg: list[float] = []
        self.writer: _Writer | None = None

    # --- output that cannot break or hold up the stop ------------------------------------------
    def say(self, text: str) -> None:
        """Hand a line to the status stream's writer thread (a slow, stopped or closed stream
        neither holds up nor breaks the loop)."""
        if self.status is None:
            return
        if self.writer is None:
            self.writer = _Writer(self.status)
        self.writer.write(text)

    def _tty(self) -> bool:
        try:
            return self.status is not None and self.status.isatty()
        except (AttributeError, OSError, ValueError):
            return False

    # --- events ---------------------------------------------------------------------------
    def event(self, t: float, kind: str, text: str) -> None:
        self.events.append((t, kind, text))
        if self.logw is not None:
            self.logw.event(t, kind, text)
        if self.live is not None:
            self.live.event(t, kind, text)
        lead, clear = ("\r", "\033[K") if self._tty() else ("", "")
        self.say(f"{lead}[{t:8.3f} s] {kind}: {text}{clear}\n")

    def clock(self) -> float:
        return time.perf_counter() - self.t0

    def session_time(self) -> float:
        """Time since the first tick (negative before: simulated motors stand still then)."""
        return self.clock() - self.loop_start

    # --- set-up -----------------------------------------------------------------------------
    def _motors(self):
        return sorted(self.p.rig.motors, key=lambda m: m.joint)

    def _open(self) -> Frames:
        rig = self.p.rig
        if self.motors == "can":
            return Frames(
                [open_bus(b, f"{rig.source}: bus {i + 1}") for i, b in enumerate(rig.buses)]
            )
        ours, theirs = virtual_pair(len(rig.buses))
        frames = Frames([open_bus(b) for b in ours])
        motors = self._motors()
        b = self.p.built
        q0 = np.zeros(b.model.dof)
        sim = _core.SimMotors(
            b.plant, b.disturbances, [m.as_config() for m in motors], q0, human=b.human
        )
        for f in self.faults:
            f.apply(sim, len(motors))
        self.server = MotorServer(
            sim,
            len(motors),
            [open_bus(x) for x in theirs],
            self.session_time,
            on_event=lambda text: self.event(self.session_time(), "motors", text),
        ).start()
        self.sim = sim
        return frames

    def _ask(
        self, frames: Frames, cmds: tuple[int, ...], wait_all: bool = False
    ) -> list[tuple[int, int, bytes]]:
        """Send ``cmds`` to every motor; every reply that arrives within ``PROBE_S`` (with
        ``wait_all``, only until every motor has answered every command)."""
        sent = set()
        for m in self._motors():
            for cmd in cmds:
                can_id, data = _core.rmd_request(m.can_id, cmd)
                frames.request(can_id, m.bus - 1, data)
                sent.add((can_id, m.bus - 1, data))
        want = {(0x240 + m.can_id, m.bus - 1, cmd) for m in self._motors() for cmd in cmds}

        def answered(got) -> bool:
            return want <= {(i, bus, d[0]) for i, bus, d in got if d}

        # A bus that echoes our own requests shows them on 0x140 + id too: those are not an
        # old-protocol motor's replies (which carry temperature, voltage, angle).
        got = frames.collect(PROBE_S, answered if wait_all else None)
        return [f for f in got if f not in sent]

    def _replies(self, got, m) -> list[tuple]:
        out = []
        for can_id, bus, data in got:
            if bus != m.bus - 1:
                continue
            d = _core.rmd_decode(can_id, data)
            if d is not None and d[1] == m.can_id:
                out.append(d)
        return out

    def _probe(self, frames: Frames) -> list[float]:
        """0x9A, 0x92 and 0xB5 to every motor; the supervisor's start checks and the model
        cross-check; the pose (motor degrees)."""
        got = self._ask(frames, (0x9A, 0x92, 0xB5))
        probes, problems = [], []
        for m in self._motors():
            old, status, angle = False, None, None
            for d in self._replies(got, m):
                if d[0] == "old":
                    old = True
                elif d[2] == "status":
                    t, brake, volts, errors = d[3]
                    status = (t, brake, int(round(volts * 10)), errors)
                elif d[2] == "angle":
                    angle = int(round(d[3] * 100))
                elif d[2] == "model":
                    problem = m.check_reported_model(d[3])
                    if problem:
                        problems.append(problem)
            probes.append((old, status, angle))
        problems = self.p.runtime.start_problems(probes) + problems
        if problems:
            raise _refused(problems)
        return [a / 100.0 for (_, _, a) in probes]

    def _reread_pose(self, frames: Frames) -> list[float]:
        """Every joint's fine angle again, immediately before the first torque: refuse if one
        is missing or moved more than ``POSE_MOVED_DEG`` since the checks."""
        got = self._ask(frames, (0x92,), wait_all=True)
        now, problems = [], []
        for k, m in enumerate(self._motors()):
            angle = next((d[3] for d in self._replies(got, m) if d[2] == "angle"), None)
            if angle is None:
                problems.append(f"motor {k + 1} (joint {m.joint}): no 0x92 angle before the start")
                continue
            moved = abs(m.direction * (angle - self.pose_deg[k]))
            if moved > POSE_MOVED_DEG:
                problems.append(
                    f"joint {m.joint} moved {moved:.1f} deg since the checks (more than "
                    f"{POSE_MOVED_DEG:g}): check the arm is at rest, then start again"
                )
            now.append(angle)
        if problems:
            raise _refused(problems)
        return now

    def _arm(self, frames: Frames) -> float:
        """Write the comm-loss timeout to every motor and confirm every echo; returns the loop's
        start on the session clock. The first tick follows at once."""
        rt = self.p.runtime
        at = self.clock()
        start = at + 2 * SPIN_S
        frames.send(rt.arm(at - start))
        end = time.perf_counter() + ARM_WAIT_S
        problems = rt.confirm_comm_loss(bytearray(), 0)
        while problems and time.perf_counter() < end:
            n = frames.drain()
            if n:
                problems = rt.confirm_comm_loss(frames.buf, n)
            else:
                time.sleep(2e-4)
        if problems:
            # (run() sends 0x80 to every motor on its way out.)
            raise _refused(problems, "no torque was sent; 0x80 sent to every motor")
        # The loop's clock starts where arm()'s did: a stall while the echoes were awaited
        # shows in the first tick's gap (the pacer skips the deadlines it missed).
        return start

    def _shutdown(self, frames: Frames) -> list[int]:
        """0x78 (brakes) and 0x80 to every motor, again to each whose 0x80 echo has not come,
        ``SHUTDOWN_TRIES`` times at most. Returns the motors (1-based) that never confirmed."""
        rt = self.p.runtime
        pending = {k: m for k, m in enumerate(self._motors(), start=1)}
        packed = rt.shutdown_frames()
        for attempt in range(SHUTDOWN_TRIES):
            if attempt == 0:
                frames.send(packed)
            else:
                for m in pending.values():
                    for cmd in (0x78, 0x80) if m.brake else (0x80,):
                        can_id, data = _core.rmd_request(m.can_id, cmd)
                        frames.try_request(can_id, m.bus - 1, data)
            end = time.perf_counter() + SHUTDOWN_WAIT_S
            while pending and time.perf_counter() < end:
                got = frames.collect(0.002)
                for k, m in list(pending.items()):
                    if any(d[2] == "echo" and d[3] == 0x80 for d in self._replies(got, m)):
                        del pending[k]
            if not pending:
                break
        return sorted(pending)

    # --- the loop ---------------------------------------------------------------------------
    def _on_signal(self, signum, frame) -> None:
        if signum == signal.SIGINT:
            self.stop_requests.append((CAUSE_USER, -1))
        else:
            self.stop_requests.append((CAUSE_TERM, int(signum)))

    def _keys(self) -> None:
        """``q`` then Enter stops (category 1)."""
        try:
            for line in sys.stdin:
                if line.strip().lower() == "q":
                    self.stop_requests.append((CAUSE_USER, -1))
                    return
        except (OSError, ValueError):
            return

    def _signals(self) -> dict:
        old = {}
        if threading.current_thread() is threading.main_thread():
            for name in STOP_SIGNALS:
                sig = getattr(signal, name, None)
                if sig is not None:
                    old[sig] = signal.signal(sig, self._on_signal)
        return old

    def run(self) -> Summary:
        p = self.p
        rt = p.runtime
        n = p.built.model.dof
        summary = Summary(warnings=list(p.warnings))
        frames = None
        old_handlers = {}
        self.t0 = time.perf_counter()
        looping = False
        try:
            frames = self._open()
            self.pose_deg = self._probe(frames)
            q0 = rt.joint_pose(self.pose_deg)
            if self.confirm is not None and not self.confirm(q0):
                raise SessionError("not confirmed: no torque was sent")
            old_handlers = self._signals()
            if self.log_path is not None:
                self.logw = SessionLog(self.log_path, p.names, self._meta(), self._attachments())
            if self.live_port is not None:
                from aanexo.runtime.live import LiveView

                self.live = LiveView(p.names, self.live_port)
                self.event(0.0, "live", f"Foxglove: ws://127.0.0.1:{self.live.port}")
            for w in p.warnings:
                self.event(0.0, "warning", w)
            if p.subject is None and self.motors == "can":
                self.event(
                    0.0,
                    "warning",
                    "no --subject: the session runs with the model's limits only, not the "
                    "person's range of motion, speed and torque",
                )
            elif p.subject is not None:
                self.event(
                    0.0,
                    "subject",
                    "; ".join(f"{k}: {v}" for k, v in p.subject.meta().items()),
                )
            for f in self.faults:
                if f.kind == "nan":
                    rt.inject_nan_torque_at(f.at)
            if sys.stdin is not None and sys.stdin.isatty():
                threading.Thread(target=self._keys, daemon=True).start()
            notes = self._loop_setup()
            looping = True
            for note in notes:
                self.event(0.0, "warning", note)
            if self.stop_requests:
                raise SessionError("stopped before the start: no torque was sent")
            # Immediately before the first torque: where the arm is now, then 0xB3, then the
            # first tick.
            self.pose_deg = self._reread_pose(frames)
            q0 = rt.joint_pose(self.pose_deg)
            sc = p.scenario
            lead = rt.start(
                q0,
                sc.vector("trajectory", "v_max", n),
                sc.vector("trajectory", "a_max", n),
                p.duration,
            )
            summary.lead_in_s = lead
            t_start = self._arm(frames)
            self._loop(frames, summary, n, t_start, q0, lead)
        finally:
            if looping:
                self._loop_teardown()
            unconfirmed: list[int] = []
            if frames is not None:
                # Every way out: torque off on every motor, confirmed, whatever happened above.
                unconfirmed = self._shutdown(frames)
            for sig, h in old_handlers.items():
                signal.signal(sig, h)
            if self.server is not None:
                time.sleep(0.01)
                self.server.stop()
            if frames is not None:
                frames.close()
            self.emg.close()
            if self.live is not None:
                self.live.close()
            code, _, cat, text = rt.cause
            summary.cause, summary.category, summary.state = text, cat, rt.state
            summary.unconfirmed = unconfirmed
            summary.exit_status = (
                EXIT_FAULT
                if cat == 0
                else EXIT_BAD_INPUT  # stopped before any torque went out
                if code and not rt.torque_sent
                else EXIT_UNCONFIRMED
                if unconfirmed
                else EXIT_END
                if code == 1
                else EXIT_STOPPED
            )
            if self.logw is not None:
                self.logw.event(summary.duration_s, "summary", " | ".join(summary.lines()))
                self.logw.close()
                summary.log_error = self.logw.error or ""
            if self.writer is not None:
                self.writer.close()  # what was said before the summary (or the error) is out
        summary.events = self.events
        if self.logw is not None:
            summary.log = str(self.log_path)
            summary.emg_samples = self.logw.counts["emg_samples"]
        return summary

    def _loop_setup(self) -> list[str]:
        self._gc_was = gc.isenabled()
        gc.disable()
        self._old_switch = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        return _set_realtime() if self.realtime else []

    def _loop_teardown(self) -> None:
        if self.realtime:
            _restore_scheduler()
        sys.setswitchinterval(self._old_switch)
        if self._gc_was:
            gc.enable()

    def _loop(self, frames: Frames, summary: Summary, n: int, t_start: float, q0, lead) -> None:
        """The pacer and the tick-time recorder around one tick (:class:`_Tick`)."""
        p = self.p
        period = 1.0 / p.rate
        pacer = Pacer(self.clock, t_start, period)
        times = TickTimes(int((p.runtime.end_time + 60.0) * p.rate) + 16, period)
        step = _Tick(self, frames, summary, n, t_start)
        self.loop_start = t_start
        self.emg.start(self.t0 + t_start)
        try:
            while True:
                begin = pacer.wait()
                step.run(pacer.t, begin)
                end = self.clock()
                if times.n == 0:
                    self.event(
                        0.0,
                        "start",
                        f"q0 = {np.round(np.rad2deg(q0), 2).tolist()} deg, "
                        f"lead-in {lead:.2f} s, {p.rate:g} Hz, {self.motors} motors",
                    )
                timing = times.record(pacer.k, pacer.deadline, begin, end)
                done = step.record(pacer.t, timing)
                summary.misses += pacer.advance()
                if done:
                    break
        except Exception as e:
            step.fail(pacer.t, e)
        times.summarize(summary)
        summary.duration_s = pacer.t
        summary.max_error, summary.max_torque = step.max_err.tolist(), step.max_tau.tolist()
        if self._tty():
            self.say("\r\033[K")

    def _status_line(self, t, row, col, summary, state, n) -> None:
        if not self._tty():
            return
        j = n
        e = row[col[f"q{j}"]] - row[col[f"q_d{j}"]]
        alpha = row[col["alpha"]]
        self.say(
            f"\r{t:7.2f} s  {state:8s}  lambda {row[col['lambda']]:5.2f}  "
            f"alpha {'  -  ' if alpha != alpha else f'{100 * alpha:5.1f}%'}  "
            f"e{j} {1e3 * e:+7.2f} mrad  tau{j} {row[col[f'tau{j}']]:+6.2f} N m  "
            f"misses {summary.misses}\033[K"
        )

    def _meta(self) -> dict[str, str]:
        import platform

        p = self.p
        return {
            "aanexo": __version__,
            "python": platform.python_version(),
            "platform": platform.platform(),
            "scenario": p.scenario.name,
            "rig": p.rig.name or p.rig.source,
            "motors": self.motors,
            "rate_hz": f"{p.rate:g}",
            "duration_s": f"{p.duration:g}",
            "emg": self.emg.name,
            "emg_fs": f"{self.emg.fs:g}",
            "schedule": f"fine_every={p.rig.runtime['fine_every']} "
            f"status_every={p.rig.runtime['status_every']}",
            "faults": " ".join(f"{f.kind}:{f.motor}@{f.at}" for f in self.faults),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "rest_pose_deg": " ".join(f"{np.rad2deg(x):.2f}" for x in p.runtime.rest_pose),
            "torque_limits_nm": " ".join(f"{x:g}" for x in p.runtime.torque_limits),
            **(p.subject.meta() if p.subject is not None else {"subject": "none"}),
        }

    def _attachments(self) -> dict[str, str]:
        p = self.p
        return {
            "scenario.toml": _scenario_text(p.scenario),
            "rig.toml": p.rig.text,
            "model.toml": p.built.model.to_toml_string(),
            **({"subject.toml": p.subject.text} if p.subject is not None else {}),
        }


class _Writer:
    """Lines for a terminal or a pipe, written by a thread of its own: a reader that stops
    (Ctrl-S, a stalled SSH connection, a paused pager) never holds the loop up; past ``size``
    lines waiting the newest are dropped (and counted); a closed stream only silences it."""

    def __init__(self, stream, size: int = 2000):
        import queue

        self.stream, self.q, self.dropped = stream, queue.Queue(size), 0
        self.full = queue.Full
        self.thread = threading.Thread(target=self._run, daemon=True, name="status")
        self.thread.start()

    def write(self, text: str) -> None:
        try:
            self.q.put_nowait(text)
        except self.full:
            self.dropped += 1

    def _run(self) -> None:
        while (text := self.q.get()) is not None:
            try:
                self.stream.write(text)
                self.stream.flush()
            except (OSError, ValueError):
                return

    def close(self, timeout: float = 1.0) -> None:
        """Let what is queued out, for ``timeout`` s at most (then the thread is left behind:
        a daemon, it ends with the process)."""
        try:
            self.q.put(None, timeout=timeout)
        except self.full:
            return
        self.thread.join(timeout)


class _Tick:
    """One tick of a session's loop, around its one call into Rust (``Runtime.tick``: read ▸
    update ▸ write ▸ log row): the stop requests, the injected faults and the log's health
    before it; the sends, the stall guard and the simulated person's push with it
    (:meth:`run`); the log, the live view, the events and the status line after it
    (:meth:`record`); the category-0 stop when the loop raises (:meth:`fail`)."""

    def __init__(self, s: Session, frames: Frames, summary: Summary, n: int, t_start: float):
        p = s.p
        self.s, self.frames, self.summary, self.n, self.t_start = s, frames, summary, n, t_start
        self.rt = p.runtime
        self.row = np.zeros(self.rt.width)
        self.col = col = {name: i for i, name in enumerate(p.names)}
        self.ie = [col[f"q{j + 1}"] for j in range(n)], [col[f"q_d{j + 1}"] for j in range(n)]
        self.it = [col[f"tau{j + 1}"] for j in range(n)]
        self.max_err, self.max_tau = np.zeros(n), np.zeros(n)
        self.humans = bool(p.built.human)
        self.exception_at = min((f.at for f in s.faults if f.kind == "exception"), default=math.inf)
        self.miss = 0
        self.last_status = -1.0
        self.state_prev = "enable"
        self.watch = _EmgWatch(s, p)
        self.log_failed = False
        self.samples = self.stamps_t = self.stamps = np.zeros(0)

    def run(self, t: float, begin: float) -> None:
        """The tick itself: its inputs, the call into Rust, and its frames out."""
        s, rt, row, col = self.s, self.rt, self.row, self.col
        if s.stop_requests:
            for code, index in s.stop_requests:
                rt.request_stop(code, index)
            s.stop_requests.clear()
        if s.logw is not None and s.logw.error and not self.log_failed:
            self.log_failed = True
            rt.request_stop(CAUSE_LOG)
            s.event(t, "log", f"{s.logw.error}: stopping (category 1)")
        if t >= self.exception_at:
            self.exception_at = math.inf
            raise InjectedFault(f"fault injected at t = {t:.3f} s")
        n_rx = self.frames.drain()
        samples, stamps_t, stamps = s.emg.take(t)
        self.samples, self.stamps_t, self.stamps = samples, stamps_t, stamps
        self.watch.saw(t, len(samples))
        # A live stream's session times (on its sample count) let the pipeline flag
        # lost samples; a recording's are regular and need no check.
        timed = stamps_t if len(stamps) else stamps
        tx = rt.tick(
            t,
            begin - self.t_start,
            self.frames.buf,
            n_rx,
            np.ravel(samples),
            timed,
            self.miss > 0,
            row,
        )
        if s.sim is not None and self.humans:  # simulated motors: the person pushes too
            with s.server.lock:
                s.sim.drive_human(rt)
        # A stall after the tick began (draining, computing, sending): what is not out
        # by then must not go; the shutdown goes instead.
        if not self.frames.send(tx, not_after=s.t0 + self.t_start + rt.send_by):
            self.frames.send(rt.host_stalled(s.clock() - self.t_start))
            row[col["state"]], row[col["cause"]] = 3, rt.cause[0]
            row[col["cause_index"]] = rt.cause[1]
            for j in range(1, self.n + 1):
                row[col[f"tau{j}"]] = row[col[f"current{j}"]] = 0.0

    def record(self, t: float, timing) -> bool:
        """What the tick did, to the summary, the live view, the log, the events and the
        status line; True once the motors are off (the session is over)."""
        s, rt, row, col, summary = self.s, self.rt, self.row, self.col, self.summary
        self.miss = timing[3]
        summary.misses += self.miss
        summary.late_replies += int(row[col["late_replies"]])
        if row[col["state"]] <= 1:  # tracking: enable and run, not the stop
            np.maximum(self.max_err, np.abs(row[self.ie[0]] - row[self.ie[1]]), out=self.max_err)
            np.maximum(self.max_tau, np.abs(row[self.it]), out=self.max_tau)
        if s.live is not None:
            s.live.publish(row)
        if s.logw is not None:
            s.logw.tick(row.copy(), timing)
            if len(self.samples):
                s.logw.emg(t, self.stamps_t, self.stamps, self.samples)
        state = rt.state
        if state != self.state_prev:
            code, index, cat, text = rt.cause
            kind = "stop" if state in ("stopping", "off") else "state"
            s.event(
                t,
                kind,
                f"{self.state_prev} -> {state}" + (f": {text} (category {cat})" if code else ""),
            )
            self.state_prev = state
        if t - self.last_status >= 0.25:
            self.last_status = t
            s._status_line(t, row, col, summary, state, self.n)
        return state == "off"

    def fail(self, t: float, e: Exception) -> None:
        """Category 0: the tick that follows sends 0x80 to every motor (and run() again)."""
        s, rt = self.s, self.rt
        rt.request_stop(CAUSE_EXCEPTION)
        self.summary.exception = f"{type(e).__name__}: {e}"
        try:
            tx = rt.tick(
                t,
                s.clock() - self.t_start,
                self.frames.buf,
                0,
                np.zeros(0),
                np.zeros(0),
                False,
                self.row,
            )
            self.frames.send(tx)
        finally:
            s.event(t, "exception", self.summary.exception)


class _EmgWatch:
    """Says when a live sEMG source falls silent for ``stale_s`` and when it comes back."""

    def __init__(self, session: Session, p: Prepared):
        self.s = session
        sc = p.scenario
        self.stale = float(sc.raw["emg"]["stale_s"]) if sc.has_emg else math.inf
        self.last = 0.0
        self.silent = False

    def saw(self, t: float, n: int) -> None:
        emg = self.s.emg
        if n:
            self.last = t
            if self.silent:
                self.silent = False
                self.s.event(t, "emg", f"{emg.name}: samples again")
        elif not self.silent and emg.fs and t - self.last > self.stale:
            self.silent = True
            self.s.event(
                t,
                "emg",
                f"{emg.name}: no samples for {self.stale:g} s: "
                "full assistance until they come back",
            )


def _refused(problems: list[str], note: str = "no torque was sent") -> SessionError:
    """A refused start, in one line: every problem, each naming its motor or joint."""
    return SessionError(f"refusing to start ({note}): " + "; ".join(problems))


def _scenario_text(sc: Scenario) -> str:
    from aanexo.scenario import to_toml

    return to_toml(sc.raw)


def lockstep(prep: Prepared, latency: float = 3e-4, q0=None, faults=()) -> dict[str, np.ndarray]:
    """The runtime against simulated motors in lock-step (no wall clock, no bus): the same ticks
    and frames as a session, each request answered ``latency`` s after its tick, as fast as the
    machine goes. Returns the log's columns by name (``t``, ``q4``, ``tau4``, ...)."""
    b = prep.built
    rt = prep.runtime
    motors = sorted(prep.rig.motors, key=lambda m: m.joint)
    start = np.zeros(b.model.dof) if q0 is None else np.asarray(q0, dtype=float)
    sim = _core.SimMotors(
        b.plant, b.disturbances, [m.as_config() for m in motors], start, human=b.human
    )
    for f in faults:
        f.apply(sim, len(motors))
    sc = prep.scenario
    n = b.model.dof
    rt.start(
        start,
        sc.vector("trajectory", "v_max", n),
        sc.vector("trajectory", "a_max", n),
        prep.duration,
    )
    # The controlled stop: lowering to the rest pose within its budget, then the ramp.
    ticks = int((rt.end_time + 60.0) * prep.rate) + 2
    rows = _core.lockstep_run(rt, sim, b.emg, b.emg_fs, latency, ticks)
    return {name: rows[:, i] for i, name in enumerate(prep.names)}
