"""The loop's pacer: fixed-rate deadlines on the monotonic clock, absolute (no drift), a sleep
then a short spin before each; the ticks an overrun swallowed are skipped, not bunched."""

from __future__ import annotations

import time
from collections.abc import Callable

#: The pacer spins (rather than sleeps) this long before each deadline, s.
SPIN_S = 3e-4


class Pacer:
    """Fixed-rate deadlines on a clock: absolute (no drift), a sleep then a short spin before
    each; a tick that overran its next deadline skips the ticks it swallowed."""

    def __init__(self, clock: Callable[[], float], start: float, period: float):
        self.clock, self.start, self.period = clock, start, period
        self.k = 0  # deadlines, skipped ones included

    @property
    def deadline(self) -> float:
        return self.start + self.k * self.period

    @property
    def t(self) -> float:
        """The tick's place on the schedule (session time)."""
        return self.k * self.period

    def wait(self) -> float:
        """Sleep, then spin, to the deadline; returns when the tick began."""
        deadline = self.deadline
        now = self.clock()
        if now < deadline - SPIN_S:
            time.sleep(deadline - SPIN_S - now)
        while self.clock() < deadline:
            time.sleep(0)  # spin, but let other threads take the GIL
        return self.clock()

    def advance(self) -> int:
        """On to the next deadline; returns how many were skipped (missed)."""
        self.k += 1
        behind = int((self.clock() - self.start) / self.period) - self.k
        if behind > 0:
            self.k += behind
            return behind
        return 0
