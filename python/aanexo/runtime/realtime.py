"""The conditions the loop runs in, set before the first tick and undone after the last: the
garbage collector off, the GIL's switch interval at 0.1 ms (the log writer's thread never holds
the loop up for long) and, unless ``--no-rt``, the operating system's real-time set-up —
SCHED_FIFO, one CPU, locked memory — where permitted (a warning where not)."""

from __future__ import annotations

import gc
import os
import sys


class LoopConditions:
    """:meth:`enter` before the loop, :meth:`leave` after it (``realtime``: the OS set-up too)."""

    def __init__(self, realtime: bool):
        self.realtime = realtime

    def enter(self) -> list[str]:
        """Set the conditions; returns the warnings for what was not permitted."""
        self.gc_was = gc.isenabled()
        gc.disable()
        self.old_switch = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        return _set_realtime() if self.realtime else []

    def leave(self) -> None:
        if self.realtime:
            _restore_scheduler()
        sys.setswitchinterval(self.old_switch)
        if self.gc_was:
            gc.enable()


def _set_realtime() -> list[str]:
    """SCHED_FIFO, one CPU, locked memory where permitted; the warnings where not."""
    notes = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    except (OSError, AttributeError) as e:
        notes.append(f"no SCHED_FIFO ({getattr(e, 'strerror', e)}): expect more jitter")
    try:
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})
    except (OSError, AttributeError) as e:
        notes.append(f"no CPU affinity ({getattr(e, 'strerror', e)})")
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(1 | 2) != 0:  # MCL_CURRENT | MCL_FUTURE
            notes.append(f"memory not locked ({os.strerror(ctypes.get_errno())})")
    except (OSError, AttributeError) as e:
        notes.append(f"memory not locked ({e})")
    return notes


def _restore_scheduler() -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    except (OSError, AttributeError):
        pass
