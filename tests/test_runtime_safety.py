"""The runtime's hazards (docs/safety.md), each injected end to end on simulated motors: the
session, its log, its summary and its exit status."""

from __future__ import annotations

import numpy as np
import pytest
from test_runtime import RIG, THETA, rig, scenario, ticks

from aanexo.cli import main
from aanexo.runtime import session as session_mod
from aanexo.runtime.errors import SessionError
from aanexo.runtime.exits import CAUSE_USER, EXIT_UNCONFIRMED
from aanexo.runtime.faults import Fault
from aanexo.runtime.log import SessionLog, read_log
from aanexo.runtime.motors import SHUTDOWN_TRIES
from aanexo.runtime.prepare import prepare
from aanexo.runtime.session import Session
from aanexo.runtime.subject import Subject
from aanexo.scenario import Scenario, ScenarioError


class Hooked(Session):
    """A session whose simulated motors a test can reach into right after they start."""

    def __init__(self, *args, on_open=None, **kw):
        super().__init__(*args, **kw)
        self.on_open = on_open

    def _open(self):
        frames = super()._open()
        self.server.received = []
        if self.on_open is not None:
            self.on_open(self)
        return frames


def run(tmp_path, name="paper-smc", duration=2.0, subject=None, **kw):
    p = prepare(scenario(name), rig(), duration=duration, subject=subject)
    s = Hooked(p, motors="sim", log=tmp_path / "s.mcap", status=None, realtime=False, **kw)
    return s, s.run()


def torque_commands(s: Session) -> list[tuple[float, int, bytes]]:
    return [r for r in s.server.received if r[2][0] == 0xA1]


# --- unstable settings --------------------------------------------------------------------


