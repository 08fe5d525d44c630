"""Session logs in MCAP (Foxglove opens them): every tick, every sEMG sample, every event, and
the scenario, rig and model text with the versions, so a session can be re-run from its log.

Channels (JSON messages with a JSON schema, so Foxglove plots every field):

- ``/tick``: one message per tick: the runtime's log row (``t``, ``state``, ``lambda``,
  ``alpha``, ``q1``…, ``tau1``…, ``current1``…) plus the loop's timing (``period_us``,
  ``wake_us``, ``compute_us``, ``miss``);
- ``/emg``: per tick, the sEMG samples that arrived, their session times and (live streams) their
  LSL time stamps;
- ``/events``: the session's events (start, stops and their causes, faults, warnings).

Attachments: ``scenario.toml``, ``rig.toml``, ``model.toml``; metadata ``session``: versions,
rate, schedule. A background thread writes; it flushes a chunk at least once a second, so a
killed process loses at most the last second and the file still reads (:func:`read_log`).

A log never overwrites: :class:`SessionLog` creates its file exclusively (an existing one is a
:class:`SessionError`), and :func:`default_log_path` gives names that never collide. A write
that fails (a full disk, an I/O error) never raises into the session: the writer stops and
:attr:`SessionLog.error` says why, for the session to stop on. :meth:`SessionLog.close` flushes
and fsyncs the file.
"""

from __future__ import annotations

import json
import os
import queue
import re
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer

from aanexo.runtime.errors import SessionError

FLUSH_S = 0.5
#: How long :meth:`SessionLog.close` waits for the writer to write what is queued.
CLOSE_WAIT_S = 30.0
# The /tick fields that are counts, codes or bit words (integers in the JSON).
INTEGER_FIELDS = frozenset(
    {
        "tick",
        "state",
        "stop_phase",
        "slew",
        "cause",
        "cause_index",
        "assist",
        "emg_quality",
        "fis_flags",
        "calibrating",
        "late",
        "late_replies",
        "rx_frames",
        "miss",
    }
)


def is_integer(name: str) -> bool:
    """Whether a /tick field is a count, code or bit word (also each adapted joint's
    ``assist_jJ``)."""
    return name in INTEGER_FIELDS or name.startswith("assist_j")


def _schema(title: str, props: dict[str, str]) -> bytes:
    return json.dumps(
        {"title": title, "type": "object", "properties": {k: {"type": t} for k, t in props.items()}}
    ).encode()


