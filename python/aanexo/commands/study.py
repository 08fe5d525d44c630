"""``aanexo study``: run a study file locally or on a Dask cluster; re-do one run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from aanexo.commands._common import save_run
from aanexo.study import load, report, run_study
from aanexo.study.execute import progress_line
from aanexo.study.report import preload
from aanexo.study.spec import BUNDLED_STUDIES, StudyError

HELP = """Run every run of a study file or bundled study (docs/study.md) and write
DIR/runs/*.parquet (one row per run: parameters, metrics, pass/fail, wall time),
DIR/envelope/, DIR/series/, and the report (DIR/report.md, DIR/summary.json, DIR/figures/).
Runs go to all cores by default, or to a running Dask scheduler (--dask tcp://HOST:PORT). A
study stopped or killed keeps the runs it finished; --resume does only what is missing (and
with nothing missing, re-makes the report). --run ID re-does one run and writes it as `aanexo
simulate` would."""


def study(args: argparse.Namespace) -> int:
    s = load(args.study)
    out = Path(args.out)
    if args.run is not None:
        ov = s.overrides(args.run)
        print(f"run {args.run} of {s.n_runs}: " + ", ".join(f"{k} = {v!r}" for k, v in ov.items()))
        save_run(s.scenario(args.run), out, args.quiet, args.no_plots)
        return 0
    if args.workers is not None and args.workers < 1:
        raise StudyError(f"--workers: expected at least 1, got {args.workers}")
    s.check()  # before anything is said or written
    where = f"Dask at {args.dask}" if args.dask else f"{args.workers or 'all'} local workers"
    print(f"{s.name}: {s.n_runs} runs of {s.base.name} on {where}", file=sys.stderr)
    summary = run_study(
        s,
        out,
        workers=args.workers,
        dask=args.dask,
        resume=args.resume,
        check=False,
        progress=None if args.quiet else progress_line(s.name),
        meanwhile=preload,
    )
    path = report(out)
    print(
        f"{summary['done_now']} runs done now ({summary['done_before']} before) in "
        f"{summary['wall_time_s']:.1f} s; wrote {path}"
    )
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "study",
        help="Monte-Carlo robustness, sweeps and cohorts: many runs, Parquet results, a report",
        description=HELP,
    )
    p.add_argument(
        "study",
        metavar="STUDY",
        help=f"a study file (.toml) or a bundled study: {', '.join(BUNDLED_STUDIES)}",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    p.add_argument("--workers", type=int, metavar="N", help="local processes (default: all cores)")
    p.add_argument("--dask", metavar="ADDRESS", help="a Dask scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--resume", action="store_true", help="finish a study stopped before its end")
    p.add_argument("--run", type=int, metavar="ID", help="re-do one run into DIR, as `simulate`")
    p.add_argument("--no-plots", action="store_true", help="with --run: skip the figures")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=study)