def test_an_unstable_controller_is_refused_before_any_torque_naming_what_passes(capsys):
    p = prepare(Scenario.load("paper-smc"), rig())  # the paper's theta = 0.5 at 250 Hz
    with pytest.raises(ScenarioError) as e:
        Session(p, motors="sim", status=None)
    line = str(e.value)
    assert "\n" not in line and "controller.theta = 0.5" in line and "250 Hz" in line
    passing = line.split("--set controller.theta=")[1].split()[0]
    # The value it names passes; a little less does not.
    ok = prepare(scenario().with_overrides({"controller.theta": float(passing)}), rig())
    assert ok.unstable is None
    less = scenario().with_overrides({"controller.theta": 0.9 * float(passing)})
    assert prepare(less, rig()).unstable is not None
    p = str(_rig_file(capsys))
    assert main(["run", "paper-smc", "--rig", p, "--motors", "sim", "--log", "none"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller.theta" in err[0]


def _rig_file(capsys, text: str = RIG):
    import tempfile
    from pathlib import Path

    d = Path(tempfile.mkdtemp())
    (d / "rig.toml").write_text(text)
    capsys.readouterr()
    return d / "rig.toml"


# --- protective commands ------------------------------------------------------------------


@pytest.mark.parametrize("value", [None, 0])
def test_a_motor_whose_0xb3_echo_is_missing_or_wrong_refuses_the_start(tmp_path, value):
    seen = {}

    def lose_b3(s):
        seen["s"] = s
        if value is None:
            s.server.drop_reply = lambda can_id, data: can_id == 0x243 and data[0] == 0xB3
        else:  # a motor that took another timeout than the one written
            handle = s.sim.handle

            def zero(t, can_id, bus, data):
                if can_id == 0x143 and data[0] == 0xB3:
                    data = bytes([0xB3, 0, 0, 0, value, 0, 0, 0])
                return handle(t, can_id, bus, data)

            s.server.sim = Wrapped(s.sim, handle=zero)

    with pytest.raises(SessionError, match="motor 3") as e:
        run(tmp_path, on_open=lose_b3)
    assert "0xB3" in str(e.value)
    s = seen["s"]
    assert not torque_commands(s)
    assert any(r[2][0] == 0x80 for r in s.server.received)


class Wrapped:
    """A simulated motor set with some methods replaced."""

    def __init__(self, inner, **methods):
        self.inner, self.methods = inner, methods

    def __getattr__(self, name):
        return self.methods.get(name) or getattr(self.inner, name)


def test_an_unconfirmed_shutdown_is_named_in_the_summary_and_the_exit_status(tmp_path):
    def lose_80(s):
        s.server.drop_reply = lambda can_id, data: can_id == 0x242 and data[0] == 0x80

    s, summary = run(tmp_path, on_open=lose_80)
    assert summary.unconfirmed == [2] and summary.exit_status == EXIT_UNCONFIRMED
    assert "motor 2 did NOT confirm the shutdown" in "\n".join(summary.lines())
    # It was asked again and again (bounded), the others once or twice.
    shutdowns = [r for r in s.server.received if r[2][0] == 0x80]
    to_2 = [r for r in shutdowns if r[1] == 0x142]
    assert len(to_2) >= SHUTDOWN_TRIES and len(shutdowns) < 5 * len(to_2)


def test_a_stop_before_any_torque_sends_none(tmp_path):
    def stop_now(s):
        s.stop_requests.append((CAUSE_USER, -1))

    seen = {}

    def keep(s):
        seen["s"] = s
        stop_now(s)

    with pytest.raises(SessionError, match="no torque was sent"):
        run(tmp_path, on_open=keep)
    assert not torque_commands(seen["s"])


# --- the pose -----------------------------------------------------------------------------


def test_an_arm_moved_after_the_checks_refuses_the_start(tmp_path):
    """The operator takes a minute to answer; meanwhile the forearm was lifted 9 degrees."""
    seen = {}

    def keep(s):
        seen["s"] = s

    def lifted(q0) -> bool:
        seen["s"].sim.set_state([0.0, 0.0, 0.0, np.deg2rad(9.0)], [0.0] * 4)
        return True

    with pytest.raises(SessionError, match="joint 4 moved 9.0 deg"):
        run(tmp_path, on_open=keep, confirm=lifted)
    assert not torque_commands(seen["s"])


def test_an_arm_moved_a_little_starts_from_where_it_is_now(tmp_path):
    seen = {}

    def keep(s):
        seen["s"] = s

    def nudged(q0) -> bool:
        seen["s"].sim.set_state([0.0, 0.0, 0.0, np.deg2rad(2.0)], [0.0] * 4)
        return True

    s, summary = run(tmp_path, on_open=keep, confirm=nudged)
    t = ticks(read_log(tmp_path / "s.mcap"))
    assert summary.exit_status == 0
    assert np.rad2deg(t["q_d4"][0]) == pytest.approx(2.0, abs=0.02)
    assert np.abs(t["tau4"][:25]).max() < 1.0


# --- encoders ---------------------------------------------------------------------------


def test_a_frozen_fine_angle_is_category0_within_a_fraction_of_a_second(tmp_path):
    # At 4 s into paper-smc the elbow moves at 0.24 rad/s (14 deg/s).
    s, summary = run(tmp_path, duration=6.0, faults=[Fault.parse("frozen:4@4.0")])
    t = ticks(read_log(tmp_path / "s.mcap"))
    assert summary.exit_status == 4 and "0x92 and 0xA1 angles disagree" in summary.cause
    off = np.flatnonzero(t["state"] == 3)[0]
    assert t["cause"][off] == 18 and 4.0 < t["t"][off] < 4.3


# --- the person's limits --------------------------------------------------------------------


SUBJECT = """
[subject]
id = "S07"

[[joints]]
joint = 4
rom_deg = [-5, 130]
max_speed_dps = 60
max_torque_nm = 1.3
"""


def test_the_subjects_torque_cap_holds_on_the_motors_and_goes_into_the_log(tmp_path):
    subject = Subject.from_text(SUBJECT, source="s07.toml")
    s, summary = run(tmp_path, duration=3.0, subject=subject)
    log = read_log(tmp_path / "s.mcap")
    t = ticks(log)
    assert np.abs(t["tau4"]).max() <= 1.3 + 1e-9
    # What the motors were told: 1.3 N*m through Kt, rounded toward zero.
    iq = [int.from_bytes(r[2][4:6], "little", signed=True) for r in torque_commands(s)]
    assert max(abs(i) for i in iq[3::4]) * 0.01 * 2.09 <= 1.3
    assert log["metadata"]["session"]["subject_id"] == "S07"
    assert "subject.toml" in log["attachments"]


def test_a_trajectory_outside_the_persons_range_of_motion_is_refused(tmp_path, capsys):
    narrow = SUBJECT.replace("rom_deg = [-5, 130]", "rom_deg = [-5, 90]")
    (tmp_path / "s.toml").write_text(narrow)
    rig_path = _rig_file(capsys)
    args = ["run", "paper-smc", "--rig", str(rig_path), "--motors", "sim", "--log", "none"]
    args += ["--set", f"controller.theta={THETA}", "--subject", str(tmp_path / "s.toml")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "joint 4" in err[0]


# --- the session log --------------------------------------------------------------------------


class _FillsUp:
    """A file on a disk that fills after ``room`` bytes."""

    def __init__(self, path, room: int):
        self.f = open(path, "xb")  # noqa: SIM115 - closed by close()
        self.room = room

    def write(self, b) -> int:
        if self.room < len(b):
            import errno
            import os

            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.room -= len(b)
        return self.f.write(b)

    def __getattr__(self, name):
        return getattr(self.f, name)


def test_a_log_that_cannot_be_written_is_a_controlled_stop(tmp_path, monkeypatch):
    def small_disk(path, *a, **kw):
        return SessionLog(path, *a, opener=lambda p: _FillsUp(p, 200_000), **kw)

    monkeypatch.setattr(session_mod, "SessionLog", small_disk)
    s, summary = run(tmp_path, duration=20.0)
    assert summary.exit_status == 3 and "can no longer be recorded" in summary.cause
    assert "No space left on device" in summary.log_error
    assert summary.ticks < 20 * 250  # it stopped, it did not run on unrecorded
    assert any("log:" in line for line in summary.lines())


def test_an_existing_log_is_never_overwritten(tmp_path, capsys):
    log = tmp_path / "s.mcap"
    log.write_bytes(b"yesterday's session")
    rig_path = _rig_file(capsys)
    args = ["run", "paper-smc", "--rig", str(rig_path), "--motors", "sim", "--log", str(log)]
    assert main([*args, "--set", f"controller.theta={THETA}"]) == 2
    assert log.read_bytes() == b"yesterday's session"
    assert "never overwritten" in capsys.readouterr().err
