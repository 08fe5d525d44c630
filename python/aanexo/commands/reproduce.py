"""``aanexo reproduce``: every experiment of the paper, its figures and the report."""

from __future__ import annotations

import argparse

from aanexo.commands._common import UsageError


def reproduce(args: argparse.Namespace) -> int:
    from aanexo import report  # the paper's report loads only for reproduce

    runs = report.ROBUSTNESS_RUNS if args.robustness_runs is None else args.robustness_runs
    if runs < 0:
        raise UsageError(f"--robustness-runs: expected 0 or more, got {runs}")
    path = report.reproduce(args.out, progress=not args.quiet, robustness_runs=runs)
    print(f"wrote {path} (metrics.json, figures/ and runs/ beside it)")
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "reproduce",
        help="run every paper scenario; write report.md, metrics.json, figures/",
    )
    p.add_argument("--out", default="results", metavar="DIR", help="folder (default: results)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    p.add_argument(
        "--robustness-runs",
        type=int,
        default=None,  # aanexo.report.ROBUSTNESS_RUNS, which the help gives (a test checks it)
        metavar="N",
        help="random plants for the robustness section (default: 200; 1000 for the bundled "
        "study's full set; 0 leaves it out)",
    )
    p.set_defaults(func=reproduce)
