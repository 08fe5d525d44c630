"""The real-time runtime: rig files, the bus schedule, the rate check, sessions on simulated
motors (lock-step and in real time over python-can's virtual bus) and every fault's stop."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from aanexo import _core
from aanexo.cli import main
from aanexo.runtime import stability
from aanexo.runtime.faults import Fault
from aanexo.runtime.lockstep import lockstep
from aanexo.runtime.log import read_log
from aanexo.runtime.prepare import prepare
from aanexo.runtime.rig import Rig, RigError
from aanexo.runtime.session import Session
from aanexo.scenario import Scenario, ScenarioError

RIG = """
[bus]
interface = "virtual"
channel = "unused"
bitrate = 1000000

[[motors]]
joint = 1
can_id = 1
model = "rmd-x8-v2"

[[motors]]
joint = 2
can_id = 2
model = "rmd-x8-v2"
direction = -1
zero_deg = -30.0

[[motors]]
joint = 3
can_id = 3
model = "rmd-x8-v2"

[[motors]]
joint = 4
can_id = 4
model = "rmd-x8-v2"
zero_deg = 12.5

[safety]
watchdog_ms = 100  # the simulated motors share this process's GIL: allow for its stalls
comm_loss_ms = 200
"""
THETA = 2.0  # the boundary layer the runtime needs at 250 Hz (docs/runtime.md)


def rig(extra: str = "") -> Rig:
    return Rig.from_text(RIG + extra, source="rig.toml")


def scenario(name: str = "paper-smc", **over) -> Scenario:
    return Scenario.load(name).with_overrides({"controller.theta": THETA, **over})


# --- rig files ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, where",
    [
        ("[bus\n", "invalid TOML"),
        (RIG + "\n[extra]\n", "unknown table [extra]"),
        (
            RIG.replace('model = "rmd-x8-v2"\n', 'model = "rmd-x8-v2"\ncolour = 1\n', 1),
            "motors[0]: unknown key 'colour'",
        ),
        (RIG.replace("can_id = 2", "can_id = 1"), "motors[1].can_id: duplicate CAN id 1"),
        (
            RIG.replace('joint = 4\ncan_id = 4\nmodel = "rmd-x8-v2"', "joint = 4\ncan_id = 4"),
            "motors[3]: missing kt",
        ),
        (RIG.replace('model = "rmd-x8-v2"', 'model = "rmd-x9"', 1), "motors[0].model"),
        (RIG.replace("direction = -1", "direction = 2"), "motors[1].direction"),
        (RIG.replace("can_id = 3", "can_id = 40"), "motors[2].can_id: expected 1..32"),
        (RIG.replace("bitrate = 1000000", 'bitrate = "fast"'), "bus.bitrate: expected"),
        (RIG.replace("watchdog_ms = 100", "watchdog_ms = -1"), "safety.watchdog_ms: must be > 0"),
        (RIG.replace("joint = 2", "joint = 1"), "motors[1].joint: joint 1 already"),
    ],
)
def test_bad_rig_files_name_the_field(text, where):
    with pytest.raises(RigError, match="^rig.toml: ") as e:
        Rig.from_text(text, source="rig.toml")
    assert where in str(e.value) and "\n" not in str(e.value)


def test_the_rig_states_its_amplifier_rails_and_noise_floor():
    r = rig("[emg]\nrails = [-2.5, 2.5]\nnoise_floor = 0.01\n")
    assert r.emg == {"rails": [-2.5, 2.5], "noise_floor": 0.01}
    p = prepare(scenario("paper-aan-s2"), r)
    assert p.scenario.raw["emg"]["rails"] == [-2.5, 2.5]
    assert p.scenario.raw["emg"]["noise_floor"] == 0.01
    with pytest.raises(RigError, match="emg.rails: expected"):
        rig("[emg]\nrails = [3, 1]\n")
    with pytest.raises(RigError, match=r"\[emg\]: expected"):
        rig("[emg]\ngain = 3\n")


def test_the_motor_table_sets_kt_and_a_rig_may_give_its_own():
    r = rig()
    assert r.motors[0].kt == 2.09 and r.motors[0].rated_torque == 9.0
    own = Rig.from_text(RIG.replace('model = "rmd-x8-v2"', "kt = 2.6\nrated_torque = 13.0", 1))
    assert own.motors[0].kt == 2.6
    with pytest.raises(RigError, match="no motor for joint"):
        Rig.from_text(RIG.split("[[motors]]\njoint = 4")[0]).check_model(4)
    assert Rig.load("paper-x8").buses[0].interface == "socketcan"


def test_bad_rig_on_the_command_line_is_exit_2_in_one_line(tmp_path, capsys):
    p = tmp_path / "rig.toml"
    p.write_text(RIG.replace("can_id = 2", "can_id = 1"))
    assert main(["run", "paper-smc", "--rig", str(p), "--motors", "sim"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(p) in err[0] and "motors[1].can_id" in err[0]
    q = tmp_path / "joint9.toml"
    q.write_text(RIG.replace("joint = 4", "joint = 9"))
    assert main(["run", "paper-smc", "--rig", str(q), "--motors", "sim"]) == 2
    assert "joints 1..4, got 9" in capsys.readouterr().err


def test_a_schedule_over_80_percent_is_refused_with_the_numbers():
    with pytest.raises(RigError, match=r"94 % of 1000 kbit/s .*the limit is 80 %"):
        prepare(scenario(), rig("[runtime]\nfine_every = 2\n"), rate=500)
    with pytest.raises(RigError, match=r"1000 Hz"):
        prepare(scenario(), rig(), rate=1000)
    # Two buses carry 500 Hz.
    two = RIG.replace("[bus]", "[[buses]]").replace(
        "bitrate = 1000000\n",
        'bitrate = 1000000\n\n[[buses]]\ninterface = "virtual"\nchannel = "other"\n',
        1,
    )
    two = two.replace("can_id = 3\n", "can_id = 3\nbus = 2\n").replace(
        "can_id = 4\n", "can_id = 4\nbus = 2\n"
    )
    p = prepare(scenario(), Rig.from_text(two), rate=500)
    assert [load[0] for load in p.loads] == [2, 2] and max(x[4] for x in p.loads) < 0.8


# --- the rate check ---------------------------------------------------------------------


def test_the_rate_check_flags_the_paper_gains_at_250_hz():
    p = prepare(Scenario.load("paper-smc"), rig())
    assert any(w.startswith("joint 4:") and "unstable" in w for w in p.warnings)
    assert not prepare(scenario(), rig()).warnings
    # The theta it proposes does give the damping it promises.
    k, m, dt = 4.6, 0.03, 1 / 250
    theta = stability.theta_for(k, m, 15.0, dt, 25.0)
    radius, zeta = stability.damping(k / (theta * m), 15.0, dt, 25.0)
    assert radius < 1 and zeta == pytest.approx(stability.TARGET_DAMPING, abs=1e-3)
    radius, _ = stability.damping(k / (0.5 * theta * m), 15.0, dt, 25.0)
    assert stability.damping(k / (0.5 * theta * m), 15.0, dt, 25.0)[1] < zeta


# --- lock-step: the whole scenario, with the bus's quantisation, rate and delay ------------


@pytest.mark.parametrize("name", ["paper-smc", "paper-aan-s2"])
def test_paper_scenarios_on_simulated_motors_stay_within_the_paper_bounds(name):
    p = prepare(scenario(name), rig())
    log = lockstep(p)
    run = log["state"] <= 1
    assert run.sum() >= int(90 * 250)
    for j in range(1, 5):
        e = (log[f"q{j}"] - log[f"q_d{j}"])[run]
        assert np.abs(e).max() < 5e-2, f"joint {j}: {np.abs(e).max()}"
        assert np.abs(log[f"tau{j}"][run]).max() < 5.0
    # The current sent is the torque through Kt, in 0.01 A steps.
    cur = log["current4"][run]
    assert np.allclose(cur * 100, np.round(cur * 100), atol=1e-9)
    assert np.abs(cur * 2.09 - log["tau4"][run]).max() <= 0.5 * 0.01 * 2.09 + 1e-12
    assert log["state"][-1] == 3 and log["cause"][-1] == 1  # off, end of the trajectory
    if name == "paper-aan-s2":
        assert log["lambda"][run].min() < 5 and (log["assist"][run] == 0).mean() > 0.8


def test_the_paper_gains_chatter_at_the_runtime_rate_and_the_slew_limit_holds_them():
    log = lockstep(prepare(Scenario.load("paper-smc"), rig(), duration=20.0))
    run = log["state"] <= 1
    steps = np.abs(np.diff(log["tau4"][run]))
    # 9 N*m in 50 ms: 0.72 N*m a tick at 250 Hz, however hard the law chatters; the row says
    # when the limit held the elbow back (bit 3).
    slew = 9.0 / 0.05 / 250
    assert steps.max() <= slew + 1e-9 and steps.max() > 0.7 * slew
    held = (log["slew"][run].astype(int) & 8) != 0
    assert held.mean() > 0.2
    smooth = lockstep(prepare(scenario(), rig(), duration=20.0))
    ok = smooth["state"] <= 1
    steps_ok = np.abs(np.diff(smooth["tau4"][ok]))
    assert steps_ok.max() < 0.3
    assert ((smooth["slew"][ok].astype(int) & 8) != 0)[250:].mean() < 0.01


def test_the_lead_in_joins_from_the_measured_pose():
    q0 = [0.05, -0.05, 0.02, 0.4]
    log = lockstep(prepare(scenario(), rig(), duration=10.0), q0=q0)
    assert log["q_d4"][0] == pytest.approx(0.4) and log["q4"][0] == pytest.approx(0.4)
    dq = np.abs(np.diff(log["q_d4"]))
    assert dq.max() <= 0.24 / 250 + 1e-9  # within v_max, no jump at enable
    lead = 0.4 / 0.24 + 0.24
    k = int(math.ceil(lead * 250)) + 1
    assert abs(log["q_d4"][k]) < 1e-3 and log["state"][k] == 1


# --- real time, over python-can's virtual bus ------------------------------------------------


def session(tmp_path, name="paper-smc", duration=2.0, faults=(), emg=None, **over):
    p = prepare(scenario(name, **over), rig(), duration=duration)
    s = Session(p, motors="sim", emg=emg, log=tmp_path / "s.mcap", faults=list(faults), status=None)
    summary = s.run()
    return summary, read_log(tmp_path / "s.mcap"), s


def ticks(log):
    rows = log["topics"]["/tick"]
    return {k: np.array([r[k] if r[k] is not None else np.nan for r in rows]) for k in rows[0]}


def test_a_real_time_session_logs_every_tick_and_every_sample(tmp_path):
    summary, log, s = session(tmp_path, "paper-aan-s2", duration=3.0)
    assert log["complete"] and summary.exit_status == 0
    t = ticks(log)
    assert np.array_equal(t["tick"], np.arange(len(t["tick"])))  # every tick, in order
    assert len(t["tick"]) == summary.ticks
    emg = log["topics"]["/emg"]
    n = sum(len(m["samples"]) for m in emg)
    # Every sample the source handed over up to the last tick, once, in order.
    assert n == s.emg.pos == int(np.floor(t["t"][-1] * 2000 + 1e-9)) + 1
    times = np.concatenate([m["times"] for m in emg])
    assert np.allclose(np.diff(times), 1 / 2000)
    assert set(log["attachments"]) == {"scenario.toml", "rig.toml", "model.toml"}
    assert Scenario.from_text(log["attachments"]["scenario.toml"]).raw["controller"]["theta"] == 2
    assert log["metadata"]["session"]["rate_hz"] == "250"
    run = t["state"] <= 1
    assert np.abs((t["q4"] - t["q_d4"])[run]).max() < 5e-2
    kinds = [e["kind"] for e in log["topics"]["/events"]]
    assert kinds[0] == "start" and kinds[-1] == "summary"


@pytest.mark.parametrize(
    "fault, cause, within",
    [
        ("silent:3@1.0", 10, 0.100 + 0.004 + 1e-9),
        ("error:2@1.0:0x1000", 11, 16 * 0.004 + 0.004 + 1e-9),  # each motor read every 16 ticks
    ],
)
def test_each_fault_cuts_torque_at_once(tmp_path, fault, cause, within):
    summary, log, s = session(tmp_path, faults=[Fault.parse(fault)], duration=3.0)
    t = ticks(log)
    assert summary.exit_status == 4 and summary.category == 0
    off = np.flatnonzero(t["state"] == 3)[0]
    assert t["cause"][off] == cause
    assert 1.0 <= t["t"][off] <= 1.0 + within + 0.004, t["t"][off]
    assert t["tau4"][off] == 0 and t["current4"][off] == 0
    # The motors got 0x80; a silent one's comm-loss protection turns it off within 200 ms.
    s.sim.advance(s.sim.time + 0.21)
    motors_off = [s.sim.motor_on(m) for m in range(4)]
    assert not any(on for on, _ in motors_off)
    silent = [fault.startswith("silent:3") and m == 2 for m in range(4)]
    assert [tripped for _, tripped in motors_off] == silent


def test_a_control_law_that_returns_nan_is_a_controlled_stop(tmp_path):
    """The control law's torque not a number (``nan@T``): its torque can no longer be used, but
    the stop's own law can; the arm is lowered to rest and let go there (category 1), never
    dropped."""
    summary, log, s = session(tmp_path, faults=[Fault.parse("nan@1.0")], duration=3.0)
    t = ticks(log)
    assert summary.exit_status == 3 and summary.category == 1, summary.cause
    stop = np.flatnonzero(t["state"] == 2)[0]
    assert t["cause"][stop] == 27 and 1.0 <= t["t"][stop] <= 1.0 + 0.008
    assert np.isfinite(t["tau4"]).all()
    ramp = np.flatnonzero(t["stop_phase"] == 2)[0]
    assert abs(t["q4"][ramp]) < np.radians(2.5)
    assert not any(s.sim.motor_on(m)[0] for m in range(4))


def test_an_exception_in_the_loop_is_category0(tmp_path):
    summary, log, s = session(tmp_path, faults=[Fault.parse("exception@0.5")])
    assert summary.exit_status == 4 and "InjectedFault" in summary.exception
    assert any(e["kind"] == "exception" for e in log["topics"]["/events"])
    assert not any(s.sim.motor_on(m)[0] for m in range(4))
    assert log["complete"]


def test_a_trajectory_past_the_soft_limits_is_refused_before_any_torque(tmp_path):
    # (The supervisor's soft-limit stop itself: hw::supervisor's category-1 tests.)
    over = {"trajectory.waypoints_deg": [[0, 0, 0, 0], [0, 0, 0, 150]]}
    with pytest.raises(ScenarioError, match="joint 4 goes to 149.9 deg, outside its soft limits"):
        prepare(scenario(**over), rig(), duration=12.0)


def test_the_codec_from_python_matches_the_manual():
    assert _core.rmd_request(1, 0xA1, 100) == (0x141, bytes([0xA1, 0, 0, 0, 0x64, 0, 0, 0]))
    assert _core.rmd_request(2, 0xB3, 50) == (0x142, bytes([0xB3, 0, 0, 0, 0x32, 0, 0, 0]))
    reply = bytes([0xA1, 0x32, 0x64, 0x00, 0xF4, 0x01, 0x2D, 0x00])
    assert _core.rmd_decode(0x241, reply) == ("v3", 1, "feedback", (50, 1.0, 500.0, 45.0))
    status = bytes([0x9A, 0x32, 0x00, 0x01, 0xE5, 0x01, 0x04, 0x00])
    kind, mid, what, (temp, released, volts, errors) = _core.rmd_decode(0x241, status)
    assert (temp, released, errors) == (50, True, 4) and volts == pytest.approx(48.5)
    assert _core.rmd_error_names(errors) == ["low voltage"]
    assert _core.rmd_decode(0x141, status)[0] == "old"
    with pytest.raises(ValueError, match="can_id"):
        _core.rmd_request(33, 0x9A)


def test_motors_scan_lists_who_answers(tmp_path, capsys):
    from aanexo.assemble import build
    from aanexo.runtime.bus import MotorServer, open_bus
    from aanexo.runtime.rig import Bus

    channel = f"scan-{tmp_path.name}"
    r = rig()
    b = build(scenario())
    motors = [m.as_config() for m in r.motors[:3]]  # joint 4's motor is missing
    sim = _core.SimMotors(
        b.plant,
        b.disturbances,
        motors + [{**motors[0], "joint": 3, "can_id": 9}],
        [0.0, 0.0, 0.0, 0.1],
    )
    server = MotorServer(sim, 4, [open_bus(Bus("virtual", channel))], None).start()
    try:
        path = tmp_path / "rig.toml"
        path.write_text(RIG.replace('channel = "unused"', f'channel = "{channel}"'))
        status = main(["motors", "scan", str(path)])
    finally:
        server.stop()
    out, err = capsys.readouterr()
    rows = [line.split() for line in out.splitlines()[1:]]
    assert [row[1] for row in rows] == ["1", "2", "3", "9"]
    assert rows[0][2:4] == ["V3", "X8-sim"] and rows[0][4] == "48.0"
    assert float(rows[1][5]) == pytest.approx(-30.0)  # joint 2 at 0: its zero_deg
    assert "(not in the rig)" in out.splitlines()[-1]
    assert status == 2 and "joint 4: no answer from CAN id 4" in err


def test_session_report_export_and_replay_from_the_log_alone(tmp_path, capsys):
    summary, log, s = session(tmp_path, "paper-aan-s2", duration=3.0)
    path = str(tmp_path / "s.mcap")
    assert main(["session", "report", path, "--out", str(tmp_path / "rep")]) == 0
    rep = tmp_path / "rep"
    text = (rep / "report.md").read_text()
    figs = sorted(p.name for p in (rep / "figures").iterdir())
    for name in (
        "paper-aan-s2_errors.png",
        "paper-aan-s2_torques.png",
        "paper-aan-s2_aan.png",
        "paper-aan-s2_effort.png",
        "timing.png",
        "quality_and_state.png",
    ):
        assert name in figs and (rep / "figures" / name).stat().st_size > 10_000
        assert f"figures/{name}" in text
    m = json.loads((rep / "metrics.json").read_text())["session"]
    t = ticks(log)
    run = t["state"] <= 1
    for j in range(4):
        e = (t[f"q{j + 1}"] - t[f"q_d{j + 1}"])[run]
        assert m["metrics"]["error_max"][j] == e.max() and m["metrics"]["error_min"][j] == e.min()
        assert m["metrics"]["torque_max"][j] == t[f"tau{j + 1}"][run].max()
    assert m["metrics"]["lambda_mean"] == pytest.approx(t["lambda"][run].mean(), abs=1e-12)
    assert m["timing"]["ticks"] == summary.ticks and m["timing"]["misses"] == summary.misses
    assert set(m["metrics"]) >= {"chattering_index", "in_band_fraction", "full_assistance_fraction"}
    assert main(["session", "export", path, "--csv", str(tmp_path / "csv")]) == 0
    rows = np.loadtxt(tmp_path / "csv" / "ticks.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "csv" / "ticks.csv").read_text().splitlines()[0].split(",")
    tick = rows[:, header.index("tick")]
    assert rows.shape[0] == summary.ticks and np.array_equal(tick, t["tick"])
    samples = np.loadtxt(tmp_path / "csv" / "emg.csv", delimiter=",", skiprows=1)
    assert len(samples) == sum(len(msg["samples"]) for msg in log["topics"]["/emg"])
    import pyarrow.parquet as pq

    assert main(["session", "export", path, "--parquet", str(tmp_path / "pq")]) == 0
    tk = pq.read_table(tmp_path / "pq" / "ticks.parquet")
    assert set(tk.column_names) == set(t) and np.array_equal(tk["tick"].to_numpy(), t["tick"])
    assert np.array_equal(pq.read_table(tmp_path / "pq" / "emg.parquet")["sample"], samples[:, 2])
    events = pq.read_table(tmp_path / "pq" / "events.parquet").to_pylist()
    assert [e["kind"] for e in events] == [e["kind"] for e in log["topics"]["/events"]]
    capsys.readouterr()
    assert main(["session", "replay", path, "--json", str(tmp_path / "r.json")]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["ticks"] > 0.9 * run.sum() and max(r["max_abs_rad"]) < 0.05
    assert "joint 4: simulation vs session" in capsys.readouterr().out
    assert main(["session", "report", str(tmp_path / "none.mcap"), "--out", "x"]) == 2


def test_the_live_view_serves_the_session_to_foxglove(tmp_path):
    import threading

    from aanexo.runtime.live import watch

    p = prepare(scenario("paper-aan-s2"), rig(), duration=3.0)
    s = Session(p, motors="sim", log=None, status=None, live=0)
    result = {}
    th = threading.Thread(target=lambda: result.update(summary=s.run()))
    th.start()
    while s.live is None and th.is_alive():
        time.sleep(0.01)
    channels, got = watch(s.live.port, 5)
    th.join(timeout=30)
    assert {"/tick", "/events"} <= set(channels)
    assert all("lambda" in g and "q4" in g and "state" in g for g in got)
    ts = [g["t"] for g in got]
    assert ts == sorted(ts) and len(set(ts)) == len(ts)
    assert result["summary"].exit_status == 0 and s.live.sent >= len(got)


def test_a_live_view_that_cannot_start_is_exit_2_before_any_torque(tmp_path, capsys):
    import socket

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    p = tmp_path / "rig.toml"
    p.write_text(RIG)
    args = ["run", "paper-smc", "--rig", str(p), "--motors", "sim", "--duration", "1"]
    args += ["--set", "controller.theta=2.0"]
    try:
        assert main([*args, "--log", str(tmp_path / "s.mcap"), "--live", str(port)]) == 2
    finally:
        taken.close()
    err = capsys.readouterr().err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert f"127.0.0.1:{port}" in last and "no torque was sent" in last


def test_the_runtime_takes_its_arrays_as_numpy():
    """The lock-step run takes the sEMG as a ``(samples, channels)`` array, as the simulation
    does; the start pose and the lead-in's limits go in as arrays (or any sequence), checked."""
    p = prepare(scenario("paper-aan-s2"), rig(), duration=2.0)
    b, rt = p.built, p.runtime
    motors = [m.as_config() for m in sorted(p.rig.motors, key=lambda m: m.joint)]
    sim = _core.SimMotors(b.plant, b.disturbances, motors, np.zeros(4))
    with pytest.raises(ValueError, match=r"emg: expected shape \(samples, 1\)"):
        _core.lockstep_run(rt, sim, np.zeros((10, 3)), b.emg_fs, 3e-4, 10)
    with pytest.raises(TypeError):
        _core.lockstep_run(rt, sim, np.ravel(b.emg).tolist(), b.emg_fs, 3e-4, 10)  # a list
    with pytest.raises(ValueError, match=r"v_max: expected shape \(4,\), got \(3,\)"):
        rt.start(np.zeros(4), np.full(3, 0.24), np.ones(4), 2.0)
    assert rt.start(np.zeros(4), np.full(4, 0.24), [1.0] * 4, 2.0) >= 0.0
    rows = _core.lockstep_run(rt, sim, b.emg, b.emg_fs, 3e-4, 50)
    assert rows.shape == (50, rt.width)