def _reason(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    return f"{type(e).__name__}: {e}".splitlines()[0]


def _create(path: Path) -> IO[bytes]:
    return open(path, "xb")  # noqa: SIM115 - closed by SessionLog.close()


class SessionLog:
    """The writer: :meth:`tick`, :meth:`emg` and :meth:`event` only queue; a thread encodes and
    writes.

    ``path`` must not exist (:class:`SessionError` if it does, or cannot be created or written:
    nothing of the session has happened yet). ``opener`` opens the file (a test's hook: a file
    that fails after so many bytes); by default ``open(path, "xb")``. Once a write fails,
    :attr:`error` holds one line (``"sessions/x.mcap: No space left on device"``) and nothing
    more is written."""

    def __init__(
        self,
        path: str | Path,
        tick_names: list[str],
        meta: dict[str, str],
        attachments: dict[str, str],
        opener: Callable[[Path], IO[bytes]] | None = None,
    ):
        self.path = Path(path)
        #: Why the log stopped recording (one line), or None while it records.
        self.error: str | None = None
        self._closed = False
        self._lock = threading.Lock()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise SessionError(
                f"{self.path}: cannot create the session log's folder: {_reason(e)}"
            ) from None
        try:
            self.file = (opener or _create)(self.path)
        except FileExistsError:
            raise SessionError(
                f"{self.path}: a session log of that name exists (--log never overwrites one)"
            ) from None
        except OSError as e:
            raise SessionError(
                f"{self.path}: cannot create the session log: {_reason(e)}"
            ) from None
        try:
            self._begin(tick_names, meta, attachments)
        except Exception as e:  # noqa: BLE001 - a full disk, an I/O error: refuse the start
            try:
                self.file.close()
            except Exception:  # noqa: BLE001 - the write's error is the one to report
                pass
            if opener is None:
                self.path.unlink(missing_ok=True)  # ours: created just now, exclusively
            raise SessionError(f"{self.path}: cannot write the session log: {_reason(e)}") from None
        self.thread = threading.Thread(target=self._run, daemon=True, name="session-log")
        self.thread.start()

    def _begin(self, tick_names: list[str], meta: dict[str, str], attachments: dict[str, str]):
        self.w = Writer(self.file, compression=CompressionType.ZSTD, chunk_size=4 << 20)
        self.w.start(profile="", library="aanexo")
        self.names = list(tick_names) + ["period_us", "wake_us", "compute_us", "miss"]
        self.ints = {n for n in self.names if is_integer(n)}
        props = {n: ("integer" if n in self.ints else "number") for n in self.names}
        self.ch_tick = self._channel("/tick", "aanexo.Tick", props)
        self.ch_emg = self._channel(
            "/emg",
            "aanexo.Emg",
            {"t": "number", "times": "array", "stamps": "array", "samples": "array"},
        )
        self.ch_event = self._channel(
            "/events", "aanexo.Event", {"t": "number", "kind": "string", "text": "string"}
        )
        self.w.add_metadata("session", meta)
        now = time.time_ns()
        for name, text in attachments.items():
            self.w.add_attachment(now, now, name, "text/plain", text.encode())
        self.w.flush()
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        self.t0_ns = now
        self.counts = {"tick": 0, "emg": 0, "event": 0, "emg_samples": 0}

    def _fail(self, e: BaseException) -> None:
        with self._lock:
            if self.error is None:
                self.error = f"{self.path}: {_reason(e)}"

    def _channel(self, topic: str, name: str, props: dict[str, str]) -> int:
        sid = self.w.register_schema(name=name, encoding="jsonschema", data=_schema(name, props))
        return self.w.register_channel(topic=topic, message_encoding="json", schema_id=sid)

    def tick(self, row, timing: tuple[float, float, float, int]) -> None:
        if self.error is None:
            self.q.put(("tick", row, timing))

    def emg(self, t: float, times, stamps, samples) -> None:
        if self.error is None:
            self.q.put(("emg", t, times, stamps, samples))

    def event(self, t: float, kind: str, text: str) -> None:
        if self.error is None:
            self.q.put(("event", t, kind, text))

    def _stamp(self, t: float) -> int:
        return self.t0_ns + int(max(t, 0.0) * 1e9)

    def _write(self, item: tuple[Any, ...]) -> None:
        kind = item[0]
        if kind == "tick":
            _, row, timing = item
            vals = [float(v) for v in row] + [timing[0], timing[1], timing[2], timing[3]]
            rec = {}
            for n, v in zip(self.names, vals, strict=True):
                rec[n] = int(v) if n in self.ints else (v if v == v else None)
            stamp = self._stamp(vals[0])
            self.w.add_message(self.ch_tick, stamp, json.dumps(rec).encode(), stamp)
        elif kind == "emg":
            _, t, times, stamps, samples = item
            # One value a sample, or (several channels) one row of values a sample.
            rec = {
                "t": t,
                "times": [float(x) for x in times],
                "stamps": [float(x) for x in stamps],
                "samples": _json_values(samples),
            }
            self.counts["emg_samples"] += len(rec["samples"])
            stamp = self._stamp(t)
            self.w.add_message(self.ch_emg, stamp, json.dumps(rec).encode(), stamp)
        else:
            _, t, k, text = item
            stamp = self._stamp(t)
            rec = {"t": t, "kind": k, "text": text}
            self.w.add_message(self.ch_event, stamp, json.dumps(rec).encode(), stamp)
        self.counts[kind] += 1

    def _run(self) -> None:
        last = time.monotonic()
        try:
            while True:
                try:
                    item = self.q.get(timeout=FLUSH_S)
                except queue.Empty:
                    item = None
                if item == "close":
                    break
                if item is not None:
                    self._write(item)
                if time.monotonic() - last >= FLUSH_S:
                    self.w.flush()  # to the OS: a full disk shows within FLUSH_S
                    last = time.monotonic()
        except Exception as e:  # noqa: BLE001 - the session must outlive its log
            self._fail(e)

    def close(self) -> None:
        """Write what is queued, finish the file, flush and fsync it, and close it. Never
        raises: a failure goes to :attr:`error`. Safe to call again, and after a failure."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self.q.put("close")
        self.thread.join(timeout=CLOSE_WAIT_S)
        if self.thread.is_alive():
            self._fail(TimeoutError(f"the writer did not finish within {CLOSE_WAIT_S:g} s"))
            return  # it still holds the file: leave it to the OS at exit
        try:
            if self.error is None:
                while True:
                    try:
                        item = self.q.get_nowait()
                    except queue.Empty:
                        break
                    if item != "close":
                        self._write(item)
                self.w.finish()
                self.file.flush()
                os.fsync(self.file.fileno())
        except Exception as e:  # noqa: BLE001 - closing must not end the session's summary
            self._fail(e)
        try:
            self.file.close()
        except Exception as e:  # noqa: BLE001
            self._fail(e)


_issued: set[Path] = set()
_issued_lock = threading.Lock()


def default_log_path(scenario_name: str, directory: str | os.PathLike = "sessions") -> Path:
    """``DIRECTORY/NAME-YYYYmmdd-HHMMSS-PID.mcap`` (the directory created): a name no other
    session takes, in this process (a counter) or another (the process id), nor one whose file
    exists.

    >>> import tempfile
    >>> d = tempfile.mkdtemp()
    >>> default_log_path("paper-smc", d) != default_log_path("paper-smc", d)
    True
    """
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", str(scenario_name)).strip("._") or "session"
    stem = f"{name}-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    with _issued_lock:
        p, k = d / f"{stem}.mcap", 1
        while p in _issued or p.exists():
            k += 1
            p = d / f"{stem}-{k}.mcap"
        _issued.add(p)
    return p


def _json_values(x) -> list:
    """Numbers (or rows of numbers) for JSON, NaN as null."""
    return [
        _json_values(v) if isinstance(v, list | np.ndarray) else (float(v) if v == v else None)
        for v in x
    ]


def read_log(path: str | Path) -> dict[str, Any]:
    """A session log's messages by topic (decoded JSON), its attachments and metadata. Reads a
    log whose writer was killed (no summary at the end) up to its last complete chunk."""
    from mcap.exceptions import McapError
    from mcap.records import Attachment, Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    out: dict[str, Any] = {"topics": {}, "attachments": {}, "metadata": {}, "complete": False}
    channels: dict[int, str] = {}
    with open(path, "rb") as f:
        reader = StreamReader(f, skip_magic=False, emit_chunks=False)
        try:
            for rec in reader.records:
                if isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    topic = channels.get(rec.channel_id, "?")
                    out["topics"].setdefault(topic, []).append(json.loads(rec.data))
                elif isinstance(rec, Attachment):
                    out["attachments"][rec.name] = rec.data.decode()
                elif isinstance(rec, Metadata):
                    out["metadata"][rec.name] = dict(rec.metadata)
            out["complete"] = True
        except (McapError, EOFError, ValueError, struct.error):
            pass  # a truncated tail (a killed writer): keep every complete chunk
    return out
