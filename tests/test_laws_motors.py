"""Every built-in law on the simulated motors, under the same supervisor (issue 24, item 4): the
runtime's tick in lock-step on the paper's elbow (subject 2's synthetic sEMG), each law from the
engine's own table, ending in the supervisor's controlled stop; and one short real-time session
of a baseline law through ``aanexo run --motors sim``.

At 250 Hz with one tick of delay some of the laws' 1 kHz defaults ring (docs/runtime.md §7):
the sliding modes need θ = 2 (the rate check refuses 0.5), and every law whose feedback is
``pd-gravity``'s PD needs the elbow's damping at 2 N·m·s/rad (the default 4 rings: the rate
check warns, and the supervisor stops the elbow at its soft limit within a second). The table
below is what each law needs there; a law missing from it runs with its defaults."""

from __future__ import annotations

import numpy as np
import pytest

from aanexo import laws
from aanexo.cli import main
from aanexo.runtime.exits import CAUSE_NAMES, PHASES, STATES
from aanexo.runtime.lockstep import lockstep
from aanexo.runtime.log import read_log
from aanexo.runtime.prepare import prepare
from aanexo.runtime.rig import Rig
from aanexo.scenario import Scenario

ELBOW_KD = [4.0, 4.0, 4.0, 2.0]  # N·m·s/rad: the elbow's PD damped at 250 Hz (0.25)
#: What each law needs on the motors at 250 Hz (docs/controllers.md §5).
ON_THE_MOTORS: dict[str, dict] = {
    "aan-fuzzy-smc": {"controller.theta": 2.0},
    "smc": {"controller.theta": 2.0},
    "pd-gravity": {"controller.kd": ELBOW_KD},
    "emg-proportional": {"controller.kd": ELBOW_KD},
    "banala-2009": {"controller.wall_damping": ELBOW_KD},
}
#: The laws that take the person's sEMG effort (the others never read it).
NEEDS_EMG = {"aan-fuzzy-smc", "emg-proportional"}
# Past the 10 s sEMG calibration, into the elbow's return (banala-2009 meets the elbow's soft
# limit at 17 s, near the bottom of the first return: docs/controllers.md §5).
SECONDS = 12.0
RATE = 250.0


def rig() -> Rig:
    return Rig.load("paper-x8")


def prepared(law: str, scenario: str = "paper-aan-s2", duration: float = SECONDS, **over):
    sc = Scenario.load(scenario).with_overrides(
        {"controller.law": law, **ON_THE_MOTORS.get(law, {}), **over}
    )
    return prepare(sc, rig(), duration=duration)


def check_the_stop(p, log) -> int:
    """The session ended in the supervisor's controlled stop (category 1, never a cut): the
    limb lowered to the rest pose, the torque ramped out there, the motors off; the torque
    within every joint's limit and slew limit all the way."""
    code, _, category, text = p.runtime.cause
    assert category == 1, f"{p.law}: {text}"
    state, phase = log["state"], log["stop_phase"]
    assert state[-1] == STATES["off"] and (state == STATES["stopping"]).any()
    ramp = np.flatnonzero(phase == PHASES["ramp"])
    assert len(ramp), f"{p.law}: the stop never reached its ramp at rest"
    rest = np.array(p.runtime.rest_pose)
    q_ramp = np.array([log[f"q{j}"][ramp[0]] for j in range(1, 5)])
    assert np.abs(q_ramp - rest).max() < np.radians(2.0) + 1e-9
    assert all(log[f"tau{j}"][-1] == 0 for j in range(1, 5))
    slew = 9.0 / 0.05 / RATE  # the X8's 9 N·m in 50 ms, a tick
    for j, limit in enumerate(p.runtime.torque_limits, start=1):
        tau = log[f"tau{j}"]
        assert np.isfinite(tau).all() and np.abs(tau).max() <= limit + 1e-9
        assert np.abs(np.diff(tau)).max() <= slew + 1e-9
    return code


