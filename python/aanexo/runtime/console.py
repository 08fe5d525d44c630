"""What a session says to the operator on its status stream (stderr): the events as they happen
and, on a terminal, a status line four times a second. Every line goes through a writer thread
of its own, so a slow, stopped or closed stream neither holds up nor breaks the loop or the
stop (a ``| tee`` that Ctrl-C took too only silences the messages)."""

from __future__ import annotations

import threading


class Console:
    """The status stream of a session (``stream``: None says nothing)."""

    def __init__(self, stream):
        self.stream = stream
        self.writer: _Writer | None = None

    def say(self, text: str) -> None:
        """Hand a line to the status stream's writer thread (a slow, stopped or closed stream
        neither holds up nor breaks the loop)."""
        if self.stream is None:
            return
        if self.writer is None:
            self.writer = _Writer(self.stream)
        self.writer.write(text)

    def tty(self) -> bool:
        try:
            return self.stream is not None and self.stream.isatty()
        except (AttributeError, OSError, ValueError):
            return False

    def event(self, t: float, kind: str, text: str) -> None:
        """An event's line (on a terminal, over the status line)."""
        lead, clear = ("\r", "\033[K") if self.tty() else ("", "")
        self.say(f"{lead}[{t:8.3f} s] {kind}: {text}{clear}\n")

    def status_line(self, t, row, col, misses, state, n) -> None:
        """On a terminal: the time, the state, λ, α, the last joint's error and torque, the
        misses so far."""
        if not self.tty():
            return
        j = n
        e = row[col[f"q{j}"]] - row[col[f"q_d{j}"]]
        alpha = row[col["alpha"]]
        self.say(
            f"\r{t:7.2f} s  {state:8s}  lambda {row[col['lambda']]:5.2f}  "
            f"alpha {'  -  ' if alpha != alpha else f'{100 * alpha:5.1f}%'}  "
            f"e{j} {1e3 * e:+7.2f} mrad  tau{j} {row[col[f'tau{j}']]:+6.2f} N m  "
            f"misses {misses}\033[K"
        )

    def clear_line(self) -> None:
        """On a terminal: the status line cleared (the loop is over)."""
        if self.tty():
            self.say("\r\033[K")

    def close(self) -> None:
        """What was said is out (for a second at most)."""
        if self.writer is not None:
            self.writer.close()


class _Writer:
    """Lines for a terminal or a pipe, written by a thread of its own: a reader that stops
    (Ctrl-S, a stalled SSH connection, a paused pager) never holds the loop up; past ``size``
    lines waiting the newest are dropped (and counted); a closed stream only silences it."""

    def __init__(self, stream, size: int = 2000):
        import queue

        self.stream, self.q, self.dropped = stream, queue.Queue(size), 0
        self.full = queue.Full
        self.thread = threading.Thread(target=self._run, daemon=True, name="status")
        self.thread.start()

    def write(self, text: str) -> None:
        try:
            self.q.put_nowait(text)
        except self.full:
            self.dropped += 1

    def _run(self) -> None:
        while (text := self.q.get()) is not None:
            try:
                self.stream.write(text)
                self.stream.flush()
            except (OSError, ValueError):
                return

    def close(self, timeout: float = 1.0) -> None:
        """Let what is queued out, for ``timeout`` s at most (then the thread is left behind:
        a daemon, it ends with the process)."""
        try:
            self.q.put(None, timeout=timeout)
        except self.full:
            return
        self.thread.join(timeout)
