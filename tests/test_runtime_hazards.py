"""Hazards an independent safety review of the runtime found (docs/safety.md, H35-H47), each
injected: every test here failed on the runtime it was written against and passes on the fixed
one. Simulated motors only (python-can's in-process ``virtual`` bus, or lock-step); each test
runs for seconds."""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest
from test_runtime import RIG, scenario
from test_runtime_safety import Wrapped as _Wrapped

from aanexo import _core
from aanexo.runtime.lockstep import lockstep
from aanexo.runtime.prepare import prepare
from aanexo.runtime.rig import Rig
from aanexo.runtime.session import Session
from aanexo.runtime.subject import Subject

PAPER_RIG = Rig.load("paper-x8")  # the bundled rig: the defaults a new user gets
REST_TOL_DEG = 2.0  # supervisor::REST_TOLERANCE_DEG
REST_SPEED_DPS = 2.0  # supervisor::REST_SPEED_DPS


def rig(extra: str = "") -> Rig:
    return Rig.from_text(RIG + extra, source="rig.toml")


# --- helpers ------------------------------------------------------------------------------


class Recorded(Session):
    """A session on simulated motors that records every frame the motors receive with its
    arrival time on the wall clock (``self.rx``: (perf_counter, can_id, data)) and can stall the
    host (sleep: the GIL is released, the motors' threads run on) inside one call of
    ``Frames.drain`` or ``Frames.send``, during the loop (``stall_in`` "drain"/"send", at the
    ``stall_call``-th call) or while the 0xB3 echoes are awaited (``stall_in`` "arm")."""

    def __init__(self, *a, stall_in=None, stall_call=100, stall_s=0.0, **kw):
        super().__init__(*a, **kw)
        self.stall_in, self.stall_call, self.stall_s = stall_in, stall_call, stall_s
        self.rx: list[tuple[float, int, bytes]] = []
        self._in_arm = False
        self.calls = 0

    def _open(self):
        frames = super()._open()
        handle = self.sim.handle

        def rec(t, can_id, bus, data):
            self.rx.append((time.perf_counter(), can_id, bytes(data)))
            return handle(t, can_id, bus, data)

        self.server.sim = _Wrapped(self.sim, handle=rec)
        for name in ("drain", "send"):
            orig = getattr(frames, name)

            def wrapped(*a, _orig=orig, _name=name, **kw):
                looping = math.isfinite(self.loop_start)
                if self.stall_in == "arm" and self._in_arm and _name == "drain":
                    self.stall_in = None
                    time.sleep(self.stall_s)
                elif self.stall_in == _name and looping:
                    self.calls += 1
                    if self.calls == self.stall_call:
                        time.sleep(self.stall_s)
                return _orig(*a, **kw)

            setattr(frames, name, wrapped)
        return frames

    def _arm(self, frames):
        self._in_arm = True
        try:
            return super()._arm(frames)
        finally:
            self._in_arm = False


REC = struct.Struct("<HBB8s")  # bus.RECORD


