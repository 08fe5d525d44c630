"""``aanexo run … --live``: the session served to Foxglove while it runs.

A Foxglove WebSocket server (the ``foxglove-sdk`` package) on 127.0.0.1 publishes ``/tick``
(the same fields as the MCAP log's) and ``/events`` at a display rate (50 Hz by default). The
server is a **process of its own** (``python -m aanexo.runtime.live``, run as SCHED_IDLE): the
loop only copies its row into shared memory (a sequence number, then the values), and the
server reads the latest row at the display rate, so neither the server's threads nor its
clients can take the loop's interpreter lock. Events go to the server's standard input.
Open Foxglove, connect to ``ws://127.0.0.1:PORT``, and load ``docs/foxglove_layout.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import subprocess
import sys
import time
from multiprocessing import resource_tracker, shared_memory

import numpy as np

from aanexo.runtime.errors import SessionError
from aanexo.runtime.log import is_integer

DISPLAY_HZ = 50.0


def _stay_out_of_the_way() -> None:
    """Run this process, and every thread it starts, as SCHED_IDLE: it only runs when no
    ordinary thread wants a CPU (among them the loop's log writer, simulated motors and sEMG
    inlet, which share the interpreter lock with the loop)."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except (AttributeError, OSError):
        pass  # not Linux: the display runs at normal priority


def _serve(shm_name: str, names: list[str], port: int, rate_hz: float) -> None:
    """The server process: publish the latest row at ``rate_hz`` while a client watches;
    events arrive as JSON lines on standard input, and ``stop`` (or its end) ends it."""
    _stay_out_of_the_way()
    import foxglove

    shm = shared_memory.SharedMemory(name=shm_name)
    # Attaching registers the segment with this process's resource tracker (Python < 3.13),
    # which would unlink it when this process ends: the session owns it.
    resource_tracker.unregister(shm._name, "shared_memory")  # noqa: SLF001
    buf = np.ndarray((len(names) + 1,), dtype=np.float64, buffer=shm.buf)
    try:
        server = foxglove.start_server(name="aanexo", host="127.0.0.1", port=port)
    except Exception as e:  # noqa: BLE001 - the session names it in one line
        print(f"error: {e}", flush=True)
        shm.close()
        return
    ints = {n for n in names if is_integer(n)}
    props = {n: {"type": "integer" if n in ints else "number"} for n in names}
    tick = foxglove.Channel(
        "/tick", schema={"title": "aanexo.Tick", "type": "object", "properties": props}
    )
    ev_props = {"t": {"type": "number"}, "kind": {"type": "string"}, "text": {"type": "string"}}
    ev_ch = foxglove.Channel(
        "/events", schema={"title": "aanexo.Event", "type": "object", "properties": ev_props}
    )
    print(server.port, flush=True)
    sent, last_seq = 0, -1.0
    stdin = sys.stdin.buffer
    pending = b""
    try:
        while True:
            ready, _, _ = select.select([stdin], [], [], 1.0 / rate_hz)
            if ready:
                data = os.read(stdin.fileno(), 65536)
                if not data:
                    break  # the session has gone
                pending += data
                *lines, pending = pending.split(b"\n")
                if b"stop" in lines:
                    break
                for line in lines:
                    ev_ch.log(json.loads(line))
            seq = buf[0]
            row = buf[1:].copy()
            if seq < 0 or seq == last_seq or buf[0] != seq or not tick.has_sinks():
                continue  # nothing new, a row being written, or nobody watching
            last_seq = seq
            msg = {
                n: (int(v) if n in ints else (float(v) if v == v else None))
                for n, v in zip(names, row, strict=True)
            }
            tick.log(msg, log_time=time.time_ns())
            sent += 1
    finally:
        server.stop()
        shm.close()
        print(sent, flush=True)


