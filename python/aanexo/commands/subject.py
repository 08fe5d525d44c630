"""``aanexo subject``: one subject over their sessions — the progress report, and the sessions
of a virtual subject to try it on."""

from __future__ import annotations

import argparse
import sys
from datetime import UTC, datetime

from aanexo.commands._common import UsageError, add_set_option, overrides

REPORT_HELP = """Is the patient getting better? Read one subject's session logs (.mcap files from
`aanexo run --subject`, or folders of them, read whole) and write DIR/report.md and a
self-contained DIR/report.html: per session and as a trend over the dates, the robot's help
(its share of the work, its support torque, λ), the person's own torque and effort, the range of
motion, the tracking error, movement smoothness (SPARC, LDLJ), time in session, the stops and
the sEMG quality; what changed since the first session and since the previous one, against the
session-to-session noise. The per-session table as DIR/sessions.csv and .parquet (one row a
movement: movements.csv, .parquet), the trends as DIR/trend.json, the figures in DIR/figures/.
Sessions of another subject are refused, naming them (docs/progress.md)."""

SIMULATE_HELP = """Write the session logs of a virtual subject: the bundled virtual-subject
scenario (the paper's elbow exercise with the person's own elbow torque, human.gain N·m at full
effort) through the runtime on the rig's simulated motors in lock-step, one session a gain,
--every days apart, each recorded as `aanexo run --subject` records it (a second or two each).
A person who gets stronger: rising gains (the default); one who does not: one gain repeated
(each session's sEMG is drawn with its own seed). With --capabilities, a virtual patient
instead (the virtual-person scenario: a simulated person who tracks the exercise, their
forearm on the robot, docs/persons.md), one session a capability."""


def report(args: argparse.Namespace) -> int:
    from aanexo.progress.report import report
    from aanexo.progress.series import HEADLINE
    from aanexo.progress.text import summary

    say = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    w = report(args.sessions, args.out, subject=args.subject, progress=say)
    since_first, since_prev = summary(w.sessions, w.trends)
    print(f"subject {w.sessions[0].subject_id}, {len(w.sessions)} sessions:")
    print(f"  {since_first[0]}")
    for line in since_first[1:]:
        if any(_said(k, line) for k in HEADLINE):
            print(f"    {line}")
    if since_prev:
        print(f"  {since_prev[0]}")
        for line in since_prev[1:]:
            print(f"    {line}")
    print(
        f"wrote {w.out}/: report.md, report.html, {', '.join(p.name for p in w.tables)}, "
        f"trend.json, figures/ ({len(w.figures)})"
    )
    return 0


def _said(key: str, line: str) -> bool:
    from aanexo.progress.series import METRICS

    m = next(x for x in METRICS if x.key == key)
    return line.lower().startswith(m.label.lower())


def simulate(args: argparse.Namespace) -> int:
    from aanexo.progress import virtual

    if args.capabilities is not None:
        option, text, level = "--capabilities", args.capabilities, "person.capability"
    else:
        option, text, level = "--gains", args.gains, "human.gain"
    try:
        gains = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"{option}: expected numbers separated by commas, got {text!r}") from None
    if not gains:
        raise UsageError(f"{option}: expected at least one value")
    if level == "human.gain" and any(g < 0 for g in gains):
        raise UsageError(f"--gains: a gain is N·m at full effort, >= 0, got {text!r}")
    if level == "person.capability" and any(not 0 <= g <= 1 for g in gains):
        raise UsageError(f"--capabilities: each in 0..1 (0 paralysed, 1 healthy), got {text!r}")
    try:
        start = datetime.fromisoformat(args.start)
    except ValueError:
        raise UsageError(
            f"--start: expected a date such as 2025-01-06 (or 2025-01-06T09:00), got {args.start!r}"
        ) from None
    if start.tzinfo is None:
        start = start.replace(tzinfo=UTC)
    if not args.every >= 0:
        raise UsageError(f"--every: expected days >= 0, got {args.every}")
    say = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    paths = virtual.subject(
        args.out,
        subject_id=args.id,
        gains=gains,
        seed=args.seed,
        start=start,
        every_days=args.every,
        progress=say,
        overrides=overrides(args.set),
        level=level,
    )
    print(f"wrote {len(paths)} session logs of subject {args.id} in {args.out}/")
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "subject",
        help="one subject over their sessions: the progress report, virtual sessions",
    )
    s = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    r = s.add_parser(
        "report",
        help="is the patient getting better? trends over one subject's session logs",
        description=REPORT_HELP,
    )
    r.add_argument(
        "sessions", nargs="+", metavar="SESSION", help="a session log (.mcap) or a folder of them"
    )
    r.add_argument("--out", required=True, metavar="DIR", help="folder for the report")
    r.add_argument(
        "--subject",
        metavar="ID",
        help="whose sessions these must be (default: the subject of most of them)",
    )
    r.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    r.set_defaults(func=report)
    v = s.add_parser(
        "simulate",
        help="session logs of a virtual subject (lock-step, simulated motors)",
        description=SIMULATE_HELP,
    )
    v.add_argument("out", metavar="DIR", help="folder for the session logs")
    v.add_argument("--id", default="V01", help="the subject's id (default: V01)")
    v.add_argument(
        "--gains",
        default="0.2,0.45,0.7,0.95,1.2,1.45",
        metavar="G1,G2,...",
        help="human.gain of each session, N·m at full effort (default: 0.2,0.45,...,1.45)",
    )
    v.add_argument(
        "--capabilities",
        metavar="C1,C2,...",
        help="instead: a simulated person (the virtual-person scenario, docs/persons.md) of "
        "each capability 0..1, e.g. 0.15,0.25,...,0.65",
    )
    v.add_argument("--seed", type=int, default=0, help="session k's sEMG seed is SEED + k")
    v.add_argument("--start", default="2025-01-06T09:00", help="the first session's date")
    v.add_argument("--every", type=float, default=7.0, metavar="DAYS", help="days between them")
    add_set_option(v)
    v.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    v.set_defaults(func=simulate)
