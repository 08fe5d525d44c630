"""Running a study: one run, batches of runs, on local processes or a Dask cluster, with the
results written as Parquet as batches finish (``docs/study.md``).

The output folder::

    DIR/study.toml           the study file, as given
    DIR/study.json           its digest, run count and aanexo version (checked by --resume)
    DIR/runs/part-*.parquet  one row per run: parameters, metrics, pass/fail, wall time
    DIR/envelope/part-*.parquet  per run, joint and time bin: min and max of error and torque
    DIR/series/run-N.parquet the decimated time series of chosen runs and of every failure

A batch's envelope part is written before its runs part and each through a temporary name and
a rename, so a study stopped or killed at any moment holds whole batches only; ``--resume``
removes envelope parts whose runs part never came and does every run not yet in ``runs/``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aanexo.study.spec import Study, StudyError

RUNS, ENVELOPE, SERIES = "runs", "envelope", "series"


@dataclass
class Task:
    """What a worker needs for one run: everything travels by value (a few hundred bytes)."""

    run_id: int
    overrides: dict[str, Any]
    keep_series: bool
    #: The run's value of each of the study's parameter columns.
    parameters: dict[str, Any] = field(default_factory=dict)


@dataclass
class Batch:
    """Runs sent to one worker at a time, with the study's text to rebuild it there."""

    study_text: str
    study_source: str
    base_dir: str
    tasks: list[Task]


