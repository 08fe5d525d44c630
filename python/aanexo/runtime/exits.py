"""How a session ends, as the Python side sees it: the exit statuses of ``aanexo run``
(docs/runtime.md, "Exit statuses"), the causes it asks the supervisor to stop for (Ctrl-C or
``q``, a signal, a log that cannot be written, an exception in the loop), and the rule that turns
the supervisor's cause and the shutdown's confirmations into the exit status."""

from __future__ import annotations

# The exit statuses of `aanexo run` (docs/runtime.md, "Exit statuses").
EXIT_END = 0  # the trajectory (or --duration) ended; controlled stop
EXIT_BAD_INPUT = 2  # a bad file or argument, or a refused start: no torque was ever sent
EXIT_STOPPED = 3  # a category-1 stop before the end (Ctrl-C, q, a signal, a soft limit, ...)
EXIT_FAULT = 4  # a category-0 stop (lost feedback, a motor error, a hard limit, NaN, a stall, ...)
EXIT_UNCONFIRMED = 5  # otherwise 0 or 3, but a motor did not confirm its shutdown (0x80)

CAUSE_USER, CAUSE_TERM, CAUSE_LOG, CAUSE_EXCEPTION = 2, 3, 7, 15


def exit_status(rt, unconfirmed: list[int]) -> int:
    """The exit status of a session whose runtime ``rt`` stopped with its cause, and whose
    shutdown left ``unconfirmed`` motors (1-based) without a confirmed 0x80."""
    code, _, cat, _ = rt.cause
    return (
        EXIT_FAULT
        if cat == 0
        else EXIT_BAD_INPUT  # stopped before any torque went out
        if code and not rt.torque_sent
        else EXIT_UNCONFIRMED
        if unconfirmed
        else EXIT_END
        if code == 1
        else EXIT_STOPPED
    )
