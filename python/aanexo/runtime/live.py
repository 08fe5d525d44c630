"""``aanexo run … --live``: the session served to Foxglove while it runs.

A Foxglove WebSocket server (the ``foxglove-sdk`` package) on 127.0.0.1 publishes ``/tick``
(the same fields as the MCAP log's) and ``/events``. A thread of its own sends the latest tick
at a display rate (50 Hz by default): the loop only hands over a copy of its row, so watching a
session never slows it down. Open Foxglove, connect to ``ws://127.0.0.1:PORT``, and load
``docs/foxglove_layout.json`` for the plots researchers look at.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from aanexo.runtime.log import INTEGER_FIELDS

DISPLAY_HZ = 50.0


class LiveView:
    def __init__(self, names: list[str], port: int = 8765, rate_hz: float = DISPLAY_HZ):
        import foxglove

        self.server = foxglove.start_server(name="aanexo", host="127.0.0.1", port=port)
        self.port = self.server.port
        self.names = list(names)
        props = {n: {"type": "integer" if n in INTEGER_FIELDS else "number"} for n in names}
        self.tick = foxglove.Channel(
            "/tick", schema={"title": "aanexo.Tick", "type": "object", "properties": props}
        )
        self.events = foxglove.Channel(
            "/events",
            schema={
                "title": "aanexo.Event",
                "type": "object",
                "properties": {
                    "t": {"type": "number"},
                    "kind": {"type": "string"},
                    "text": {"type": "string"},
                },
            },
        )
        self.latest: np.ndarray | None = None
        self.sent = 0
        self.period = 1.0 / rate_hz
        self.stop_evt = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True, name="live-view")
        self.thread.start()

    def _run(self) -> None:
        last = None
        while not self.stop_evt.wait(self.period):
            row = self.latest
            if row is None or row is last or not self.tick.has_sinks():
                continue  # nothing new, or nobody watching: no work at all
            last = row
            msg = {
                n: (int(v) if n in INTEGER_FIELDS else (float(v) if v == v else None))
                for n, v in zip(self.names, row, strict=True)
            }
            self.tick.log(msg, log_time=time.time_ns())
            self.sent += 1

    def event(self, t: float, kind: str, text: str) -> None:
        self.events.log({"t": t, "kind": kind, "text": text})

    def close(self) -> None:
        self.stop_evt.set()
        self.thread.join(timeout=1.0)
        self.server.stop()
