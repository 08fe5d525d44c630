"""A session: the assist-as-needed controller driving the rig's motors in real time.

:func:`prepare` turns a scenario and a rig into a runtime (every check done, nothing sent);
:class:`Session` probes the motors, refuses to start on any problem, writes the comm-loss
timeout, runs the fixed-rate loop and stops the way the supervisor says. Python here does only
the I/O and the timing; each tick is one call into Rust (:class:`aanexo._core.Runtime`).

The loop: absolute deadlines from the monotonic clock (no drift), a sleep then a short spin
before each, the garbage collector off, SCHED_FIFO, one CPU and locked memory when permitted.
Every way out — the end, a stop, a signal, an exception — ends with 0x80 on every motor.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import sys
import threading
import time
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
from aanexo.scenario import Scenario, ScenarioError

# The exit statuses of `aanexo run`.
EXIT_END = 0  # the trajectory (or --duration) ended; controlled stop
EXIT_BAD_INPUT = 2  # a bad file or argument, or a refused start: no torque was ever sent
EXIT_STOPPED = 3  # a category-1 stop before the end (Ctrl-C, q, SIGTERM, a soft limit, overruns)
EXIT_FAULT = 4  # a category-0 stop (lost feedback, a motor error, a hard limit, NaN, exception)

CAUSE_USER, CAUSE_TERM, CAUSE_EXCEPTION = 2, 3, 15
SPIN_S = 3e-4
PROBE_S = 0.15


@dataclass
class Fault:
    """A fault injected on simulated motors (``--fault``), for dry runs and tests."""

    kind: str  # silent, error, stuck, nan, exception
    motor: int  # 1-based (0 for the loop's own faults)
    at: float
    bits: int = 0x0010

    @classmethod
    def parse(cls, spec: str) -> Fault:
        """``silent:M@T``, ``error:M@T[:BITS]``, ``stuck:M@T``, ``nan@T``, ``exception@T``."""
        try:
            head, _, rest = spec.partition("@")
            kind, _, motor = head.partition(":")
            at, _, bits = rest.partition(":")
            if kind in ("nan", "exception") and not motor:
                return cls(kind, 0, float(at))
            if kind in ("silent", "error", "stuck"):
                return cls(kind, int(motor), float(at), int(bits, 0) if bits else 0x0010)
        except ValueError:
            pass
        raise ScenarioError(
            f"--fault: expected silent:M@T, error:M@T[:BITS], stuck:M@T, nan@T or exception@T, "
            f"got '{spec}'"
        )

    @property
    def on_motor(self) -> bool:
        return self.kind in ("silent", "error", "stuck")

    def apply(self, sim, n_motors: int) -> None:
        """Inject a motor fault into simulated motors (the loop's own faults are not theirs)."""
        if not self.on_motor:
            return
        if not 1 <= self.motor <= n_motors:
            raise ScenarioError(f"--fault: no motor {self.motor} (1..{n_motors})")
        kw = {"silent": "silent_at", "error": "error_at", "stuck": "stuck_at"}[self.kind]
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


def prepare(
    sc: Scenario, rig: Rig, rate: float | None = None, duration: float | None = None
) -> Prepared:
    """Check everything and build the runtime; sends nothing."""
    from aanexo.sim import build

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
            [m.as_tuple() for m in motors],
            len(rig.buses),
            rig.safety_tuple(),
            (rate, fine, status),
            float(rt_cfg["velocity_bandwidth_hz"]),
        )
    except ValueError as e:
        raise RigError(f"{rig.source}: {e}") from None
    dur = float(duration if duration is not None else sc.duration)
    if not (math.isfinite(dur) and dur > 0):
        raise ScenarioError(f"--duration: must be > 0 s, got {dur}")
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
        float(rt_cfg["velocity_bandwidth_hz"]),
    )
    warnings = [ch.describe(rate) for ch in checks if not ch.ok]
    names = _core.runtime_row_names(n, list(b.controller.adapted_joints))
    return Prepared(sc, rig, runtime, b, rate, dur, loads, warnings, names)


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
            f"stop: {self.cause} (category {self.category}); motors off",
        ]
        if self.exception:
            out.append(f"exception: {self.exception}")
        if self.log:
            out.append(f"log: {self.log}")
        return out


def percentiles(x: np.ndarray) -> dict[str, float]:
    """p50, p99, p99.9 and max (empty for no values)."""
    if not len(x):
        return {}
    p = np.percentile(x, [50, 99, 99.9])
    return {"p50": float(p[0]), "p99": float(p[1]), "p99.9": float(p[2]), "max": float(np.max(x))}