def run_one(study: Study, task: Task) -> dict[str, Any]:
    """One run: its result row, its envelope and (if kept) its decimated series."""
    from aanexo.sim import simulate

    row: dict[str, Any] = {"run_id": task.run_id, "grid": task.run_id // study.runs}
    row["draw"] = task.run_id % study.runs
    for key in study.parameter_keys:
        row[key] = task.parameters.get(key)
    t0 = time.perf_counter()
    try:
        r = simulate(study.scenario_for(task.overrides))
    except Exception as e:  # noqa: BLE001 - a run that fails is a result, not the study's end
        row.update(error=f"{type(e).__name__}: {e}", passed=False, wall_time_s=0.0)
        return {"row": row, "envelope": None, "series": None}
    wall = time.perf_counter() - t0
    m = r.metrics  # simulate's ranges: the criteria need nothing recomputed
    lo = {"error": np.array(m["error_min"]), "torque": np.array(m["torque_min"])}
    hi = {"error": np.array(m["error_max"]), "torque": np.array(m["torque_max"])}
    fails = []
    for c in study.criteria:
        why = c.check(lo[c.metric], hi[c.metric])
        row[f"pass_{c.name}"] = not why
        if why:
            fails.append(why)
    row.update(flatten(r.metrics))
    row["max_abs_error"] = float(max(-lo["error"].min(), hi["error"].max()))
    row["max_abs_torque"] = float(max(-lo["torque"].min(), hi["torque"].max()))
    row.update(passed=not fails, failed=" | ".join(fails), error="", wall_time_s=wall)
    keep = task.keep_series or (bool(fails) and study.series_failures)
    return {
        "row": row,
        "envelope": envelope(r.t, r.e, r.tau, study.envelope_s),
        "series": series(r, study.decimate) if keep else None,
    }


def run_batch(batch: Batch) -> list[dict[str, Any]]:
    """A worker's job: the study rebuilt from its text, then each run of the batch."""
    from aanexo.study.spec import parse

    study = parse(batch.study_text, batch.study_source, Path(batch.base_dir))
    out = []
    for task in batch.tasks:
        t0 = time.perf_counter()
        res = run_one(study, task)
        res["row"]["task_time_s"] = time.perf_counter() - t0
        out.append(res)
    return out


def flatten(metrics: dict[str, Any]) -> dict[str, Any]:
    """``simulate``'s metrics as flat columns: a per-joint list becomes ``name_j1`` …; numbers
    become floats, a label (``work_share_source``) stays a string."""
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        if isinstance(v, list):
            out.update({f"{k}_j{j + 1}": None if x is None else float(x) for j, x in enumerate(v)})
        else:
            out[k] = None if v is None else v if isinstance(v, str) else float(v)
    return out


def envelope(t: np.ndarray, e: np.ndarray, tau: np.ndarray, width: float) -> dict[str, np.ndarray]:
    """Per time bin of ``width`` s and joint: min and max of the error and the torque."""
    n = e.shape[1]
    b = np.floor(t / width).astype(np.int64)
    edges = np.flatnonzero(np.diff(b)) + 1
    starts = np.concatenate([[0], edges])
    cols = {
        "e_min": np.minimum.reduceat(e, starts, axis=0),
        "e_max": np.maximum.reduceat(e, starts, axis=0),
        "tau_min": np.minimum.reduceat(tau, starts, axis=0),
        "tau_max": np.maximum.reduceat(tau, starts, axis=0),
    }
    bins = b[starts]
    out = {
        "bin": np.repeat(bins, n),
        "t": np.repeat(bins * width, n),
        "joint": np.tile(np.arange(1, n + 1), len(bins)),
    }
    out.update({k: v.reshape(-1) for k, v in cols.items()})
    return out


def series(r, every: int) -> dict[str, np.ndarray]:
    """Every ``every``-th tick of a run: time, per joint q, q_d, e, τ; α, λ, the flags."""
    sl = slice(None, None, every)
    out = {"t": r.t[sl]}
    for name, arr in (("q", r.q), ("q_d", r.q_d), ("e", r.e), ("tau", r.tau)):
        out.update({f"{name}_j{j + 1}": arr[sl, j] for j in range(arr.shape[1])})
    out.update(alpha=r.alpha[sl], lam=r.lam[sl], flags=r.flags[sl].astype(np.int64))
    return out


# --- the output folder -------------------------------------------------------------------


def _write(path: Path, columns: dict[str, Any] | list[dict[str, Any]]) -> None:
    """A Parquet file through a temporary name (``_`` files are not part of the dataset)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if isinstance(columns, list):
        # Every key of every row (a run that raised has no metrics; pyarrow would take the
        # first row's keys for all of them).
        keys = list(dict.fromkeys(k for row in columns for k in row))
        table = pa.Table.from_pylist([{k: row.get(k) for k in keys} for row in columns])
    else:
        table = pa.table(columns)
    tmp = path.with_name("_" + path.name)
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def done_ids(out: Path) -> set[int]:
    """The runs already in ``out/runs``."""
    import pyarrow.parquet as pq

    ids: set[int] = set()
    for part in sorted((out / RUNS).glob("part-*.parquet")):
        ids.update(pq.read_table(part, columns=["run_id"])["run_id"].to_pylist())
    return ids


def _prepare_out(study: Study, out: Path, resume: bool) -> set[int]:
    """Create or check the output folder; the runs already done."""
    from aanexo import __version__

    meta = {"study": study.name, "digest": study.digest, "runs": study.n_runs}
    meta_path = out / "study.json"
    if meta_path.exists():
        old = json.loads(meta_path.read_text())
        if old.get("digest") != study.digest:
            raise StudyError(
                f"{out}: holds the results of another study ({old.get('study')}, or this one "
                "since edited): use another --out"
            )
        if not resume:
            raise StudyError(f"{out}: holds results of this study: --resume to finish it")
    elif out.exists() and any(out.iterdir()):
        raise StudyError(f"{out}: not empty and not a study's folder: use another --out")
    for sub in (RUNS, ENVELOPE, SERIES):
        (out / sub).mkdir(parents=True, exist_ok=True)
    (out / "study.toml").write_text(study.text, encoding="utf-8")
    meta = {**meta, "base_dir": str(study.base_dir), "aanexo": __version__}
    meta_path.write_text(json.dumps(meta, indent=1))
    done = done_ids(out)
    # A kill between a batch's envelope part and its runs part: the envelope goes, the runs redo.
    committed = {p.name for p in (out / RUNS).glob("part-*.parquet")}
    for part in (out / ENVELOPE).glob("part-*.parquet"):
        if part.name not in committed:
            part.unlink()
    for tmp in out.glob("*/_*"):
        tmp.unlink()
    return done


def _commit(out: Path, results: list[dict[str, Any]]) -> None:
    ids = [r["row"]["run_id"] for r in results]
    name = f"part-{min(ids):07d}-{max(ids):07d}.parquet"
    env = [r for r in results if r["envelope"] is not None]
    if env:
        ids_per_row = [np.full(len(r["envelope"]["bin"]), r["row"]["run_id"]) for r in env]
        cols = {"run_id": np.concatenate(ids_per_row)}
        for k in env[0]["envelope"]:
            cols[k] = np.concatenate([r["envelope"][k] for r in env])
        _write(out / ENVELOPE / name, cols)
    for r in results:
        if r["series"] is not None:
            _write(out / SERIES / f"run-{r['row']['run_id']}.parquet", r["series"])
    _write(out / RUNS / name, [r["row"] for r in results])


# --- execution ---------------------------------------------------------------------------


def batches(study: Study, ids: list[int], workers: int) -> list[Batch]:
    """``ids`` in batches of :func:`batch_sizes`, in order."""
    keep = set(study.series_ids)
    base_dir = str(study.base_dir)
    tasks = [Task(i, study.overrides(i), i in keep, study.parameters(i)) for i in ids]
    out, k = [], 0
    for size in batch_sizes(len(tasks), workers):
        out.append(Batch(study.text, study.source, base_dir, tasks[k : k + size]))
        k += size
    return out


def batch_sizes(n: int, workers: int) -> list[int]:
    """How ``n`` runs go to ``workers``: batches of at most 20 runs (per-batch costs stay small),
    each at most half a worker's share of the runs left, so the batches shrink to single runs at
    the end and the workers finish together (guided scheduling; equal batches left a worker idle
    for up to a whole batch)."""
    sizes = []
    while n > 0:
        size = max(1, min(20, math.ceil(n / (2 * max(1, workers)))))
        sizes.append(size)
        n -= size
    return sizes


def run_study(
    study: Study,
    out: str | Path,
    workers: int | None = None,
    dask: str | None = None,
    resume: bool = False,
    progress: Callable[[int, int, int], None] | None = None,
    check: bool = True,
    meanwhile: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """Run every run not yet in ``out`` (locally on ``workers`` processes, all cores by default;
    or on the Dask scheduler at ``dask``) and write the results. Returns a summary. ``check``:
    :meth:`Study.check` first (skip it only when done already). ``meanwhile`` is called once
    in this process while the workers run their first batches (``aanexo study`` loads the
    report's plotting there); not when the runs are in this process (one worker)."""
    if check:
        study.check()
    out = Path(out)
    done = _prepare_out(study, out, resume)
    todo = [i for i in range(study.n_runs) if i not in done]
    t0 = time.perf_counter()
    workers = workers or os.cpu_count() or 1
    failed = 0
    finished = 0
    if todo:
        jobs = batches(study, todo, workers)
        for results in _execute(jobs, workers, dask, meanwhile):
            _commit(out, results)
            finished += len(results)
            failed += sum(not r["row"]["passed"] for r in results)
            if progress:
                progress(finished, len(todo), failed)
    wall = time.perf_counter() - t0
    return {
        "runs": study.n_runs,
        "done_before": len(done),
        "done_now": finished,
        "failed_now": failed,
        "wall_time_s": wall,
        "workers": "dask " + dask if dask else workers,
    }


def _execute(
    jobs: list[Batch], workers: int, dask: str | None, meanwhile: Callable[[], None] | None
) -> Iterable[list[dict]]:
    """Each batch's results as it finishes; ``meanwhile()`` once all are handed out."""
    meanwhile = meanwhile or (lambda: None)
    if dask:
        yield from _on_dask(jobs, dask, meanwhile)
    elif workers == 1:
        for job in jobs:
            yield run_batch(job)
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        if multiprocessing.get_start_method() == "fork":
            # What a run loads (the simulator), loaded once before the workers fork rather
            # than in each worker's first run.
            import aanexo.sim  # noqa: F401

        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run_batch, job) for job in jobs]
            try:
                meanwhile()  # the workers are forked by now: nothing it loads is copied
                for f in as_completed(futures):
                    yield f.result()
            except BaseException:
                for f in futures:
                    f.cancel()
                raise


