"""The session log can fail without failing the session: a full disk stops the writer and says
why (SessionLog.error) instead of raising; close() flushes, fsyncs and never raises; --log never
overwrites; default names never collide."""

from __future__ import annotations

import errno
import os
import time
from pathlib import Path

import pytest

from aanexo.runtime import log as logmod
from aanexo.runtime.errors import SessionError
from aanexo.runtime.log import SessionLog, default_log_path, read_log

NAMES = ["t", "tick", "q1"]
META = {"rate_hz": "250"}
ATTACH = {"scenario.toml": 'name = "x"\n'}
ENOSPC = os.strerror(errno.ENOSPC)


class FillingDisk:
    """A file that takes ``budget`` more bytes once armed, then fails as a full disk does
    (``/dev/full`` semantics, after a while)."""

    def __init__(self, path: Path):
        self.f = open(path, "xb")  # noqa: SIM115 - closed by close()
        self.budget: int | None = None

    def write(self, b) -> int:
        b = bytes(b)
        if self.budget is not None and len(b) > self.budget:
            self.f.write(b[: self.budget])
            self.budget = 0
            raise OSError(errno.ENOSPC, ENOSPC)
        if self.budget is not None:
            self.budget -= len(b)
        return self.f.write(b)

    def flush(self) -> None:
        self.f.flush()
        if self.budget == 0:
            raise OSError(errno.ENOSPC, ENOSPC)

    def tell(self) -> int:
        return self.f.tell()

    def fileno(self) -> int:
        return self.f.fileno()

    def close(self) -> None:
        self.f.close()


def open_log(path: Path, disk: list) -> SessionLog:
    def opener(p: Path) -> FillingDisk:
        disk.append(FillingDisk(p))
        return disk[-1]

    return SessionLog(path, NAMES, META, ATTACH, opener=opener)


def wait_for_error(lg: SessionLog, seconds: float = 10.0) -> None:
    end = time.monotonic() + seconds
    k = 0
    while lg.error is None and time.monotonic() < end:
        for _ in range(50):
            lg.tick([k / 250, k, 0.1], (4000.0, 10.0, 20.0, 0))  # never raises
            k += 1
        lg.event(k / 250, "note", "still running")
        time.sleep(0.01)


def test_a_disk_that_fills_mid_session_stops_the_writer_not_the_session(tmp_path, monkeypatch):
    monkeypatch.setattr(logmod, "FLUSH_S", 0.05)
    path = tmp_path / "s.mcap"
    disk: list[FillingDisk] = []
    lg = open_log(path, disk)
    assert lg.error is None
    disk[0].budget = 200  # a few hundred bytes more, then the disk is full
    wait_for_error(lg)
    assert lg.error == f"{path}: {ENOSPC}"
    assert "\n" not in lg.error
    # The session goes on calling the log; nothing raises, nothing more is queued.
    lg.tick([99.0, 1, 0.0], (4000.0, 10.0, 20.0, 0))
    lg.emg(99.0, [99.0], [0.0], [0.1])
    lg.event(99.0, "stop", "the session can no longer be recorded")
    lg.close()
    lg.close()
    assert lg.error == f"{path}: {ENOSPC}"  # the first reason stays
    assert disk[0].f.closed
    # What was written before the disk filled still reads.
    assert read_log(path)["attachments"]["scenario.toml"] == ATTACH["scenario.toml"]


def test_a_failure_while_closing_is_recorded_not_raised(tmp_path):
    path = tmp_path / "s.mcap"
    disk: list[FillingDisk] = []
    lg = open_log(path, disk)
    for k in range(100):
        lg.tick([k / 250, k, 0.1], (4000.0, 10.0, 20.0, 0))
    disk[0].budget = 0
    lg.close()
    assert lg.error == f"{path}: {ENOSPC}" and disk[0].f.closed
    lg.close()