@pytest.mark.parametrize("law", list(laws.BUILT_IN))
def test_every_built_in_law_runs_on_the_simulated_motors_and_stops_under_the_supervisor(law):
    p = prepared(law)
    assert p.rate == RATE and p.unstable is None, p.unstable
    # With its settings no law's loop rings; a law the rate check cannot analyse says so.
    analysed = laws.BUILT_IN[law]["analysis"] != ""
    assert all("cannot analyse" in w for w in p.warnings), p.warnings
    assert len(p.warnings) == (0 if analysed else 1), p.warnings
    log = lockstep(p)
    code = check_the_stop(p, log)
    run = log["state"] <= STATES["run"]
    e = np.abs(np.column_stack([log[f"q{j}"] - log[f"q_d{j}"] for j in range(1, 5)]))
    tau = np.abs(np.column_stack([log[f"tau{j}"] for j in range(1, 5)]))
    assert tau[run].max() < 5.0  # the paper's torque range, while the law drives
    if law == "emg-proportional":
        # Lenzi's law has no position feedback once the effort is trusted (docs/controllers.md):
        # with no person doing the task the elbow falls after the calibration, and the
        # supervisor catches it — the following bound, then the stop lowers the arm.
        calib = float(p.scenario.raw["emg"]["calibration_s"])
        t_stop = log["t"][np.flatnonzero(log["state"] == STATES["stopping"])[0]]
        assert CAUSE_NAMES[code] in ("sagging", "following_error")
        assert calib < t_stop < calib + 1.0
        early = run & (log["t"] < calib)
        assert e[early].max() < 0.05  # on the PD fallback while calibrating
        assert e[run].max() <= p.rig.safety["max_following_error_deg"] * np.pi / 180 + 0.01
        return
    assert CAUSE_NAMES[code] == "end_of_trajectory"
    assert run.sum() >= int(SECONDS * RATE)
    rms = np.sqrt((e[run] ** 2).mean(axis=0))
    if law == "banala-2009":  # free inside its tunnel, held at the wall past it
        width = float(p.scenario.raw["controller"]["tunnel_width"])
        assert e[run].max() < width + 0.05 and rms.max() < 1.2 * width, (e[run].max(), rms)
    else:  # within the paper's ±0.05 rad (pehlivan-2016 by design near 80 % of its 0.05 bound)
        assert e[run].max() < 0.05 and rms.max() < 0.04, (e[run].max(), rms)


def test_the_laws_that_need_the_semg_and_those_that_do_not():
    """aan-fuzzy-smc and emg-proportional read the effort; the others never do. Without sEMG
    (paper-smc) emg-proportional falls back to pd-gravity on every joint, tick for tick, and
    runs to the end; the laws that ignore the effort give the same torque whatever the
    subject."""
    pd = lockstep(prepared("pd-gravity", "paper-smc"))
    emg = lockstep(prepared("emg-proportional", "paper-smc"))
    for j in range(1, 5):
        assert np.array_equal(pd[f"tau{j}"], emg[f"tau{j}"])
    assert CAUSE_NAMES[int(emg["cause"][-1])] == "end_of_trajectory"
    for law in laws.BUILT_IN:
        s1 = lockstep(prepared(law, "paper-aan-s1", duration=11.0))
        s4 = lockstep(prepared(law, "paper-aan-s4", duration=11.0))
        same = len(s1["t"]) == len(s4["t"]) and np.array_equal(s1["tau4"], s4["tau4"])
        assert same == (law not in NEEDS_EMG), law


@pytest.mark.parametrize(
    "law, key",
    [("pd-gravity", "controller.kd"), ("banala-2009", "controller.wall_damping")],
)
def test_the_pd_laws_defaults_ring_at_250_hz_and_the_supervisor_stops_them(law, key):
    """Why the table: the 1 kHz default damping 4 N·m·s/rad on the elbow rings at 250 Hz (the
    rate check warns for pd-gravity, and cannot analyse banala-2009), and within a couple of
    seconds the supervisor's soft limit stops the elbow; a controlled stop, not a cut."""
    p = prepared(law, **{key: 4.0})
    if law == "pd-gravity":
        assert any("joint 4" in w and "rings" in w for w in p.warnings), p.warnings
    log = lockstep(p)
    code, joint, category, _ = p.runtime.cause
    assert (CAUSE_NAMES[code], joint, category) == ("soft_limit", 3, 1)
    t_stop = log["t"][np.flatnonzero(log["state"] == STATES["stopping"])[0]]
    assert t_stop < 2.0
    check_the_stop(p, log)


def test_a_baseline_law_in_a_real_time_session_on_simulated_motors(tmp_path, capsys):
    """``aanexo run --motors sim`` with wolbrecht-2008, two seconds in real time: exit 0 (the
    trajectory's end, every motor confirmed off), the law named in the log, every tick there."""
    path = tmp_path / "wolbrecht.mcap"
    args = ["run", "paper-aan-s2", "--rig", "paper-x8", "--motors", "sim", "--yes", "--no-rt"]
    args += ["--set", "controller.law=wolbrecht-2008", "--duration", "2", "--log", str(path)]
    # The simulated motors share this process's interpreter: allow for its stalls.
    args += ["--rig-set", "safety.watchdog_ms=100", "--rig-set", "safety.comm_loss_ms=200"]
    assert main(args) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "law wolbrecht-2008 compute" in out and "end of the trajectory (category 1)" in out
    log = read_log(path)
    assert log["complete"] and log["metadata"]["session"]["law"] == "wolbrecht-2008"
    rows = log["topics"]["/tick"]
    assert [r["tick"] for r in rows] == list(range(len(rows)))
    run = [r for r in rows if r["state"] <= STATES["run"]]
    assert len(run) >= int(2 * RATE)
    assert max(abs(r["q4"] - r["q_d4"]) for r in run) < 0.05
    assert max(abs(r[f"tau{j}"]) for r in rows for j in range(1, 5)) <= 9.0
    assert rows[-1]["state"] == STATES["off"] and CAUSE_NAMES[rows[-1]["cause"]] == (
        "end_of_trajectory"
    )
