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
"""

from __future__ import annotations

import json
import queue
import struct
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

FLUSH_S = 0.5
# The /tick fields that are counts, codes or bit words (integers in the JSON).
INTEGER_FIELDS = frozenset(
    {
        "tick",
        "state",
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


class SessionLog:
    """The writer: :meth:`tick`, :meth:`emg` and :meth:`event` only queue; a thread encodes and
    writes."""

    def __init__(
        self,
        path: str | Path,
        tick_names: list[str],
        meta: dict[str, str],
        attachments: dict[str, str],
    ):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.file = open(self.path, "wb")  # noqa: SIM115 - closed by close()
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
        self.thread = threading.Thread(target=self._run, daemon=True, name="session-log")
        self.thread.start()

    def _channel(self, topic: str, name: str, props: dict[str, str]) -> int:
        sid = self.w.register_schema(name=name, encoding="jsonschema", data=_schema(name, props))
        return self.w.register_channel(topic=topic, message_encoding="json", schema_id=sid)

    def tick(self, row, timing: tuple[float, float, float, int]) -> None:
        self.q.put(("tick", row, timing))

    def emg(self, t: float, times, stamps, samples) -> None:
        self.q.put(("emg", t, times, stamps, samples))

    def event(self, t: float, kind: str, text: str) -> None:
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
                self.w.flush()
                last = time.monotonic()

    def close(self) -> None:
        self.q.put("close")
        self.thread.join()
        while True:
            try:
                item = self.q.get_nowait()
            except queue.Empty:
                break
            if item != "close":
                self._write(item)
        self.w.finish()
        self.file.close()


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
