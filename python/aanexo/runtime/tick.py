"""One tick of a session's loop around its one call into Rust (``Runtime.tick``: read ▸ update ▸
write ▸ log row), with what Python does before and after it (:class:`Tick`), and the watch over
a live sEMG source that falls silent (:class:`EmgWatch`). Both work on the
:class:`~aanexo.runtime.session.Session` that runs them (its stop requests, log, live view,
sEMG source, simulated motors, events and console)."""

from __future__ import annotations

import math

import numpy as np

from aanexo.runtime.bus import Frames
from aanexo.runtime.exits import CAUSE_EXCEPTION, CAUSE_LOG, STATES
from aanexo.runtime.faults import InjectedFault
from aanexo.runtime.prepare import Prepared
from aanexo.runtime.summary import Summary, stop_text


class Tick:
    """One tick of a session's loop, around its one call into Rust (``Runtime.tick``: read ▸
    update ▸ write ▸ log row): the stop requests, the injected faults and the log's health
    before it; the sends, the stall guard and the simulated person's push with it
    (:meth:`run`); the log, the live view, the events and the status line after it
    (:meth:`record`); the category-0 stop when the loop raises (:meth:`fail`)."""

    def __init__(self, s, frames: Frames, summary: Summary, n: int, t_start: float):
        p = s.p
        self.s, self.frames, self.summary, self.n, self.t_start = s, frames, summary, n, t_start
        self.rt = p.runtime
        self.row = np.zeros(self.rt.width)
        self.col = col = {name: i for i, name in enumerate(p.names)}
        self.ie = [col[f"q{j + 1}"] for j in range(n)], [col[f"q_d{j + 1}"] for j in range(n)]
        self.it = [col[f"tau{j + 1}"] for j in range(n)]
        self.max_err, self.max_tau = np.zeros(n), np.zeros(n)
        self.humans = bool(p.built.human) or p.built.person is not None
        self.exception_at = min((f.at for f in s.faults if f.kind == "exception"), default=math.inf)
        self.miss = 0
        self.last_status = -1.0
        self.state_prev = "enable"
        self.watch = EmgWatch(s, p)
        self.log_failed = False
        self.samples = self.stamps_t = self.stamps = np.zeros(0)

    def run(self, t: float, begin: float) -> None:
        """The tick itself: its inputs, the call into Rust, and its frames out."""
        s, rt, row, col = self.s, self.rt, self.row, self.col
        if s.stop_requests:
            for code, index in s.stop_requests:
                rt.request_stop(code, index)
            s.stop_requests.clear()
        while s.operator:  # l, r (confirmed) at the console, during a stop
            getattr(rt, s.operator.pop(0))()
        if s.logw is not None and s.logw.error and not self.log_failed:
            self.log_failed = True
            rt.request_stop(CAUSE_LOG)
            s.event(t, "log", f"{s.logw.error}: stopping (category 1)")
        if t >= self.exception_at:
            self.exception_at = math.inf
            raise InjectedFault(f"fault injected at t = {t:.3f} s")
        n_rx = self.frames.drain()
        samples, stamps_t, stamps = s.emg.take(t)
        self.samples, self.stamps_t, self.stamps = samples, stamps_t, stamps
        self.watch.saw(t, len(samples))
        # A live stream's session times (on its sample count) let the pipeline flag
        # lost samples; a recording's are regular and need no check.
        timed = stamps_t if len(stamps) else stamps
        tx = rt.tick(
            t,
            begin - self.t_start,
            self.frames.buf,
            n_rx,
            np.ravel(samples),
            timed,
            self.miss > 0,
            row,
        )
        if s.sim is not None and self.humans:  # simulated motors: the person pushes too
            with s.server.lock:
                s.sim.drive_human(rt)
        # A stall after the tick began (draining, computing, sending): what is not out
        # by then must not go; the shutdown goes instead.
        if self.frames.send(tx, not_after=s.t0 + self.t_start + rt.send_by):
            rt.sent_at(s.clock() - self.t_start)  # the stall check counts from the send
        else:
            self.frames.send(rt.host_stalled(s.clock() - self.t_start))
            row[col["state"]], row[col["cause"]] = STATES["off"], rt.cause[0]
            row[col["cause_index"]] = rt.cause[1]
            for j in range(1, self.n + 1):
                row[col[f"tau{j}"]] = row[col[f"current{j}"]] = 0.0

    def record(self, t: float, timing) -> bool:
        """What the tick did, to the summary, the live view, the log, the events and the
        status line; True once the motors are off (the session is over)."""
        s, rt, row, col, summary = self.s, self.rt, self.row, self.col, self.summary
        self.miss = timing[3]
        summary.misses += self.miss
        summary.late_replies += int(row[col["late_replies"]])
        if row[col["state"]] < STATES["stopping"]:  # tracking: enable and run, not the stop
            np.maximum(self.max_err, np.abs(row[self.ie[0]] - row[self.ie[1]]), out=self.max_err)
            np.maximum(self.max_tau, np.abs(row[self.it]), out=self.max_tau)
        if s.live is not None:
            s.live.publish(row)
        if s.logw is not None:
            s.logw.tick(row.copy(), timing)
            if len(self.samples):
                s.logw.emg(t, self.stamps_t, self.stamps, self.samples)
        if row[col["notice"]]:  # what the controlled stop does, one line, in the log too
            s.event(
                t, "stop", rt.notice_text(int(row[col["notice"]]), int(row[col["notice_index"]]))
            )
        state = rt.state
        if state != self.state_prev:
            code = rt.cause[0]
            text, cat = stop_text(rt)
            kind = "stop" if state in ("stopping", "off") else "state"
            s.event(
                t,
                kind,
                f"{self.state_prev} -> {state}" + (f": {text} (category {cat})" if code else ""),
            )
            self.state_prev = state
        if t - self.last_status >= 0.25:
            self.last_status = t
            s.console.status_line(t, row, col, summary.misses, state, self.n)
        return state == "off"

    def fail(self, t: float, e: Exception) -> None:
        """Category 0: the tick that follows sends 0x80 to every motor (and run() again)."""
        s, rt = self.s, self.rt
        rt.request_stop(CAUSE_EXCEPTION)
        self.summary.exception = f"{type(e).__name__}: {e}"
        try:
            tx = rt.tick(
                t,
                s.clock() - self.t_start,
                self.frames.buf,
                0,
                np.zeros(0),
                np.zeros(0),
                False,
                self.row,
            )
            self.frames.send(tx)
        finally:
            s.event(t, "exception", self.summary.exception)


class EmgWatch:
    """Says when a live sEMG source falls silent for ``stale_s`` and when it comes back."""

    def __init__(self, session, p: Prepared):
        self.s = session
        sc = p.scenario
        self.stale = float(sc.raw["emg"]["stale_s"]) if sc.has_emg else math.inf
        self.last = 0.0
        self.silent = False

    def saw(self, t: float, n: int) -> None:
        emg = self.s.emg
        if n:
            self.last = t
            if self.silent:
                self.silent = False
                self.s.event(t, "emg", f"{emg.name}: samples again")
        elif not self.silent and emg.fs and t - self.last > self.stale:
            self.silent = True
            self.s.event(
                t,
                "emg",
                f"{emg.name}: no samples for {self.stale:g} s: "
                "full assistance until they come back",
            )