def _on_dask(
    jobs: list[Batch], address: str, meanwhile: Callable[[], None]
) -> Iterable[list[dict]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise StudyError(
            "--dask: needs the dask distributed package (pip install 'aanexo[dask]')"
        ) from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError) as e:
        raise StudyError(f"--dask {address}: no scheduler answered ({e})") from None
    try:
        futures = client.map(run_batch, jobs, pure=False)
        meanwhile()
        for _, results in as_completed(futures, with_results=True):
            yield results
    finally:
        client.close()


def progress_line(name: str, stream=sys.stderr) -> Callable[[int, int, int], None]:
    """``name [#####.....] 420/1000 runs  8.1 runs/s  71 s left  3 outside a bound`` on one line (a
    terminal), or a line every tenth of the way (a log file)."""
    start = time.perf_counter()
    tty = hasattr(stream, "isatty") and stream.isatty()
    shown = [-1]

    def show(done: int, total: int, failed: int) -> None:
        tenth = 10 * done // total
        if not tty and tenth == shown[0] and done < total:
            return
        shown[0] = tenth
        el = time.perf_counter() - start
        rate = done / el if el > 0 else 0.0
        left = (total - done) / rate if rate > 0 else math.inf
        n = 30 * done // total
        cr = "\r" if tty else ""
        stream.write(
            f"{cr}{name} [{'#' * n}{'.' * (30 - n)}] {done}/{total} runs "
            f"{rate:5.1f} runs/s {left:6.0f} s left {failed} outside a bound"
            + ("\n" if done == total or not tty else "")
        )
        stream.flush()

    return show