class LiveView:
    """The loop's side: :meth:`publish` copies a row into shared memory (no lock, no GIL
    sharing with the server); :meth:`event` sends an event; :meth:`close` stops the server."""

    def __init__(self, names: list[str], port: int = 8765, rate_hz: float = DISPLAY_HZ):
        self.names = list(names)
        self.shm = shared_memory.SharedMemory(create=True, size=8 * (len(names) + 1))
        self.buf = np.ndarray((len(names) + 1,), dtype=np.float64, buffer=self.shm.buf)
        self.buf[:] = 0.0
        self.buf[0] = -1.0
        self.seq = 0.0
        self.sent = 0
        self.dropped_events = 0
        args = [self.shm.name, json.dumps(self.names), str(port), str(rate_hz)]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "aanexo.runtime.live", *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )
        ready, _, _ = select.select([self.proc.stdout], [], [], 30.0)
        line = self.proc.stdout.readline() if ready else b""
        if not line.strip().isdigit():
            self.close()
            why = line.decode(errors="replace").strip() or "no answer in 30 s"
            raise SessionError(
                f"--live: the live view's server did not start on 127.0.0.1:{port} ({why}): "
                "no torque was sent"
            )
        self.port = int(line)
        # An event must never block the loop: a full pipe drops it (the log still has it).
        os.set_blocking(self.proc.stdin.fileno(), False)

    def publish(self, row: np.ndarray) -> None:
        # A row is valid when the sequence number read before and after it agree; writing the
        # values first and the number last keeps a half-written row from being shown.
        self.buf[0] = -2.0
        self.buf[1:] = row
        self.seq += 1.0
        self.buf[0] = self.seq

    def event(self, t: float, kind: str, text: str) -> None:
        line = (json.dumps({"t": t, "kind": kind, "text": text}) + "\n").encode()
        try:
            os.write(self.proc.stdin.fileno(), line)
        except (BlockingIOError, BrokenPipeError):
            self.dropped_events += 1

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                os.set_blocking(self.proc.stdin.fileno(), True)
                self.proc.stdin.write(b"stop\n")
                self.proc.stdin.close()
            except (BrokenPipeError, OSError):
                pass
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        out = self.proc.stdout.read().split()
        self.proc.stdout.close()
        self.sent = int(out[-1]) if out and out[-1].isdigit() else 0
        self.shm.close()
        self.shm.unlink()


def watch(port: int, count: int, timeout: float = 5.0) -> tuple[dict[str, int], list[dict]]:
    """A minimal Foxglove client (needs the ``websockets`` package): subscribe to ``/tick`` on
    ``ws://127.0.0.1:PORT`` and return the channels advertised and the first ``count`` ticks.
    For checks without the Foxglove app (the tests, the soak benchmark); ``count = 0`` watches
    until the server closes."""
    import asyncio

    import websockets

    async def run() -> tuple[dict[str, int], list[dict]]:
        channels: dict[str, int] = {}
        got: list[dict] = []
        async with websockets.connect(
            f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
        ) as ws:
            try:
                while count == 0 or len(got) < count:
                    msg = await asyncio.wait_for(ws.recv(), timeout)
                    if isinstance(msg, str):
                        m = json.loads(msg)
                        if m.get("op") == "advertise":
                            channels.update({c["topic"]: c["id"] for c in m["channels"]})
                            if "/tick" in channels:
                                sub = {"id": 1, "channelId": channels["/tick"]}
                                req = {"op": "subscribe", "subscriptions": [sub]}
                                await ws.send(json.dumps(req))
                    elif msg[0] == 1:  # message data: opcode, subscription id, log time, payload
                        got.append(json.loads(msg[1 + 4 + 8 :]))
            except websockets.ConnectionClosed:
                if count:
                    raise
        return channels, got

    return asyncio.run(run())


def main() -> None:
    ap = argparse.ArgumentParser(description="aanexo's live-view server (started by aanexo run)")
    ap.add_argument("shm")
    ap.add_argument("names")
    ap.add_argument("port", type=int)
    ap.add_argument("rate_hz", type=float)
    a = ap.parse_args()
    _serve(a.shm, json.loads(a.names), a.port, a.rate_hz)


if __name__ == "__main__":
    main()