def test_dev_full_at_the_start_is_a_session_error(tmp_path):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full on this system")
    path = tmp_path / "s.mcap"
    with pytest.raises(SessionError) as e:
        SessionLog(path, NAMES, META, ATTACH, opener=lambda p: open("/dev/full", "wb"))
    assert str(e.value) == f"{path}: cannot write the session log: {ENOSPC}"


def test_an_encoding_error_in_the_writer_is_recorded(tmp_path, monkeypatch):
    monkeypatch.setattr(logmod, "FLUSH_S", 0.05)
    lg = SessionLog(tmp_path / "s.mcap", NAMES, META, ATTACH)
    lg.tick([0.0, 0], (4000.0, 10.0, 20.0, 0))  # a row one value short
    end = time.monotonic() + 10
    while lg.error is None and time.monotonic() < end:
        time.sleep(0.01)
    assert lg.error is not None and lg.error.startswith(f"{tmp_path / 's.mcap'}: ValueError")
    lg.close()


def test_close_flushes_and_fsyncs_the_file(tmp_path, monkeypatch):
    synced: list[int] = []
    real = os.fsync

    def fsync(fd: int) -> None:
        synced.append(fd)
        real(fd)

    monkeypatch.setattr(logmod.os, "fsync", fsync)
    path = tmp_path / "s.mcap"
    lg = SessionLog(path, NAMES, META, ATTACH)
    fd = lg.file.fileno()
    for k in range(500):
        lg.tick([k / 250, k, 0.1], (4000.0, 10.0, 20.0, 0))
    lg.event(2.0, "stop", "end of trajectory")
    lg.close()
    assert synced == [fd] and lg.file.closed and lg.error is None
    rec = read_log(path)
    assert rec["complete"] and len(rec["topics"]["/tick"]) == 500
    assert rec["topics"]["/events"][0]["text"] == "end of trajectory"
    lg.close()  # again: nothing happens
    assert synced == [fd]


def test_log_never_overwrites_an_existing_file(tmp_path):
    path = tmp_path / "s.mcap"
    path.write_bytes(b"yesterday's session")
    with pytest.raises(SessionError) as e:
        SessionLog(path, NAMES, META, ATTACH)
    msg = str(e.value)
    assert msg.startswith(f"{path}: ") and "never overwrites" in msg and "\n" not in msg
    assert path.read_bytes() == b"yesterday's session"


def test_a_log_that_cannot_be_created_is_a_session_error(tmp_path):
    blocker = tmp_path / "sessions"
    blocker.write_text("a file where the folder should be")
    with pytest.raises(SessionError, match=r"cannot create the session log's folder"):
        SessionLog(blocker / "s.mcap", NAMES, META, ATTACH)


def test_default_names_never_collide(tmp_path, monkeypatch):
    d = tmp_path / "deep" / "sessions"
    a = default_log_path("paper-smc", d)
    b = default_log_path("paper-smc", d)
    assert d.is_dir() and a != b and a.parent == d == b.parent
    assert a.name.startswith("paper-smc-") and a.suffix == ".mcap"
    # Two sessions of this process in the same second: both logs are written.
    SessionLog(a, NAMES, META, ATTACH).close()
    SessionLog(b, NAMES, META, ATTACH).close()
    # Another process in the same second, and a file that exists already.
    monkeypatch.setattr(logmod.time, "strftime", lambda fmt, *a: "20250101-120000")
    mine = default_log_path("paper-smc", d)
    monkeypatch.setattr(logmod.os, "getpid", lambda: 1)
    theirs = default_log_path("paper-smc", d)
    assert mine != theirs
    (d / "paper-smc-20250101-120000-2.mcap").write_bytes(b"")
    monkeypatch.setattr(logmod.os, "getpid", lambda: 2)
    assert default_log_path("paper-smc", d).name == "paper-smc-20250101-120000-2-2.mcap"
    # A scenario name is not a path.
    odd = default_log_path("../my scenario/x", d)
    assert odd.parent == d and "/" not in odd.name and " " not in odd.name
