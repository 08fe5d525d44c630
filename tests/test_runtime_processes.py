"""The runtime as a process: signals (SIGTERM, Ctrl-C, a second Ctrl-C) and SIGKILL, the last
with the simulated motors in another process on a ``udp_multicast`` bus with ``hop_limit = 0``
(its datagrams never leave this machine). Every test ends the processes it started."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_runtime import RIG

from aanexo.runtime.log import read_log

AANEXO = [sys.executable, "-m", "aanexo.cli"]


def start_run(tmp_path: Path, rig_text: str, *extra: str) -> subprocess.Popen:
    rig = tmp_path / "rig.toml"
    rig.write_text(rig_text)
    cmd = [
        *AANEXO,
        "run",
        "paper-smc",
        "--rig",
        str(rig),
        "--duration",
        "60",
        "--set",
        "controller.theta=2.0",
        "--log",
        str(tmp_path / "s.mcap"),
        *extra,
    ]
    return subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL
    )


def wait_for(proc: subprocess.Popen, stream, needle: str, timeout: float = 30.0) -> list[str]:
    seen = []
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        line = stream.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        seen.append(line)
        if needle in line:
            return seen
    raise AssertionError(f"never saw {needle!r}: {seen}")


def finish(proc: subprocess.Popen, timeout: float = 20.0) -> int:
    try:
        return proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def ticks(path: Path):
    rows = read_log(path)["topics"]["/tick"]
    return {k: np.array([r[k] for r in rows]) for k in ("t", "state", "cause", "tau4", "tau2")}


@pytest.mark.parametrize(
    "signals, status, cause",
    [([signal.SIGTERM], 3, 3), ([signal.SIGINT], 3, 2), ([signal.SIGINT, signal.SIGINT], 4, 16)],
)
def test_signals_stop_the_way_the_supervisor_says(tmp_path, signals, status, cause):
    proc = start_run(tmp_path, RIG, "--motors", "sim")
    try:
        wait_for(proc, proc.stderr, "start:")
        time.sleep(1.5)
        for s in signals:
            proc.send_signal(s)
            time.sleep(0.2)
        assert finish(proc) == status
    finally:
        finish(proc, 1)
    t = ticks(tmp_path / "s.mcap")
    assert t["state"][-1] == 3 and t["cause"][-1] == cause
    if status == 3:
        # Category 1: a hold and a ramp, no torque step larger than the ramp allows.
        stop = np.flatnonzero(t["state"] == 2)
        assert len(stop) > 200  # about 1 s of ramp at 250 Hz
        # The slope is per second of session time: after a stall of the loop (ticks skipped),
        # one tick may change the torque by what the ramp allows over the time that passed.
        k = slice(stop[0] - 1, None)
        slope = np.abs(np.diff(t["tau4"][k])) / np.diff(t["t"][k])
        assert slope.max() <= 2 * 9.0 + 1e-6
        assert t["tau4"][-1] == 0


def test_sigkill_leaves_a_readable_log_and_the_motors_turn_themselves_off(tmp_path):
    group = f"239.74.{random.randint(1, 254)}.{random.randint(1, 254)}"
    udp = RIG.replace(
        'interface = "virtual"\nchannel = "unused"',
        f'interface = "udp_multicast"\nchannel = "{group}"\n'
        "options = {{ hop_limit = 0 }}".replace("{{", "{").replace("}}", "}"),
    )
    rig = tmp_path / "rig.toml"
    rig.write_text(udp)
    motors = subprocess.Popen(
        [*AANEXO, "motors", "simulate", str(rig), "--duration", "40"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    run = None
    try:
        wait_for(motors, motors.stdout, "simulating")
        run = start_run(tmp_path, udp, "--motors", "can", "--yes")
        wait_for(run, run.stderr, "start:")
        time.sleep(2.0)
        os.kill(run.pid, signal.SIGKILL)
        run.wait(timeout=10)
        tripped: set[str] = set()
        end = time.monotonic() + 10
        while len(tripped) < 4 and time.monotonic() < end:
            line = motors.stdout.readline()
            if "comm-loss protection turned it off" in line:
                tripped.add(line.split(":")[1].strip())  # "motor N"
        assert tripped == {"motor 1", "motor 2", "motor 3", "motor 4"}
    finally:
        if run is not None:
            finish(run, 1)
        motors.send_signal(signal.SIGINT)
        finish(motors, 10)
    log = read_log(tmp_path / "s.mcap")
    assert not log["complete"]  # the writer was killed: no summary section
    t = [r["t"] for r in log["topics"]["/tick"]]
    assert t[-1] > 0.5 and np.all(np.diff(t) > 0)
    assert "scenario.toml" in log["attachments"]
