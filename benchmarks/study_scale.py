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

``--overhead`` measures instead the issue's two costs of a study:

- per run: a plain ``simulate()`` of a run's scenario beside everything a study does for that run
  (``run_one``: the scenario with its plant, ``simulate``, the criteria, the row, the envelope;
  its result pickled and unpickled, as it crosses from a worker; its share of a 20-run batch's
  Parquet writes), in one process, in pairs on the same plant taken in alternating order; the
  median of the pairs' ratios;
- fixed: ``aanexo study``'s steps (check, run, report) in a fresh process for ``--runs`` runs of
  one simulated second on two workers, less the runs themselves (runs × the median run in a
  worker / workers): checking, starting the workers (what they load), the last batches, the
  report. Best of ``--repeats``.

Run: ``python benchmarks/study_scale.py [--runs 1000]`` or
``python benchmarks/study_scale.py --overhead [--runs 40] [--pairs 12] [--repeats 3]``.
Results go in benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from aanexo.sim import simulate
from aanexo.study import parse, run_study
from aanexo.study.cluster import local_cluster
from aanexo.study.execute import Task, _commit, run_one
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
SHORT = """
[study.set]
"scenario.duration" = 1.0
"""


def overhead(out: Path, wall: float, workers: int) -> tuple[float, float]:
    _, runs, _ = load_results(out)
    busy = float(np.sum(runs["task_time_s"]))
    return (workers * wall - busy) / busy, busy / len(runs["run_id"])


def per_run(study, pairs: int) -> tuple[float, float, float, float]:
    """Median ``simulate()`` time, median time of a study's run, the median of their ratios
    (each pair on the same plant), and a run's share of a batch's Parquet writes."""

    def sim_time(i: int) -> float:
        sc = study.scenario_for(study.overrides(i))  # the study builds it: on its side
        t0 = time.perf_counter()
        simulate(sc)
        return time.perf_counter() - t0

    def study_time(i: int) -> tuple[float, dict]:
        # What a worker does for a run, and the trip of its result to the study's process.
        t0 = time.perf_counter()
        res = pickle.loads(pickle.dumps(run_one(study, Task(i, study.overrides(i), False))))
        return time.perf_counter() - t0, res

    sim_time(0), study_time(0)  # imports and first calls out of the way
    sims, ones, results = [], [], []
    for k in range(pairs):
        i = k % study.n_runs
        if k % 2:  # alternate the order: the machine's drift falls on both sides
            a = sim_time(i)
            b, res = study_time(i)
        else:
            b, res = study_time(i)
            a = sim_time(i)
        sims.append(a)
        ones.append(b)
        results.append(res)
    # The study's process writes a batch's rows and envelopes (20 runs a batch at scale).
    batch = [{**r, "row": {**r["row"], "run_id": k}} for k, r in enumerate((results * 20)[:20])]
    writes = []
    for _ in range(3):  # the first imports pyarrow
        with tempfile.TemporaryDirectory() as d:
            for sub in ("runs", "envelope", "series"):
                (Path(d) / sub).mkdir()
            t0 = time.perf_counter()
            _commit(Path(d), batch)
            writes.append((time.perf_counter() - t0) / len(batch))
    write = min(writes[1:])
    sim_s, one_s = float(np.median(sims)), float(np.median(ones)) + write
    ratio = float(np.median(np.array(ones) / np.array(sims))) + write / sim_s
    return sim_s, one_s, ratio, write


#: ``aanexo study``'s steps (``aanexo.commands.study``) in a fresh process, timed.
PHASES = """
import json, sys, time
t0 = time.perf_counter()
from aanexo.study import parse, report, run_study
from aanexo.study.report import preload
t1 = time.perf_counter()
s = parse(sys.argv[1], "scale.toml")
s.check()
t2 = time.perf_counter()
run_study(s, sys.argv[2], workers=int(sys.argv[3]), check=False, meanwhile=preload)
t3 = time.perf_counter()
report(sys.argv[2])
t4 = time.perf_counter()
print(json.dumps({"import": t1 - t0, "check": t2 - t1, "run": t3 - t2, "report": t4 - t3}))
"""


def fixed_cost(runs: int, workers: int) -> dict[str, float]:
    """``aanexo study`` of ``runs`` one-second runs in a fresh process: its steps' times, the
    median run in a worker, and the start-up: the run step less ``runs`` × that median /
    ``workers`` (the median, so a worker's first run, which loads what a run needs, counts as
    start-up). Short runs, so what is left is what a study costs whatever its runs: the host
    slowing the workers (this VM's, at times, by 2x) barely shows in it."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out"
        text = STUDY.format(runs=runs) + SHORT
        cmd = [sys.executable, "-c", PHASES, text, str(out), str(workers)]
        t = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        _, table, _ = load_results(out)
    t["task"] = float(np.median(table["task_time_s"]))
    t["start"] = t["run"] - runs * t["task"] / workers
    t["fixed"] = t["check"] + t["start"] + t["report"]
    return t


def overhead_mode(runs: int, pairs: int, repeats: int, workers: int = 2) -> None:
    study = parse(STUDY.format(runs=runs), "scale.toml")
    print(f"paper-smc (90 s) with random plants; {os.cpu_count()} CPUs")
    sim_s, one_s, ratio, write = per_run(study, pairs)
    print(f"simulate(), one process: {sim_s * 1e3:6.1f} ms a run (median of {pairs})")
    print(
        f"a study's run, same plant: {one_s * 1e3:6.1f} ms (run_one and its pickling "
        f"{(one_s - write) * 1e3:.1f}, its share of the Parquet writes {write * 1e3:.2f})"
    )
    print(f"ratio (median of the pairs): {ratio:.3f}  (target ≤ 1.05)")
    t = min((fixed_cost(runs, workers) for _ in range(repeats)), key=lambda t: t["fixed"])
    print(
        f"aanexo study of {runs} 1-s runs on {workers} workers, fresh process (best of "
        f"{repeats}): import {t['import']:.2f} s, check {t['check']:.2f}, run {t['run']:.2f} "
        f"(a run {t['task'] * 1e3:.1f} ms), report {t['report']:.2f}"
    )
    print(
        f"fixed cost: check {t['check']:.2f} + start-up {t['start']:.2f} + report "
        f"{t['report']:.2f} = {t['fixed']:.2f} s  (target ≤ 1 s)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=None, help="1000; 40 with --overhead")
    ap.add_argument("--overhead", action="store_true", help="per-run and fixed cost only")
    ap.add_argument("--pairs", type=int, default=12, help="with --overhead")
    ap.add_argument("--repeats", type=int, default=3, help="with --overhead: studies, best of")
    args = ap.parse_args()
    if args.overhead:
        overhead_mode(args.runs or 40, args.pairs, args.repeats)
        return
    args.runs = args.runs or 1000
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
