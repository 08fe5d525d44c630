"""The motor protocol around the loop, over :class:`~aanexo.runtime.bus.Frames`: who answers and
how (:func:`ask`, :func:`answers`: what ``aanexo motors scan`` lists), the start's probe and the
supervisor's start checks (:func:`probe`), where the arm is immediately before the first torque
(:func:`reread_pose`), the comm-loss timeout written and every echo checked (:func:`arm`), and
the torque off on every motor, retried until each motor confirms it (:func:`shutdown`). The
loop's own frames are the Rust runtime's (``Runtime.tick``); the frames here are the RMD-X8 V3
requests of :func:`aanexo._core.rmd_request`, decoded by :func:`aanexo._core.rmd_decode`."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

from aanexo import _core
from aanexo.runtime.bus import Frames
from aanexo.runtime.errors import SessionError
from aanexo.runtime.pacer import SPIN_S
from aanexo.runtime.rig import Motor

#: The probe's requests: status (error bits, volts), the fine angle and the model string.
PROBE = (0x9A, 0x92, 0xB5)
PROBE_S = 0.15
#: The 0xB3 echoes are awaited this long at most, s (the first tick follows at once).
ARM_WAIT_S = 0.02
_RULES = _core.safety_rules()
#: 0x80 is sent this many times at most, each time to the motors whose echo has not come, with
#: this wait (s) for the echoes (Rust's shutdown sequence).
SHUTDOWN_TRIES, SHUTDOWN_WAIT_S = _RULES["shutdown_tries"], _RULES["shutdown_wait_s"]
#: A joint that moved more than this (degrees) between the checks and the first torque refuses
#: the start (the tolerance the runtime holds the first fine angle to).
POSE_MOVED_DEG = _RULES["start_pose_tolerance_deg"]
#: V3 replies come from ``REPLY_BASE + id``, requests go to ``REQUEST_BASE + id``.
REPLY_BASE, REQUEST_BASE = _RULES["reply_base"], _RULES["request_base"]

Frame = tuple[int, int, bytes]  # CAN id, bus index (0-based), data


def ask(
    frames: Frames,
    targets: Iterable[tuple[int, int]],
    cmds: tuple[int, ...],
    wait: float = PROBE_S,
    wait_all: bool = False,
    tolerate_errors: bool = False,
) -> list[Frame]:
    """Send ``cmds`` to every target (bus index, CAN id); every reply that arrives within
    ``wait`` s (with ``wait_all``, only until every target has answered every command). With
    ``tolerate_errors`` a request the bus refuses is passed over (a scan of ids nobody has)."""
    targets = list(targets)
    sent = set()
    for bus, mid in targets:
        for cmd in cmds:
            can_id, data = _core.rmd_request(mid, cmd)
            if tolerate_errors:
                frames.try_request(can_id, bus, data)
            else:
                frames.request(can_id, bus, data)
            sent.add((can_id, bus, data))
    want = {(REPLY_BASE + mid, bus, cmd) for bus, mid in targets for cmd in cmds}

    def answered(got) -> bool:
        return want <= {(i, bus, d[0]) for i, bus, d in got if d}

    # A bus that echoes our own requests shows them on 0x140 + id too: those are not an
    # old-protocol motor's replies (which carry temperature, voltage, angle).
    got = frames.collect(wait, answered if wait_all else None)
    return [f for f in got if f not in sent]


def by_sender(got: Iterable[Frame]) -> dict[tuple[int, int], list[tuple]]:
    """Every reply that decodes, by who sent it: (bus index, CAN id) to its decoded replies
    (:func:`aanexo._core.rmd_decode`), in the order they came."""
    out: dict[tuple[int, int], list[tuple]] = {}
    for can_id, bus, data in got:
        d = _core.rmd_decode(can_id, data)
        if d is not None:
            out.setdefault((bus, d[1]), []).append(d)
    return out


@dataclass
class Answer:
    """What one motor answered to :data:`PROBE`."""

    #: It answered on 0x140 + id: the old protocol V1.6x, not supported.
    old: bool = False
    #: 0x9A: (temperature °C, brake released, bus volts, error bits).
    status: tuple | None = None
    #: 0x92: the output shaft's angle, degrees.
    angle: float | None = None
    #: 0xB5: the model string.
    model: str | None = None


def answers(got: Iterable[Frame]) -> dict[tuple[int, int], Answer]:
    """Who answered and what: (bus index, CAN id) to :class:`Answer`, for every motor with a
    reply that decodes."""
    out = {}
    for key, replies in by_sender(got).items():
        a = out[key] = Answer()
        for d in replies:
            if d[0] == "old":
                a.old = True
            elif d[2] == "status":
                a.status = d[3]
            elif d[2] == "angle":
                a.angle = d[3]
            elif d[2] == "model":
                a.model = d[3]
    return out


def _targets(motors: Sequence[Motor]) -> list[tuple[int, int]]:
    return [(m.bus - 1, m.can_id) for m in motors]


def probe(frames: Frames, motors: Sequence[Motor], runtime: _core.Runtime) -> list[float]:
    """0x9A, 0x92 and 0xB5 to every motor; the supervisor's start checks and the model
    cross-check (refused in one line on any problem); the pose (motor degrees)."""
    found = answers(ask(frames, _targets(motors), PROBE))
    probes, problems = [], []
    for m in motors:
        a = found.get((m.bus - 1, m.can_id), Answer())
        status = angle = None
        if a.status is not None:
            t, brake, volts, errors = a.status
            status = (t, brake, int(round(volts * 10)), errors)
        if a.angle is not None:
            angle = int(round(a.angle * 100))
        if a.model is not None:
            problem = m.check_reported_model(a.model)
            if problem:
                problems.append(problem)
        probes.append((a.old, status, angle))
    problems = runtime.start_problems(probes) + problems
    if problems:
        raise refused(problems)
    return [a / 100.0 for (_, _, a) in probes]


def reread_pose(frames: Frames, motors: Sequence[Motor], pose_deg: list[float]) -> list[float]:
    """Every joint's fine angle again, immediately before the first torque: refuse if one
    is missing or moved more than ``POSE_MOVED_DEG`` since the checks (``pose_deg``, motor
    degrees)."""
    got = by_sender(ask(frames, _targets(motors), (0x92,), wait_all=True))
    now, problems = [], []
    for k, m in enumerate(motors):
        replies = got.get((m.bus - 1, m.can_id), [])
        angle = next((d[3] for d in replies if d[2] == "angle"), None)
        if angle is None:
            problems.append(f"motor {k + 1} (joint {m.joint}): no 0x92 angle before the start")
            continue
        moved = abs(m.direction * (angle - pose_deg[k]))
        if moved > POSE_MOVED_DEG:
            problems.append(
                f"joint {m.joint} moved {moved:.1f} deg since the checks (more than "
                f"{POSE_MOVED_DEG:g}): check the arm is at rest, then start again"
            )
        now.append(angle)
    if problems:
        raise refused(problems)
    return now


def arm(frames: Frames, rt: _core.Runtime, clock: Callable[[], float]) -> float:
    """Write the comm-loss timeout to every motor and confirm every echo; returns the loop's
    start on the session ``clock``. The first tick follows at once."""
    at = clock()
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
        # (The session sends 0x80 to every motor on its way out.)
        raise refused(problems, "no torque was sent; 0x80 sent to every motor")
    # The loop's clock starts where arm()'s did: a stall while the echoes were awaited
    # shows in the first tick's gap (the pacer skips the deadlines it missed).
    return start


def shutdown(frames: Frames, motors: Sequence[Motor], rt: _core.Runtime) -> list[int]:
    """0x78 (brakes) and 0x80 to every motor, again to each whose 0x80 echo has not come,
    ``SHUTDOWN_TRIES`` times at most. Returns the motors (1-based) that never confirmed."""
    pending = {k: m for k, m in enumerate(motors, start=1)}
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
            got = by_sender(frames.collect(0.002))
            for k, m in list(pending.items()):
                replies = got.get((m.bus - 1, m.can_id), [])
                if any(d[2] == "echo" and d[3] == 0x80 for d in replies):
                    del pending[k]
        if not pending:
            break
    return sorted(pending)


def refused(problems: list[str], note: str = "no torque was sent") -> SessionError:
    """A refused start, in one line: every problem, each naming its motor or joint."""
    return SessionError(f"refusing to start ({note}): " + "; ".join(problems))
