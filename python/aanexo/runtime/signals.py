"""The operator's stops from outside the loop: SIGINT (Ctrl-C), SIGTERM, SIGHUP and SIGQUIT, and
``q`` then Enter on a terminal. Each only appends a stop request (cause, index) to a list that
the next tick hands to the supervisor, which decides what the stop is."""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable

from aanexo.runtime.exits import CAUSE_TERM, CAUSE_USER

STOP_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")


def stop_request(signum: int) -> tuple[int, int]:
    """The stop request a signal makes: Ctrl-C the user's, any other a termination naming it."""
    if signum == signal.SIGINT:
        return (CAUSE_USER, -1)
    return (CAUSE_TERM, int(signum))


def install(handler: Callable) -> dict:
    """``handler`` for every stop signal (only the main thread can); returns the old handlers
    for :func:`restore`."""
    old = {}
    if threading.current_thread() is threading.main_thread():
        for name in STOP_SIGNALS:
            sig = getattr(signal, name, None)
            if sig is not None:
                old[sig] = signal.signal(sig, handler)
    return old


def restore(old: dict) -> None:
    for sig, h in old.items():
        signal.signal(sig, h)


def watch_keys(requests: list[tuple[int, int]]) -> None:
    """On a terminal, a thread that appends the user's stop to ``requests`` at ``q`` then
    Enter (category 1)."""
    if sys.stdin is not None and sys.stdin.isatty():
        threading.Thread(target=_keys, args=(requests,), daemon=True).start()


def _keys(requests: list[tuple[int, int]]) -> None:
    """``q`` then Enter stops (category 1)."""
    try:
        for line in sys.stdin:
            if line.strip().lower() == "q":
                requests.append((CAUSE_USER, -1))
                return
    except (OSError, ValueError):
        return
