"""``aanexo run … --live``: the session served to Foxglove while it runs.

A Foxglove WebSocket server (the ``foxglove-sdk`` package) on 127.0.0.1 publishes ``/tick``
(the same fields as the MCAP log's) and ``/events`` at a display rate (50 Hz by default). The
server runs in a **process of its own**: the loop only copies its row into shared memory (a
sequence number, then the values), and the server process reads the latest row at the display
rate, so neither the server's threads nor its clients can take the loop's interpreter lock.
(With the server in the loop's process, two of three 60 s soak runs had loop stalls of 18.6 and
112 ms; with it in its own process, one of three 40 s runs still had a 24 ms late wake-up: on
this 2-core machine the cause is not found yet, see docs/runtime.md.)
Open Foxglove, connect to ``ws://127.0.0.1:PORT``, and load ``docs/foxglove_layout.json``.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from multiprocessing import shared_memory

import numpy as np

from aanexo.runtime.log import INTEGER_FIELDS

DISPLAY_HZ = 50.0


def _serve(shm_name: str, names: list[str], port: int, rate_hz: float, conn, events) -> None:
    """The server process: publish the latest row at ``rate_hz`` while a client watches."""
    import foxglove

    shm = shared_memory.SharedMemory(name=shm_name)
    buf = np.ndarray((len(names) + 1,), dtype=np.float64, buffer=shm.buf)
    server = foxglove.start_server(name="aanexo", host="127.0.0.1", port=port)
    props = {n: {"type": "integer" if n in INTEGER_FIELDS else "number"} for n in names}
    tick = foxglove.Channel(
        "/tick", schema={"title": "aanexo.Tick", "type": "object", "properties": props}
    )
    ev_props = {"t": {"type": "number"}, "kind": {"type": "string"}, "text": {"type": "string"}}
    ev_ch = foxglove.Channel(
        "/events", schema={"title": "aanexo.Event", "type": "object", "properties": ev_props}
    )
    conn.send(server.port)
    sent, last_seq = 0, -1.0
    try:
        while not conn.poll(1.0 / rate_hz):
            while not events.empty():
                ev_ch.log(events.get_nowait())
            seq = buf[0]
            row = buf[1:].copy()
            if seq < 0 or seq == last_seq or buf[0] != seq or not tick.has_sinks():
                continue  # nothing new, a row being written, or nobody watching
            last_seq = seq
            msg = {
                n: (int(v) if n in INTEGER_FIELDS else (float(v) if v == v else None))
                for n, v in zip(names, row, strict=True)
            }
            tick.log(msg, log_time=time.time_ns())
            sent += 1
    finally:
        conn.send(sent)
        server.stop()
        shm.close()


class LiveView:
    """The loop's side: :meth:`publish` copies a row into shared memory (no lock, no GIL
    sharing with the server); :meth:`event` queues an event; :meth:`close` stops the server."""

    def __init__(self, names: list[str], port: int = 8765, rate_hz: float = DISPLAY_HZ):
        self.names = list(names)
        self.shm = shared_memory.SharedMemory(create=True, size=8 * (len(names) + 1))
        self.buf = np.ndarray((len(names) + 1,), dtype=np.float64, buffer=self.shm.buf)
        self.buf[:] = 0.0
        self.buf[0] = -1.0
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.events = ctx.Queue()
        self.proc = ctx.Process(
            target=_serve,
            args=(self.shm.name, self.names, port, rate_hz, child, self.events),
            daemon=True,
            name="aanexo-live",
        )
        self.proc.start()
        if not self.conn.poll(30):
            self.close()
            raise RuntimeError("the live view's server did not start")
        self.port = self.conn.recv()
        self.seq = 0.0
        self.sent = 0

    def publish(self, row: np.ndarray) -> None:
        # A row is valid when the sequence number read before and after it agree; writing the
        # values first and the number last keeps a half-written row from being shown.
        self.buf[0] = -2.0
        self.buf[1:] = row
        self.seq += 1.0
        self.buf[0] = self.seq

    def event(self, t: float, kind: str, text: str) -> None:
        self.events.put({"t": t, "kind": kind, "text": text})

    def close(self) -> None:
        if self.proc.is_alive():
            self.conn.send("stop")
            if self.conn.poll(5):
                self.sent = self.conn.recv()
            self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.shm.close()
        self.shm.unlink()
