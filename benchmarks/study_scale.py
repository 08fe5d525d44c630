"""A study at scale on this machine: N runs of ``paper-smc`` (90 s each) with random plants
(every link's mass, COM and inertia within ±20 %), done three ways:

1. one after another in one process (``run_one`` in a loop): the reference;
2. ``aanexo study`` locally with 2 worker processes;
3. ``aanexo study --dask`` on a two-worker Dask cluster on loopback (a ``dask scheduler`` and two
   ``dask worker`` processes, one thread each, started and stopped here).

Reports the wall time of each, the speed-up over one-by-one, and the overhead per run:
``(workers × wall − Σ run time) / Σ run time``, where a run's time is measured inside its worker
(simulation, metrics, envelope) — so the overhead is everything else: starting the workers,
scheduling, serialising, writing the Parquet results.

Run: ``python benchmarks/study_scale.py [--runs 1000]``. Results go in benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from aanexo.study import parse, run_study
from aanexo.study.cluster import local_cluster
from aanexo.study.execute import Task, run_one
from aanexo.study.report import load_results

STUDY = """
[study]
name = "scale"
scenario = "paper-smc"
runs = {runs}
seed = 1

[plant]
rho = 0.2
"""


def overhead(out: Path, wall: float, workers: int) -> tuple[float, float]:
    _, runs, _ = load_results(out)
    busy = float(np.sum(runs["task_time_s"]))
    return (workers * wall - busy) / busy, busy / len(runs["run_id"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    args = ap.parse_args()
    study = parse(STUDY.format(runs=args.runs), "scale.toml")
    study.check()
    print(f"{args.runs} runs of paper-smc, 90 s each, random plants; {os.cpu_count()} CPUs")

    t0 = time.perf_counter()
    for i in range(study.n_runs):
        run_one(study, Task(i, study.overrides(i), False))
    serial = time.perf_counter() - t0
    print(f"one by one, one process: {serial:.1f} s ({serial / args.runs * 1e3:.0f} ms a run)")

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        run_study(study, Path(d) / "local", workers=2)
        local = time.perf_counter() - t0
        oh, per = overhead(Path(d) / "local", local, 2)
        print(
            f"aanexo study, 2 local workers: {local:.1f} s, {serial / local:.2f}x one by one; "
            f"overhead {100 * oh:.1f} % of a run ({per * 1e3:.0f} ms a run in a worker)"
        )
        with local_cluster(2) as address:
            t0 = time.perf_counter()
            run_study(study, Path(d) / "dask", dask=address)
            dask = time.perf_counter() - t0
        oh, per = overhead(Path(d) / "dask", dask, 2)
        print(
            f"aanexo study --dask, 2 workers: {dask:.1f} s, {serial / dask:.2f}x one by one; "
            f"overhead {100 * oh:.1f} % of a run ({per * 1e3:.0f} ms a run in a worker)"
        )


if __name__ == "__main__":
    main()