class Session:
    """One session on real (``motors="can"``) or simulated (``"sim"``) motors."""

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
            )
            prep.warnings.append(f"{self.emg.name}: rails {list(stated)} from the stream")
        self.p = prep
        self.log_path = Path(log) if log else None
        self.realtime = realtime
        self.status = status
        self.confirm = confirm
        self.stop_requests: list[int] = []
        self.events: list[tuple[float, str, str]] = []
        self.server: MotorServer | None = None
        self.t0 = 0.0
        self.loop_start = math.inf
        self.logw: SessionLog | None = None
        self.live_port = live
        self.live = None

    # --- events ---------------------------------------------------------------------------
    def event(self, t: float, kind: str, text: str) -> None:
        self.events.append((t, kind, text))
        if self.logw is not None:
            self.logw.event(t, kind, text)
        if self.live is not None:
            self.live.event(t, kind, text)
        if self.status is not None:
            tty = hasattr(self.status, "isatty") and self.status.isatty()
            lead, clear = ("\r", "\033[K") if tty else ("", "")
            self.status.write(f"{lead}[{t:8.3f} s] {kind}: {text}{clear}\n")
            self.status.flush()

    def clock(self) -> float:
        return time.perf_counter() - self.t0

    def session_time(self) -> float:
        """Time since the first tick (negative before: simulated motors stand still then)."""
        return self.clock() - self.loop_start

    # --- set-up -----------------------------------------------------------------------------
    def _open(self) -> Frames:
        rig = self.p.rig
        if self.motors == "can":
            return Frames(
                [open_bus(b, f"{rig.source}: bus {i + 1}") for i, b in enumerate(rig.buses)]
            )
        ours, theirs = virtual_pair(len(rig.buses))
        frames = Frames([open_bus(b) for b in ours])
        motors = sorted(rig.motors, key=lambda m: m.joint)
        b = self.p.built
        q0 = np.zeros(b.model.dof)
        sim = _core.SimMotors(b.plant, b.disturbances, [m.as_tuple() for m in motors], q0.tolist())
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

    def _probe(self, frames: Frames) -> list[float]:
        """0x9A and 0x92 to every motor; the supervisor's start checks; the pose (degrees)."""
        motors = sorted(self.p.rig.motors, key=lambda m: m.joint)
        sent = set()
        for m in motors:
            for cmd in (0x9A, 0x92):
                can_id, data = _core.rmd_request(m.can_id, cmd)
                frames.request(can_id, m.bus - 1, data)
                sent.add((can_id, m.bus - 1, data))
        # A bus that echoes our own requests shows them on 0x140 + id too: those are not an
        # old-protocol motor's replies (which carry temperature, voltage, angle).
        got = [f for f in frames.collect(PROBE_S) if f not in sent]
        probes = []
        for m in motors:
            old, status, angle = False, None, None
            for can_id, bus, data in got:
                if bus != m.bus - 1:
                    continue
                d = _core.rmd_decode(can_id, data)
                if d is None or d[1] != m.can_id:
                    continue
                if d[0] == "old":
                    old = True
                elif d[2] == "status":
                    t, brake, volts, errors = d[3]
                    status = (t, brake, int(round(volts * 10)), errors)
                elif d[2] == "angle":
                    angle = int(round(d[3] * 100))
            probes.append((old, status, angle))
        problems = self.p.runtime.start_problems(probes)
        if problems:
            raise SessionError(
                "refusing to start (no torque was sent):\n  " + "\n  ".join(problems)
            )
        return [a / 100.0 for (_, _, a) in probes]

    # --- the loop ---------------------------------------------------------------------------
    def _on_signal(self, signum, frame) -> None:
        self.stop_requests.append(CAUSE_TERM if signum == signal.SIGTERM else CAUSE_USER)

    def _keys(self) -> None:
        """``q`` then Enter stops (category 1)."""
        for line in sys.stdin:
            if line.strip().lower() == "q":
                self.stop_requests.append(CAUSE_USER)
                return

    def run(self) -> Summary:
        p = self.p
        rt = p.runtime
        n = p.built.model.dof
        summary = Summary(warnings=list(p.warnings))
        frames = None
        old_handlers = {}
        self.t0 = time.perf_counter()
        try:
            frames = self._open()
            pose_deg = self._probe(frames)
            q0 = rt.joint_pose(pose_deg)
            if self.confirm is not None and not self.confirm(q0):
                raise SessionError("not confirmed: no torque was sent")
            sc = p.scenario
            lead = rt.start(
                q0,
                sc.vector("trajectory", "v_max", n).tolist(),
                sc.vector("trajectory", "a_max", n).tolist(),
                p.duration,
            )
            summary.lead_in_s = lead
            if self.log_path is not None:
                self.logw = SessionLog(self.log_path, p.names, self._meta(), self._attachments())
            if self.live_port is not None:
                from aanexo.runtime.live import LiveView

                self.live = LiveView(p.names, self.live_port)
                self.event(0.0, "live", f"Foxglove: ws://127.0.0.1:{self.live.port}")
            for w in p.warnings:
                self.event(0.0, "warning", w)
            for f in self.faults:
                if f.kind == "nan":
                    rt.inject_nan_torque_at(f.at)
            frames.send(rt.start_frames())
            frames.collect(0.02)  # the 0xB3 echoes
            if threading.current_thread() is threading.main_thread():
                for sig in (signal.SIGINT, signal.SIGTERM):
                    old_handlers[sig] = signal.signal(sig, self._on_signal)
            if sys.stdin is not None and sys.stdin.isatty():
                threading.Thread(target=self._keys, daemon=True).start()
            self.event(
                0.0,
                "start",
                f"q0 = {np.round(np.rad2deg(q0), 2).tolist()} deg, "
                f"lead-in {lead:.2f} s, {p.rate:g} Hz, {self.motors} motors",
            )
            self._loop(frames, summary, n)
        finally:
            if frames is not None:
                # Every way out: torque off on every motor, whatever happened above.
                try:
                    frames.send(rt.shutdown_frames())
                except Exception:  # noqa: BLE001 - keep going: close everything else
                    pass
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
            summary.exit_status = (
                EXIT_FAULT if cat == 0 else EXIT_END if code == 1 else EXIT_STOPPED
            )
            if self.logw is not None:
                self.logw.event(summary.duration_s, "summary", " | ".join(summary.lines()))
                self.logw.close()
        summary.events = self.events
        if self.logw is not None:
            summary.log = str(self.log_path)
            summary.emg_samples = self.logw.counts["emg_samples"]
        return summary

    def _loop(self, frames: Frames, summary: Summary, n: int) -> None:
        p, rt = self.p, self.p.runtime
        period = 1.0 / p.rate
        width = rt.width
        row = np.zeros(width)
        cap = int((rt.end_time + 5 * p.rig.safety["stop_ramp_s"] + 10) * p.rate) + 16
        wake = np.zeros(cap)
        compute = np.zeros(cap)
        starts = np.zeros(cap)
        numbers = np.zeros(cap, dtype=np.int64)
        i = 0  # ticks that ran (k counts deadlines, skipped ones too)
        col = {name: i for i, name in enumerate(p.names)}
        ie = [col[f"q{j + 1}"] for j in range(n)], [col[f"q_d{j + 1}"] for j in range(n)]
        it = [col[f"tau{j + 1}"] for j in range(n)]
        max_err, max_tau = np.zeros(n), np.zeros(n)
        exception_at = min((f.at for f in self.faults if f.kind == "exception"), default=math.inf)
        miss = 0
        k = 0
        last_status = -1.0
        state_prev = "enable"
        gc_was = gc.isenabled()
        gc.disable()
        old_switch = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        notes = _set_realtime() if self.realtime else []
        for note in notes:
            self.event(0.0, "warning", note)
        t_start = self.clock() + 2 * SPIN_S
        self.loop_start = t_start
        self.emg.start(self.t0 + t_start)
        stale = float(p.scenario.raw["emg"]["stale_s"]) if p.scenario.has_emg else math.inf
        last_sample = 0.0
        silent = False
        try:
            while True:
                deadline = t_start + k * period
                now = self.clock()
                if now < deadline - SPIN_S:
                    time.sleep(deadline - SPIN_S - now)
                while self.clock() < deadline:
                    time.sleep(0)  # spin, but let other threads take the GIL
                begin = self.clock()
                t = k * period
                if self.stop_requests:
                    for c in self.stop_requests:
                        rt.request_stop(c)
                    self.stop_requests.clear()
                if t >= exception_at:
                    exception_at = math.inf
                    raise InjectedFault(f"fault injected at t = {t:.3f} s")
                n_rx = frames.drain()
                samples, times, stamps = self.emg.take(t)
                if len(samples):
                    last_sample = t
                    if silent:
                        silent = False
                        self.event(t, "emg", f"{self.emg.name}: samples again")
                elif not silent and self.emg.fs and t - last_sample > stale:
                    silent = True
                    self.event(
                        t,
                        "emg",
                        f"{self.emg.name}: no samples for {stale:g} s: "
                        "full assistance until they come back",
                    )
                late = miss > 0
                # A live stream's session times (on its sample count) let the pipeline flag
                # lost samples; a recording's are regular and need no check.
                timed = times if len(stamps) else stamps
                tx = rt.tick(t, frames.buf, n_rx, np.ravel(samples), timed, late, row)
                frames.send(tx)
                end = self.clock()
                if i < cap:
                    wake[i], compute[i], starts[i], numbers[i] = (
                        begin - deadline,
                        end - begin,
                        begin,
                        k,
                    )
                i += 1
                miss_now = int(end > deadline + period)
                miss = miss_now
                summary.misses += miss_now
                summary.late_replies += int(row[col["late_replies"]])
                if row[col["state"]] <= 1:  # tracking: enable and run, not the stop
                    np.maximum(max_err, np.abs(row[ie[0]] - row[ie[1]]), out=max_err)
                    np.maximum(max_tau, np.abs(row[it]), out=max_tau)
                if self.live is not None:
                    self.live.publish(row)
                if self.logw is not None:
                    per = (begin - starts[i - 2]) * 1e6 if 1 < i <= cap else period * 1e6
                    self.logw.tick(
                        row.copy(), (per, (begin - deadline) * 1e6, (end - begin) * 1e6, miss_now)
                    )
                    if len(samples):
                        self.logw.emg(t, times, stamps, samples)
                state = rt.state
                if state != state_prev:
                    code, index, cat, text = rt.cause
                    kind = "stop" if state in ("stopping", "off") else "state"
                    self.event(
                        t,
                        kind,
                        f"{state_prev} -> {state}" + (f": {text} (category {cat})" if code else ""),
                    )
                    state_prev = state
                if self.status is not None and t - last_status >= 0.25:
                    last_status = t
                    self._status_line(t, row, col, summary, state, n)
                k += 1
                # A tick that overran its next deadline: skip the ticks it swallowed.
                behind = int((self.clock() - t_start) / period) - k
                if behind > 0:
                    summary.misses += behind
                    k += behind
                if state == "off":
                    break
        except Exception as e:
            # Category 0: the tick that follows sends 0x80 to every motor (and run() again).
            rt.request_stop(CAUSE_EXCEPTION)
            summary.exception = f"{type(e).__name__}: {e}"
            self.event(k * period, "exception", summary.exception)
            tx = rt.tick(k * period, frames.buf, 0, np.zeros(0), np.zeros(0), False, row)
            frames.send(tx)
        finally:
            if self.realtime:
                _restore_scheduler()
            sys.setswitchinterval(old_switch)
            if gc_was:
                gc.enable()
        m = min(i, cap)
        summary.ticks = i
        summary.duration_s = k * period
        w, c = wake[:m] * 1e6, compute[:m] * 1e6
        # The period between ticks that ran one after the other (a skipped tick is a miss).
        next_one = np.diff(numbers[:m]) == 1
        per = np.abs(np.diff(starts[:m])[next_one] - period) * 1e6
        summary.period_us, summary.wake_us, summary.compute_us = (
            percentiles(per),
            percentiles(w),
            percentiles(c),
        )
        summary.max_error, summary.max_torque = max_err.tolist(), max_tau.tolist()
        if self.status is not None and hasattr(self.status, "isatty") and self.status.isatty():
            self.status.write("\r\033[K")

    def _status_line(self, t, row, col, summary, state, n) -> None:
        s = self.status
        if not (hasattr(s, "isatty") and s.isatty()):
            return
        j = n
        e = row[col[f"q{j}"]] - row[col[f"q_d{j}"]]
        alpha = row[col["alpha"]]
        s.write(
            f"\r{t:7.2f} s  {state:8s}  lambda {row[col['lambda']]:5.2f}  "
            f"alpha {'  -  ' if alpha != alpha else f'{100 * alpha:5.1f}%'}  "
            f"e{j} {1e3 * e:+7.2f} mrad  tau{j} {row[col[f'tau{j}']]:+6.2f} N m  "
            f"misses {summary.misses}\033[K"
        )
        s.flush()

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
        }

    def _attachments(self) -> dict[str, str]:
        p = self.p
        return {
            "scenario.toml": _scenario_text(p.scenario),
            "rig.toml": p.rig.text,
            "model.toml": p.built.model.to_toml_string(),
        }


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
    sim = _core.SimMotors(b.plant, b.disturbances, [m.as_tuple() for m in motors], start.tolist())
    for f in faults:
        f.apply(sim, len(motors))
    sc = prep.scenario
    n = b.model.dof
    rt.start(
        start.tolist(),
        sc.vector("trajectory", "v_max", n).tolist(),
        sc.vector("trajectory", "a_max", n).tolist(),
        prep.duration,
    )
    ticks = int((rt.end_time + 3 * prep.rig.safety["stop_ramp_s"]) * prep.rate) + 2
    emg = b.emg_all if b.emg_all is not None and len(b.emg_all) else b.emg
    rows = _core.lockstep_run(rt, sim, np.ravel(emg).tolist(), b.emg_fs, latency, ticks)
    return {name: rows[:, i] for i, name in enumerate(prep.names)}
