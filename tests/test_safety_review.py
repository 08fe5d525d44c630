"""Safety review (branch ``safety-review``): the controlled stop attacked through the Python
session's own paths (the bundled scenario and rig, ``--fault arm:KG`` and ``push:J:NM@T+S``).
A failing test here is a finding; see ``crates/aanexo-core/src/hw/review_cases.rs`` for the
lock-step cases in Rust."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aanexo import _core
from aanexo.runtime.faults import Fault
from aanexo.runtime.lockstep import lockstep
from aanexo.runtime.prepare import prepare
from aanexo.runtime.rig import Rig
from aanexo.runtime.subject import Subject
from aanexo.scenario import Scenario

RIG = Path(__file__).resolve().parents[1] / "python/aanexo/data/rigs/paper-x8.toml"


CATEGORY = {c["code"]: c["category"] for c in _core.safety_rules()["causes"].values()}


def _lockstep(
    name: str,
    faults: list[str],
    duration: float = 6.5,
    overrides: dict | None = None,
    subject: Subject | None = None,
    q0=None,
) -> dict[str, np.ndarray]:
    sc = Scenario.load(name).with_overrides({"controller.theta": 2.0, **(overrides or {})})
    prep = prepare(sc, Rig.load(RIG), duration=duration, subject=subject)
    return lockstep(prep, q0=q0, faults=[Fault.parse(f) for f in faults])


@pytest.mark.parametrize(
    "scenario, kg, push",
    [
        ("paper-smc", 2.0, "push:4:-4@8.50+1.0"),
        ("paper-smc", 1.5, "push:4:-4@11.68+0.6"),
        ("paper-aan-s2", 2.0, "push:4:-4@8.50+1.0"),
    ],
)
def test_a_heavy_arm_pushed_down_near_rest_is_not_thrown_up_when_let_go(scenario, kg, push):
    """Finding (throw). The paper's session (theta 2, the session's end at 6.5 s a controlled
    stop), the arm ``kg`` heavier at the wrist (``--fault arm:KG``); as the stop brings the
    forearm near rest (6-20 deg) a person presses it down 4 N*m and lets go. The push is learned
    as load (the offset of the load's fit) rather than yielded to; let go at 4 deg, the forearm
    is thrown up to 36 deg at 46 deg/s (the same in a real ``aanexo run ... --fault arm:2 --fault
    push:4:-4@8.50+1.0 --duration 6.5``: "yields to a push" 0.15 s after the push ended, "the
    push is over: lowering from where it is (36 deg)")."""
    c = _lockstep(scenario, [f"arm:{kg}", push])
    at, _, length = push.partition("@")[2].partition("+")
    end = float(at) + float(length)
    t, q4, qd4 = c["t"], np.rad2deg(c["q4"]), np.rad2deg(c["qd4"])
    k0 = int(np.argmax(t >= end))
    # Above where it was let go, or above the rest pose (0) when it was pushed below it.
    rise = q4[k0:].max() - max(q4[k0], 0.0)
    fastest = np.abs(qd4[t > end + 0.25]).max()
    assert c["state"][-1] == 3 and c["cause"][-1] in (1, 26)
    assert rise < 5.0 and fastest < 30.0, (
        f"let go at {q4[k0]:.1f} deg, thrown up {rise:.1f} deg, at up to {fastest:.0f} deg/s"
    )


@pytest.mark.parametrize("push", ["push:4:5@8.0+3.0", "push:4:3@8.5+2.0", "push:4:-3@8.0+3.0"])
def test_a_forearm_held_up_or_down_for_seconds_during_the_stop_is_not_dropped_at_the_let_go(push):
    """Finding (drop; H61). The paper's session with the forearm 1 kg heavier at the wrist, its
    end at 6 s a controlled stop; a person holds the forearm up 5 N*m for 3 s (or 3 N*m for 4 s),
    or presses it down, and lets go. A push longer than 1.2 s used to be learned as the arm's
    load whichever way: held up, the support learned to press the forearm down, and at the
    let-go it fell at 124 deg/s. A lift is now never learned; a press is unlearned at its
    let-go."""
    c = _lockstep("paper-smc", ["arm:1.0", push], duration=6.0)
    at, _, length = push.partition("@")[2].partition("+")
    end = float(at) + float(length)
    t, q4, qd4 = c["t"], np.rad2deg(c["q4"]), np.rad2deg(c["qd4"])
    lift = float(push.split(":")[2].split("@")[0]) > 0
    # A lifted forearm let go must not fall at all (from the let-go itself); a pressed one is
    # judged as the random attacks are (a quarter second to brake after the push).
    after = t > end + (0.0 if lift else 0.25)
    assert c["state"][-1] == 3 and CATEGORY[int(c["cause"][-1])] == 1
    if not lift and not after.any():
        # Pressed down to rest, the stop ended there under the press: let go at rest.
        assert abs(q4[-1]) < 5.0, f"{push}: the motors let go at {q4[-1]:.1f} deg"
        return
    fastest = np.abs(qd4[after]).max()
    assert fastest < 30.0, (
        f"{push}: after the let-go at up to {fastest:.0f} deg/s (lowest {q4[after].min():.1f} deg)"
    )


@pytest.mark.parametrize(
    "scenario", ["shoulder-elbow-s2", "shoulder-elbow-s3", "shoulder-elbow-s4"]
)
def test_a_shoulder_pushed_up_during_the_stop_is_not_thrown_on_after_the_push(scenario):
    """Finding (throw). The multi-joint scenario (the plant 20 % lighter than the model, the
    person's own sEMG-driven torque), its end at 14 s a controlled stop with the shoulder near
    rest (4 deg); 0.5 s later a person lifts the shoulder (joint 3) 4 N*m for 0.8 s and lets go
    at 33 deg. The joint goes on yielding after the push (the support's error at a pose the load
    never saw keeps the person's torque above the 8 % that ends a yield, until 1.2 s after it
    began), the reference follows it and never pulls back, the stop law gives 6.4 N*m: the
    shoulder is thrown on to 55 deg at 53 deg/s, 0.3-0.6 s after the push ended."""
    c = _lockstep(scenario, ["push:3:4@14.50+0.8"], duration=14.0)
    t, q3, qd3 = c["t"], np.rad2deg(c["q3"]), np.rad2deg(c["qd3"])
    k0 = int(np.argmax(t >= 15.3))
    rise = q3[k0:].max() - q3[k0]
    fastest = np.abs(qd3[t > 15.3 + 0.25]).max()
    assert c["state"][-1] == 3 and c["cause"][-1] == 1
    assert rise < 5.0 and fastest < 30.0, (
        f"let go at {q3[k0]:.1f} deg, thrown on {rise:.1f} deg, at up to {fastest:.0f} deg/s"
    )


@pytest.mark.parametrize(
    "push", ["push:4:5@8.3+0.6", "push:4:4.5@9.7+1.0", "push:4:5@11.8+0.6", "push:4:-5@9.0+0.6"]
)
def test_with_the_example_subject_a_persons_push_is_no_reversed_motor(push):
    """Finding (false cut). The paper's session within the bundled example subject's range
    (``--subject example``: the elbow 0-110 deg, 60 deg/s, 5 N*m; the flexion 10 -> 100 deg),
    a person pushing the forearm 4.5-5 N*m, up or down, for 0.6-1 s: the observer reads a little
    more than the 5 N*m limit against the motor six ticks in a row, "the arm pushes back with
    more than its motor can give (the torque acts the wrong way)": category 0 with the forearm
    at 52-100 deg. Over a scan of such pushes from 2 to 12 s (with and without arm:0.3), 39 of
    120 are cut so."""
    c = _lockstep(
        "paper-smc",
        [push],
        duration=30.0,
        overrides={"trajectory.waypoints_deg": [[0, 0, 0, 10], [0, 0, 0, 100], [0, 0, 0, 10]]},
        subject=Subject.load("example"),
        q0=[0.0, 0.0, 0.0, np.deg2rad(10.0)],
    )
    cause = int(c["cause"][-1])
    off = int(np.argmax(c["state"] == 3))
    assert CATEGORY[cause] == 1, (
        f"cause {cause} (category 0) at {c['t'][off]:.2f} s, the forearm at "
        f"{np.rad2deg(c['q4'][off]):.0f} deg"
    )
