"""``aanexo simulate``: run one closed-loop scenario and write its results."""

from __future__ import annotations

import argparse
from pathlib import Path

from aanexo.commands._common import add_set_option, overrides, save_run
from aanexo.scenario import Scenario


def simulate(args: argparse.Namespace) -> int:
    sc = Scenario.load(args.scenario)
    if args.set:
        sc = sc.with_overrides(overrides(args.set))
    save_run(sc, Path(args.out), args.quiet, args.no_plots)
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="run one closed-loop scenario",
        description="Run a scenario (a .toml file or a bundled name: paper-smc, paper-aan-s1 ... "
        "paper-aan-s4) and write NAME.npz (every array), NAME.csv (per tick), the figures, and "
        "its metrics into DIR/metrics.json.",
    )
    p.add_argument("scenario", metavar="SCENARIO", help="a scenario .toml or a bundled name")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    add_set_option(p)
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=simulate)