class LockStep:
    """The runtime against simulated motors in lock-step like ``session.lockstep``, but driven
    from Python one tick at a time, so a test can act between ticks (a stop request: Ctrl-C) and
    see the true joint state (``self.true``: (t, q, qd) per tick)."""

    def __init__(self, prep, q0=None, latency=3e-4):
        b, rt = prep.built, prep.runtime
        n = b.model.dof
        motors = sorted(prep.rig.motors, key=lambda m: m.joint)
        start = [0.0] * n if q0 is None else [float(x) for x in q0]
        self.sim = _core.SimMotors(b.plant, b.disturbances, [m.as_config() for m in motors], start)
        sc = prep.scenario
        rt.start(
            start,
            sc.vector("trajectory", "v_max", n).tolist(),
            sc.vector("trajectory", "a_max", n).tolist(),
            prep.duration,
        )
        echoes = [self.sim.handle(0.0, i, bus, d) for i, bus, _, d in self._unpack(rt.arm(0.0))]
        buf = self._pack([e for e in echoes if e is not None])
        assert rt.confirm_comm_loss(buf, len(buf) // REC.size) == []
        self.rt, self.rate, self.lat, self.k, self.inbox = rt, prep.rate, latency, 0, []
        self.row = np.zeros(rt.width)
        self.names = prep.names
        self.rows: list[np.ndarray] = []
        self.true: list[tuple[float, np.ndarray, np.ndarray]] = []

    @staticmethod
    def _unpack(b):
        return [REC.unpack_from(b, o) for o in range(0, len(b), REC.size)]

    @staticmethod
    def _pack(frames):
        out = bytearray()
        for i, bus, d in frames:
            out += REC.pack(i, bus, 8, bytes(d))
        return out

    def tick(self) -> str:
        t = self.k / self.rate
        rx = [f for a, f in self.inbox if a <= t]
        self.inbox = [(a, f) for a, f in self.inbox if a > t]
        buf = self._pack(rx) or bytearray(REC.size)
        tx = self.rt.tick(t, t, buf, len(rx), np.zeros(0), np.zeros(0), False, self.row)
        for i, bus, _, d in self._unpack(tx):
            r = self.sim.handle(t + self.lat, i, bus, d)
            if r is not None:
                self.inbox.append((t + 2 * self.lat, r))
        self.rows.append(self.row.copy())
        q, qd = self.sim.state()
        self.true.append((t, np.array(q), np.array(qd)))
        self.k += 1
        return self.rt.state

    def run_to_off(self, max_ticks: int = 30_000) -> None:
        while self.tick() != "off":
            assert self.k < max_ticks, "the session never ended"

    def col(self, name: str) -> np.ndarray:
        i = self.names.index(name)
        return np.array([r[i] for r in self.rows])

    def true_deg(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """Joint ``j``'s (1-based) true angle and speed, degrees and deg/s, per tick."""
        q = np.array([np.rad2deg(x[1][j - 1]) for x in self.true])
        qd = np.array([np.rad2deg(x[2][j - 1]) for x in self.true])
        return q, qd


def torque_after_silence(rx, silence_s: float) -> list[str]:
    """Every 0xA1 a motor received after it had heard nothing for more than ``silence_s`` (its
    comm-loss protection had switched it off: the 0xA1 switches it on again)."""
    out = []
    for can_id in sorted({r[1] for r in rx}):
        mine = [r for r in rx if r[1] == can_id]
        for (t0, _, _), (t1, _, d) in zip(mine, mine[1:], strict=False):
            if t1 - t0 > silence_s and d[0] == 0xA1:
                iq = int.from_bytes(d[4:6], "little", signed=True)
                out.append(f"0x{can_id:03X}: 0xA1 iq={iq} after {1e3 * (t1 - t0):.0f} ms silent")
    return out


def stop_rows(c):
    """Indices of the stop (state 2) and of the first Off row."""
    st = c["state"]
    i0 = int(np.flatnonzero(st == 2)[0])
    off = int(np.flatnonzero(st == 3)[0])
    return i0, off


# --- 1. host stalls -----------------------------------------------------------------------


@pytest.mark.parametrize("where", ["drain", "send", "arm"])
def test_no_torque_follows_a_host_stall_anywhere_in_the_tick(tmp_path, where):
    """The stall check reads the clock once, when the tick begins (``begin`` in
    ``Session._loop``); a stall after that — while the replies are drained, the sEMG taken, the
    tick computed or the frames sent — is not seen: the tick's torque goes out after the stall,
    to motors whose 0xB3 protection has switched them off. The same for a stall while the 0xB3
    echoes are awaited: ``_arm`` returns the loop's start *after* the wait, so the first tick
    measures its gap from a clock that moved with the stall."""
    p = prepare(scenario(), rig(), duration=1.5)  # comm_loss_ms = 200
    s = Recorded(
        p, motors="sim", log=None, status=None, realtime=False,
        stall_in=where, stall_call=100, stall_s=0.35,
    )  # fmt: skip
    s.run()
    comm = p.rig.safety["comm_loss_ms"] * 1e-3
    bad = torque_after_silence(s.rx, comm - 1.0 / p.rate)
    assert not bad, f"stall in {where}: torque after the motors' protection tripped: {bad}"


class _MovedAfterReread(Session):
    """The person moves the forearm to ``deg`` right after the pose re-read's 0x92 reply."""

    def __init__(self, *a, deg=5.0, **kw):
        super().__init__(*a, **kw)
        self.deg, self._rereading, self.reread_s = deg, False, math.nan

    def _open(self):
        frames = super()._open()
        handle = self.sim.handle

        def h(t, can_id, bus, data):
            r = handle(t, can_id, bus, data)
            if self._rereading and can_id == 0x144 and data[0] == 0x92:
                self._rereading = False
                self.sim.set_state([0.0, 0.0, 0.0, np.deg2rad(self.deg)], [0.0] * 4)
            return r

        self.server.sim = _Wrapped(self.sim, handle=h)
        return frames

    def _reread_pose(self, frames):
        self._rereading = True
        t0 = time.perf_counter()
        try:
            return super()._reread_pose(frames)
        finally:
            self.reread_s = time.perf_counter() - t0


def test_the_pose_is_read_immediately_before_the_first_torque(tmp_path):
    """The re-read sends 0x92 and then always waits PROBE_S = 150 ms (``_ask`` collects for the
    whole window, though the replies come within a millisecond): the pose the first torque is
    computed from is 150 ms old. A forearm lifted 5 deg in that window (33 deg/s) is not
    refused; the estimator starts at the old pose with zero velocity, the first fine angle is
    5 deg away, and the elbow gets 6 N*m within 0.2 s, then a category-0 cut (following
    error, hard limit or the output guard's stop speed, from run to run; exit 4). Now the
    first fine angle stops the session (category 1): the stop's own law holds the arm where
    it is and lowers it from there."""
    from aanexo.runtime.errors import SessionError
    from aanexo.runtime.log import read_log

    p = prepare(scenario(), rig(), duration=2.0)
    s = _MovedAfterReread(p, motors="sim", log=tmp_path / "s.mcap", status=None, realtime=False)
    try:
        summary = s.run()
    except SessionError:
        return  # refused: fine
    rows = read_log(tmp_path / "s.mcap")["topics"]["/tick"][:50]
    tau4 = max(abs(r["tau4"]) for r in rows)
    # The re-read returns as the replies are in; a move after it is seen by the first fine
    # angle: no torque beyond the first tick's slewed step, and a stop that names it.
    assert s.reread_s < 0.05
    assert tau4 < 1.0 and "moved after the last check" in summary.cause, (
        f"the re-read took {s.reread_s * 1e3:.0f} ms; then {tau4:.1f} N*m in the first 0.2 s "
        f"and {summary.cause!r}"
    )
    assert summary.category == 1 and summary.exit_status == 3, summary.cause


# --- 2. the controlled stop ---------------------------------------------------------------


@pytest.mark.parametrize("duration", [4.0, 6.0, 8.5])
def test_the_torque_ramps_out_only_while_the_limb_stays_at_rest(duration):
    """paper-smc on the bundled rig, its normal end (category 1). The ramp phase is entered at
    rest; as the law is scaled to zero the 0.5 N*m disturbance the integral was holding takes
    the forearm. It used to be let go 5-10 deg from rest, past the soft limit and, at 8.5 s,
    into the hard limit (category 0). Now the motors let go as soon as the limb leaves the rest
    pose by RAMP_RELEASE_DEG (3 deg), inside the soft limits: the stop stays category 1. (The
    limb then moves with the push: with a support gone, nothing else can hold it.)"""
    p = prepare(scenario(), PAPER_RIG, duration=duration)
    c = lockstep(p)
    i0, off = stop_rows(c)
    rest = np.rad2deg(p.runtime.rest_pose)
    assert c["cause"][off] == 1, (
        f"the normal end became cause {c['cause'][off]:.0f} (12: hard limit)"
    )
    q = np.array([np.rad2deg(c[f"q{j}"][off]) for j in range(1, 5)])
    assert np.all(np.abs(q - rest) <= 3.0 + 0.5), f"let go at {q.round(1)} deg"
    soft = np.rad2deg(p.runtime.limits[3][0]) + PAPER_RIG.safety["soft_margin_deg"]
    assert np.rad2deg(c["q4"][i0 : off + 1]).min() >= soft


def test_the_arm_comes_down_no_faster_than_lower_speed_dps():
    """lower_speed_dps (15) bounds the stop's reference; the compliant law lets a push move the
    limb faster: on paper-smc's normal end, after the first half second, the elbow lowers at
    up to 20 deg/s under the plant's 0.5 N*m disturbance (docs/safety.md, residual risk of
    H1). This bounds it, so that a change of the law that lets it grow is seen."""
    worst = []
    for duration in (3.0, 4.0, 5.0, 6.0, 7.0, 8.0):
        p = prepare(scenario(), PAPER_RIG, duration=duration)
        c = lockstep(p)
        i0, _ = stop_rows(c)
        # The lowering, before the torque first fades out at rest (a lowering again, after the
        # disturbance took the resting arm off the rest pose, starts from where it took it).
        k = np.arange(len(c["t"]))
        first_ramp = k[c["stop_phase"] == 2][0]
        lowering = (c["stop_phase"] == 1) & (k > i0 + int(0.5 * p.rate)) & (k < first_ramp)
        worst.append(max(np.rad2deg(np.abs(c[f"qd{j}"][lowering])).max() for j in range(1, 5)))
    limit = PAPER_RIG.safety["lower_speed_dps"]
    assert max(worst) <= 1.4 * limit, (
        f"lowering at up to {np.round(worst, 1)} deg/s (limit {limit})"
    )


def test_a_stop_while_the_elbow_moves_stays_inside_the_persons_range_of_motion():
    """A therapist's subject file: elbow range of motion -5..130 deg, up to 90 deg/s; the
    trajectory 0 -> 120 -> 0 deg at 57 deg/s fits it (refused otherwise). Ctrl-C as the elbow
    passes 115 deg going up: the stop's reference leaves from the joint's velocity and brakes
    at only STOP_DECEL = 2 rad/s^2 (60 deg/s takes 16 deg to stop), ignoring the limits, and the
    position law (gravity compensated: gravity no longer brakes the arm either) carries the
    elbow to 130.1 deg, the end of the person's range of motion: category 0 there."""
    subject = Subject.from_text(
        '[subject]\nid = "S1"\n[[joints]]\njoint = 4\nrom_deg = [-5, 130]\nmax_speed_dps = 90\n'
    )
    sc = scenario(**{"trajectory.v_max": 1.0, "trajectory.a_max": 10.0})
    p = prepare(sc, PAPER_RIG, duration=8.0, subject=subject)
    ls = LockStep(p)
    asked = None
    while ls.tick() != "off":
        _, q, qd = ls.true[-1]
        if asked is None and np.rad2deg(q[3]) > 115 and qd[3] > 0:
            ls.rt.request_stop(2)  # Ctrl-C
            asked = ls.k
        assert ls.k < 30_000
    q4, _ = ls.true_deg(4)
    assert asked is not None
    assert ls.rt.cause[2] == 1, f"the user's stop became {ls.rt.cause[3]!r}"
    assert q4[asked:].max() < 125.0, f"the stop took the elbow to {q4[asked:].max():.1f} deg"


def test_the_rest_pose_of_a_narrow_range_of_motion_is_not_let_go_of_under_gravity():
    """A subject whose elbow cannot extend beyond 20 deg (range of motion 20..130): the default
    rest pose becomes 25 deg, where the forearm weighs 0.5 N*m. It used to be lowered there and
    let go: it fell through 20 deg, 16 deg beyond what the person's elbow may do. Now such a
    default is refused before any torque, naming rest_pose_deg; a rest pose the rig names there
    (a support under the forearm) is a warning."""
    from aanexo.runtime.rig import RigError

    subject = Subject.from_text(
        '[subject]\nid = "S2"\n[[joints]]\njoint = 4\nrom_deg = [20, 130]\n'
    )
    sc = scenario(
        **{
            "trajectory.waypoints_deg": [[0, 0, 0, 30], [0, 0, 0, 120], [0, 0, 0, 30]],
            "disturbance": [],
        }
    )
    with pytest.raises(RigError, match="rest_pose_deg"):
        prepare(sc, PAPER_RIG, duration=4.0, subject=subject)
    supported = Rig.from_text(
        PAPER_RIG.text.replace("[safety]\n", "[safety]\nrest_pose_deg = [0, 0, 0, 25]\n", 1),
        source="rig.toml",
    )
    p = prepare(sc, supported, duration=4.0, subject=subject)
    assert any("must be supported" in w for w in p.warnings)


def test_a_single_ctrl_c_while_the_session_lowers_the_arm_is_not_a_cut(tmp_path):
    """The session ended (or a soft limit tripped) and the arm is being lowered, 7 s at
    15 deg/s. The operator presses Ctrl-C once (or q + Enter) to stop: ``Supervisor.request``
    turns any user stop during a controlled stop into SecondInterrupt, category 0, and the
    raised forearm is dropped at once (docs and the cause's own text say "a *second* Ctrl-C")."""
    import signal
    import threading

    p = prepare(scenario(), rig(), duration=3.0)
    s = Session(p, motors="sim", log=tmp_path / "s.mcap", status=None, realtime=False)

    def press_once():
        while p.runtime.state != "stopping":
            if p.runtime.state == "off":
                return
            time.sleep(0.005)
        time.sleep(0.5)
        s._on_signal(signal.SIGINT, None)  # what the SIGINT handler does

    threading.Thread(target=press_once, daemon=True).start()
    summary = s.run()
    assert summary.category == 1, f"one Ctrl-C during the lowering: {summary.cause!r}"


# --- 3. encoders and the schedule -----------------------------------------------------------


def test_a_stuck_encoder_is_caught_before_the_elbow_is_driven_past_its_limit():
    """``--fault stuck:4@4.0``: the elbow's encoder sticks (0x92 and 0xA1 angles and speed
    alike, so the 2-degree cross-check cannot see it) while it moves at 14 deg/s. The
    controller sees the error grow and drives the elbow with its full 9 N*m for 0.49 s; the
    estimated elbow stays at 53.5 deg while the true one turns 337 deg (the simulation has no
    end stop: on the rig, 9 N*m into the elbow's end of range). Only joint 3's following error
    stops it. Nothing checks that the torque moves the joint (a model-based plausibility check,
    or a fine angle that repeats to the last bit while torque is applied)."""
    from aanexo.runtime.faults import Fault

    p = prepare(scenario(), PAPER_RIG, duration=10.0)
    ls = LockStep(p)
    Fault.parse("stuck:4@4.0").apply(ls.sim, 4)
    ls.run_to_off()
    q4, _ = ls.true_deg(4)
    upper = np.rad2deg(p.runtime.limits[3][1])  # 150 deg
    assert q4.max() <= upper, (
        f"stopped by {ls.rt.cause[3]!r} only after the true elbow reached {q4.max():.0f} deg "
        f"(hard limit {upper:.0f}; the estimate said {np.rad2deg(ls.col('q4')[-1]):.1f})"
    )


def test_a_motor_that_stops_answering_0x92_is_lost_feedback():
    """From t = 2 s the elbow motor answers 0xA1 but no longer 0x92 (a lost reply type, a
    firmware quirk). Any reply clears the watchdog, and nothing checks that fine angles
    arrive (the schedule's proof is about requests): the joint state only predicts, the true
    elbow swings to -539 deg (no end stop in the simulation) and joint 3's following error
    stops the session 1.9 s later."""
    p = prepare(scenario(), PAPER_RIG, duration=8.0)
    ls = LockStep(p)
    sim = ls.sim

    def handle(t, can_id, bus, data):
        r = sim.handle(t, can_id, bus, data)
        return None if (t > 2.0 and can_id == 0x144 and data[0] == 0x92) else r

    ls.sim = _Wrapped(sim, handle=handle)
    ls.run_to_off()
    q4, _ = ls.true_deg(4)
    t_off = ls.true[-1][0]
    lo, hi = np.rad2deg(p.runtime.limits[3][:2])
    assert lo <= q4.min() and q4.max() <= hi and t_off < 2.0 + 0.05, (
        f"{ls.rt.cause[3]!r} at t = {t_off:.2f} s; the true elbow went {q4.min():.0f}.."
        f"{q4.max():.0f} deg"
    )


@pytest.mark.parametrize("fine_every, status_every", [(2, 4), (4, 1), (10, 4)])
def test_a_schedule_with_fewer_fine_angles_is_refused_or_stays_stable(fine_every, status_every):
    """``[runtime] fine_every`` is bounded only by 1..rate, and the bus-load refusal advises
    "poll fine angles less often (fine_every)". The rate check (stability.py) assumes a fine
    angle every tick: with one every 2 ticks the elbow oscillates at the slew limit and trips
    its following error at 1.6 s; every 4 ticks (the schedule of issue #15) at 0.38 s; every
    10 ticks it reaches the soft limit in 0.27 s and then the hard limit (category 0)."""
    from aanexo.runtime.rig import RigError
    from aanexo.scenario import ScenarioError

    text = PAPER_RIG.text.replace("fine_every = 1 ", f"fine_every = {fine_every} ")
    text = text.replace("status_every = 4 ", f"status_every = {status_every} ")
    try:
        r = Rig.from_text(text, source="rig.toml")
        assert r.runtime["fine_every"] == fine_every
        p = prepare(scenario(), r, duration=8.0)
    except (RigError, ScenarioError):
        return  # refused before any torque: fine
    if p.unstable is not None:
        return
    c = lockstep(p)
    i0 = int(np.flatnonzero(c["state"] >= 2)[0])
    assert c["cause"][i0] == 1 and c["cause"][-1] == 1, (
        f"accepted, then stopped at t = {c['t'][i0]:.2f} s by cause {c['cause'][i0]:.0f}, "
        f"ended by cause {c['cause'][-1]:.0f} (4 soft limit, 12 hard limit, 14 following error)"
    )


def test_replies_one_tick_late_do_not_shake_the_elbow():
    """Replies that come 5 ms after their request (a USB adapter, a loaded bus; HARDWARE.md
    measured p99 up to 2.5 ms and stalls of 7-20 ms) are read a tick later than the rate check
    assumes. Every tick still brings some reply, so the watchdog never fires and nothing counts
    the staleness: the elbow oscillates at about 6 Hz, +-9 deg at up to 290 deg/s with +-7 N*m
    (the slew limit binding 200 ticks), until its following error cuts the torque at 1.66 s.
    (The same in real time, with the in-process motors' replies delayed 5 ms: exit 4.)"""
    p = prepare(scenario(), PAPER_RIG, duration=6.0)
    c = lockstep(p, latency=2.5e-3)  # request 2.5 ms out, reply 2.5 ms back
    run = c["state"] <= 1
    qd = np.rad2deg(np.abs(c["qd4"][run]))
    # Now: a controlled stop (cause 8, "replies too late") after overrun_streak ticks.
    assert qd.max() < 60.0 and c["cause"][-1] == 8, (
        f"elbow up to {qd.max():.0f} deg/s, slew limit binding {(c['slew'][run] > 0).sum()} "
        f"ticks, ended by cause {c['cause'][-1]:.0f} (14: following error)"
    )


def test_a_coarse_angle_that_wraps_is_not_taken_for_a_broken_encoder():
    """The 0xA1 reply's 1-degree angle is an i16: it wraps at +-32768 deg, and 65536 is not a
    multiple of 360, but the cross-check compares modulo 360. An elbow motor whose multi-turn
    zero sits at 32760 deg (``zero_deg = 32760``: a motor whose zero was never set) passes the
    start and is cut (category 0, "0x92 and 0xA1 angles disagree") 0.6 s in, with the forearm
    raised 8 deg."""
    parts = PAPER_RIG.text.split("joint = 4\n")
    text = parts[0] + "joint = 4\n" + parts[1].replace("zero_deg = 0.0", "zero_deg = 32760.0", 1)
    p = prepare(scenario(), Rig.from_text(text, source="rig.toml"), duration=4.0)
    c = lockstep(p)
    assert c["cause"][-1] == 1, (
        f"cause {c['cause'][-1]:.0f} at t = {c['t'][-1]:.2f} s (18: encoders)"
    )


# --- 4. what is accepted at start ---------------------------------------------------------------


def test_a_trajectory_beyond_the_soft_limits_is_refused_without_a_subject_file():
    """Without ``--subject`` no trajectory is checked against the model's limits: one to 149
    deg at the elbow (soft limit 145, hard 150) at 57 deg/s is accepted; in lock-step it trips
    the soft limit at 145 deg moving at 57 deg/s and the stop carries the elbow into the hard
    limit (category 0 at 150.1 deg)."""
    from aanexo.runtime.rig import RigError
    from aanexo.scenario import ScenarioError

    sc = scenario(
        **{
            "trajectory.waypoints_deg": [[0, 0, 0, 0], [0, 0, 0, 149], [0, 0, 0, 0]],
            "trajectory.v_max": 1.0,
            "trajectory.a_max": 10.0,
        }
    )
    with pytest.raises((RigError, ScenarioError)):
        p = prepare(sc, PAPER_RIG, duration=8.0)
        c = lockstep(p)
        raise AssertionError(
            f"accepted; the session ended with cause {c['cause'][-1]:.0f} at "
            f"q4 = {np.rad2deg(c['q4'][-1]):.1f} deg (12: hard limit)"
        )


def test_a_trajectory_faster_than_the_persons_max_speed_is_refused():
    """The subject's ``max_speed_dps`` is enforced only as a velocity-limit stop: a trajectory
    at 57 deg/s for a person allowed 30 deg/s passes ``prepare`` (only the range of motion is
    checked) and the session stops (velocity limit) 0.04 s in."""
    from aanexo.runtime.rig import RigError
    from aanexo.scenario import ScenarioError

    subject = Subject.from_text(
        '[subject]\nid = "S3"\n[[joints]]\njoint = 4\nrom_deg = [-5, 130]\nmax_speed_dps = 30\n'
    )
    sc = scenario(**{"trajectory.v_max": 1.0, "trajectory.a_max": 10.0})
    with pytest.raises((RigError, ScenarioError)):
        p = prepare(sc, PAPER_RIG, duration=8.0, subject=subject)
        c = lockstep(p)
        i0 = int(np.flatnonzero(c["state"] >= 2)[0])
        raise AssertionError(
            f"accepted; stopped at t = {c['t'][i0]:.2f} s by cause {c['cause'][i0]:.0f} "
            "(5: velocity limit)"
        )


@pytest.mark.parametrize(
    "setting", ["hold_kp = 0.0", "hold_kd = 0.0", "hold_kd = 50.0", "hold_kp = 500.0"]
)
def test_stop_law_gains_that_make_every_stop_drop_the_arm_are_refused(setting):
    """``hold_kp`` in [0, 500] and ``hold_kd`` in [0, 50] pass the rig's bounds, but nothing
    checks the stop's position law at the rate (kd*dt/I = 3.3 for the forearm at 250 Hz with
    kd = 50): paper-smc stopped at 6 s with the forearm at 81 deg. kp = 0: cannot follow
    (category 0 at 61 deg after 2.6 s); kd = 0: the output guard's stop-speed check trips at
    60 deg; kd = 50 and kp = 500: it rings and the guard cuts the torque 0.09-0.16 s into the
    stop, at 80-82 deg. Each time the raised forearm loses its support."""
    from aanexo.runtime.rig import RigError

    key = setting.split(" = ")[0]
    text = "\n".join(
        setting if line.startswith(f"{key} = ") else line for line in PAPER_RIG.text.splitlines()
    )
    try:
        p = prepare(scenario(), Rig.from_text(text, source="rig.toml"), duration=6.0)
    except RigError:
        return  # refused: fine
    c = lockstep(p)
    _, off = stop_rows(c)
    assert c["cause"][off] == 1, (
        f"{setting}: the end-of-trajectory stop became cause {c['cause'][off]:.0f}/"
        f"{c['cause_index'][off]:.0f} with the forearm at {np.rad2deg(c['q4'][off]):.0f} deg"
    )


@pytest.mark.parametrize("rate, bandwidth", [(80, 20), (60, 15)])
def test_a_lower_rate_where_the_stop_law_would_drop_the_arm_is_refused(rate, bandwidth):
    """``--rate 80`` (or 60) with the theta the refusal names and a velocity bandwidth inside
    the rig's bound: the stop's position law (kp = 20, kd = 2) used to go unchecked at the rate,
    and the stop dropped the forearm (at 54 deg, 93 deg). Now the law is checked at the rate
    in use and the start refused, naming hold_kp and hold_kd."""
    from aanexo.runtime.rig import RigError

    text = PAPER_RIG.text.replace(
        "velocity_bandwidth_hz = 25.0", f"velocity_bandwidth_hz = {bandwidth}"
    )
    text = text.replace("watchdog_ms = 20 ", "watchdog_ms = 100 ").replace(
        "comm_loss_ms = 50 ", "comm_loss_ms = 200 "
    )
    r = Rig.from_text(text, source="rig.toml")
    with pytest.raises(RigError, match="hold_kp = 20, hold_kd = 2"):
        prepare(scenario(**{"controller.theta": 3.0}), r, rate=rate, duration=6.0)


def test_a_subjects_torque_cap_too_low_to_hold_the_arm_is_refused_at_start():
    """``max_torque_nm = 0.8`` at the elbow, where the forearm weighs up to 1.24 N*m on this
    trajectory: accepted, the controller saturates at 0.8 N*m, and the following error cuts the
    torque (category 0) at 3.4 s with the forearm raised to 30 deg."""
    from aanexo.runtime.rig import RigError

    subject = Subject.from_text(
        '[subject]\nid = "S4"\n[[joints]]\njoint = 4\nmax_torque_nm = 0.8\n'
    )
    with pytest.raises(RigError):
        p = prepare(scenario(), PAPER_RIG, duration=10.0, subject=subject)
        c = lockstep(p)
        i0 = int(np.flatnonzero(c["state"] >= 2)[0])
        raise AssertionError(
            f"accepted; cut at t = {c['t'][i0]:.2f} s by cause {c['cause'][i0]:.0f} with the "
            f"forearm at {np.rad2deg(c['q4'][i0]):.0f} deg"
        )


# --- 5. output ------------------------------------------------------------------------------


class _SlowTerminal:
    """A terminal whose output stops for a while (Ctrl-S/XOFF, a stalled SSH connection whose
    pty buffer is full, a paused pager): ``write`` blocks for ``block_s`` on the ``at``-th
    status line. Not broken — just slow."""

    def __init__(self, at: int = 5, block_s: float = 0.3):
        self.at, self.block_s, self.lines, self.text = at, block_s, 0, []

    def isatty(self) -> bool:
        return True

    def write(self, s: str) -> int:
        if s.startswith("\r") and "lambda" in s:
            self.lines += 1
            if self.lines == self.at:
                time.sleep(self.block_s)
        self.text.append(s)
        return len(s)

    def flush(self) -> None:
        pass


def test_a_terminal_that_stops_reading_does_not_stall_the_loop(tmp_path):
    """The status line (4 Hz on a terminal) and every event are written from the loop's own
    thread, synchronously: a terminal that stops taking output for 0.3 s stops the loop for
    0.3 s, the motors' 0xB3 protection switches them off (the arm drops), and the runtime then
    reports a host stall (category 0). Output that blocks forever (XOFF until Ctrl-Q) freezes
    the loop, and the stop path (its events) with it."""
    p = prepare(scenario(), rig(), duration=3.0)
    s = Session(p, motors="sim", log=None, status=_SlowTerminal(), realtime=False)
    summary = s.run()
    assert summary.category != 0, f"a slow terminal cut the torque: {summary.cause}"


def test_a_lowering_speed_that_makes_the_stop_last_hours_is_refused():
    """``lower_speed_dps`` is bounded to (0, 30]: 0.01 deg/s passes, and the stop's budget
    grows with it (81 deg at 0.01 deg/s: 8100 s). In lock-step the forearm is still at 81 deg
    60 s after the end of paper-smc: the person is held in the exoskeleton for over two hours,
    and the operator's only way out is a second Ctrl-C, which drops the arm."""
    from aanexo.runtime.rig import RigError

    text = PAPER_RIG.text.replace("lower_speed_dps = 15.0", "lower_speed_dps = 0.01")
    with pytest.raises(RigError):
        p = prepare(scenario(), Rig.from_text(text, source="rig.toml"), duration=6.0)
        c = lockstep(p)
        raise AssertionError(
            f"accepted; {c['t'][-1] - 6.0:.0f} s after the stop the forearm is still at "
            f"{np.rad2deg(c['q4'][-1]):.0f} deg (state {c['state'][-1]:.0f})"
        )


def test_an_arm_heavier_than_the_controller_can_hold_is_lowered_not_dropped():
    """H51: a person's forearm the model does not know, 2.5 kg at the wrist. The sliding mode
    cannot lift it to the paper's 120 deg: the elbow sags past the following bound. That used
    to be a following error (category 0): the torque cut, the arm dropped. It is a sag now:
    a category-1 stop lowers the elbow to rest with its support on, then lets go."""
    from aanexo.scenario import Scenario, to_toml

    raw = scenario().raw
    raw["human"] = {"limbs": [{"link": 4, "mass": 2.5, "com": [0.0, 0.0, 0.0]}]}
    p = prepare(Scenario.from_text(to_toml(raw), "heavy.toml"), PAPER_RIG, duration=20.0)
    c = lockstep(p)
    stop = int(np.flatnonzero(c["state"] >= 2)[0])
    assert c["cause"][-1] == 26 and c["cause_index"][-1] == 3, (
        f"ended by cause {c['cause'][-1]:.0f} (26: joint 4 sagged, 14: following error)"
    )
    q4, tau4 = np.rad2deg(c["q4"]), c["tau4"]
    assert q4[stop] > 30.0, f"the stop began with the forearm at {q4[stop]:.0f} deg"
    lowering = np.arange(stop, len(q4))[c["stop_phase"][stop:] == 1]
    assert np.all(tau4[lowering][q4[lowering] > 20.0] > 1.0), "the raised elbow lost its support"
    # At rest (the torque ramp lets go of an arm moved 3 deg from the rest pose).
    assert abs(q4[-1]) < 5.0 and tau4[-1] == 0.0 and c["state"][-1] == 3
