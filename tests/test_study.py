"""Studies: study files (every axis type, errors before any run), reproducible runs, local and
Dask execution giving the same results, a killed study resumed, the report."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from aanexo.cli import main
from aanexo.model import Model
from aanexo.report.experiments import clopper_pearson
from aanexo.study import StudyError, parse, report, run_study
from aanexo.study.execute import Task, batch_sizes, done_ids, run_one
from aanexo.study.report import load_results, wilson

SHORT = '{ "scenario.duration" = 2.0 }'
STUDY = f"""
[study]
name = "small"
scenario = "paper-smc"
runs = 3
seed = 7
set = {SHORT}

[[grid]]
key = "controller.theta"
values = [0.5, 2.0]

[[random]]
key = "disturbance.0.amplitude"
dist = "uniform"
low = 0.25
high = 1.0

[plant]
rho = 0.2

[output]
series = [1]
"""


def study(text: str = STUDY, tmp: Path | None = None):
    return parse(text, "study.toml", tmp or Path.cwd())


def comparable(out: Path) -> dict:
    """A study's results without what depends on the machine (times)."""
    _, runs, _ = load_results(out)
    return {k: v for k, v in runs.items() if not k.endswith("time_s")}


def assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k]), k


# --- study files -------------------------------------------------------------------------


def test_a_study_expands_into_a_factorial_times_draws_with_common_random_numbers():
    s = study()
    assert s.n_runs == 6 and s.grid_points == 2
    runs = [s.overrides(i) for i in range(s.n_runs)]
    assert [r["controller.theta"] for r in runs] == [0.5] * 3 + [2.0] * 3
    # Draw d is the same at every grid point: a sweep compares like with like.
    for d in range(3):
        a, b = runs[d], runs[3 + d]
        assert a["disturbance.0.amplitude"] == b["disturbance.0.amplitude"]
        assert a["model.seed"] == b["model.seed"]
    amps = [r["disturbance.0.amplitude"] for r in runs[:3]]
    assert len(set(amps)) == 3 and all(0.25 <= x < 1.0 for x in amps)
    assert all(r["scenario.duration"] == 2.0 for r in runs)
    assert all(r["model.uncertainty"] == "parameters" for r in runs)
    assert study().overrides(4) == runs[4]  # from the file and the id alone
    assert s.parameter_keys == ["controller.theta", "disturbance.0.amplitude", "model.seed"]


def test_every_distribution_draws_what_it_says():
    text = """
[study]
scenario = "paper-smc"
runs = 400
[[random]]
key = "controller.theta"
dist = "lognormal"
mean = 0.0
sigma = 0.1
[[random]]
key = "disturbance.0.amplitude"
dist = "normal"
mean = 0.5
sd = 0.05
[[random]]
key = "disturbance.0.period"
dist = "choice"
values = [1.0, 2.0, 4.0]
"""
    s = study(text)
    draws = [s.overrides(i) for i in range(s.n_runs)]
    theta = np.array([d["controller.theta"] for d in draws])
    amp = np.array([d["disturbance.0.amplitude"] for d in draws])
    assert abs(np.log(theta).mean()) < 0.02 and abs(np.log(theta).std() - 0.1) < 0.015
    assert abs(amp.mean() - 0.5) < 0.01 and abs(amp.std() - 0.05) < 0.008
    periods = [d["disturbance.0.period"] for d in draws]
    assert set(periods) == {1.0, 2.0, 4.0} and min(periods.count(p) for p in (1, 2, 4)) > 100


def test_a_plant_draw_is_a_physical_body_within_rho():
    base = Model.paper()
    bad = sorted(s.split(" ")[0] for s in base.unphysical_links())
    assert bad == ["forearm", "shoulder_link_1"]
    for seed in range(20):
        m = base.perturbed(0.2, np.random.default_rng(seed))
        assert m.unphysical_links() == [] and not any("triangle" in w for w in m.validate())
        ratio = m.masses / base.masses
        assert ((ratio >= 0.8) & (ratio <= 1.2)).all()
    a = base.perturbed(0.2, np.random.default_rng(3)).to_toml_string()
    assert a == base.perturbed(0.2, np.random.default_rng(3)).to_toml_string()
    assert base.perturbed(0.0, np.random.default_rng(3)).masses.tolist() == base.masses.tolist()
    with pytest.raises(ValueError, match="rho"):
        base.perturbed(1.5, np.random.default_rng(0))


def test_principal_moments_move_by_at_most_rho():
    import tomllib

    def moments(model):
        out = []
        for link in tomllib.loads(model.to_toml_string())["links"]:
            i = link["inertia"]
            t = np.array(
                [
                    [i["ixx"], i["ixy"], i["ixz"]],
                    [i["ixy"], i["iyy"], i["iyz"]],
                    [i["ixz"], i["iyz"], i["izz"]],
                ]
            )
            out.append(np.linalg.eigvalsh(t))
        return out

    base = Model.paper()
    nominal = moments(base)
    for seed in range(10):
        drawn = moments(base.perturbed(0.2, np.random.default_rng(seed)))
        for k in (1, 2):  # the links whose stated inertia is a physical body's
            r = drawn[k] / nominal[k]
            assert ((r > 0.8 - 1e-9) & (r < 1.2 + 1e-9)).all(), (k, r)


@pytest.mark.parametrize(
    "change, message",
    [
        ('key = "controller.theta"', None),
        ('key = "controller.thetaa"', r"\[\[grid\]\] 1 \(controller.thetaa\): .*no such key"),
        ('key = "nothing.theta"', r"\[\[grid\]\] 1 \(nothing.theta\): .*no \[nothing\]"),
        ('values = ["wide"]', r"\[\[grid\]\] 1 \(controller.theta\): .*expected a number"),
        (
            "values = [-1.0, 2.0]",
            r"\[\[grid\]\] 1 \(controller.theta\): value -1.0: .*must be (finite and )?> 0",
        ),
        ('dist = "gauss"', r"\[\[random\]\] 1 .*dist = uniform \| normal"),
        ("high = 0.1", r"\[\[random\]\] 1 .*expected low < high"),
        ("rho = 1.5", r"plant.rho: expected 0 ≤ rho < 1"),
        ("series = [99]", r"output.series: run 99 not in 0..5"),
        ("[[bogus]]", r"unknown table \[bogus\]"),
    ],
)
def test_a_bad_study_is_an_error_naming_the_axis_before_any_run(change, message):
    key = change.split(" ")[0]
    lines = STUDY.splitlines()
    if change.startswith("[["):
        text = STUDY + change + "\n"
    else:
        # Replace the first line setting that key (the grid's key, values; the random's dist …).
        k = next(i for i, ln in enumerate(lines) if ln.startswith(key + " ="))
        lines[k] = change
        text = "\n".join(lines)
    if message is None:
        study(text).check()
        return
    with pytest.raises(StudyError, match=message):
        study(text).check()


def test_an_inconsistent_draw_is_caught_before_any_run():
    text = STUDY.replace(
        'key = "disturbance.0.amplitude"\ndist = "uniform"\nlow = 0.25\nhigh = 1.0',
        'key = "trajectory.v_max"\ndist = "normal"\nmean = 0.1\nsd = 0.5',
    ).replace("runs = 3", "runs = 40")
    with pytest.raises(StudyError, match=r"\[\[random\]\] 1 \(trajectory.v_max\): value -"):
        study(text).check()


def test_a_bad_study_on_the_command_line_is_exit_2_in_one_line(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(STUDY.replace('"controller.theta"', '"controller.thetaa"'))
    assert main(["study", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "controller.thetaa" in err[0] and "[[grid]] 1" in err[0]
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


# --- running -----------------------------------------------------------------------------


def test_a_run_redone_from_its_id_is_bit_identical_to_the_study(tmp_path):
    s = study(tmp=tmp_path)
    out = tmp_path / "out"
    run_study(s, out, workers=1)
    _, runs, _ = load_results(out)
    for run_id in (1, 4):
        again = run_one(s, Task(run_id, s.overrides(run_id), True, s.parameters(run_id)))
        row = again["row"]
        i = int(np.flatnonzero(runs["run_id"] == run_id)[0])
        for k, v in row.items():
            if not k.endswith("time_s"):
                assert runs[k][i] == v or (v is None and runs[k][i] is None), k
        if run_id == 1:  # kept in series/: the same arrays, bit for bit
            kept = pq.read_table(out / "series" / "run-1.parquet")
            for k, v in again["series"].items():
                assert np.array_equal(kept[k].to_numpy(), v, equal_nan=True), k
    assert sorted(done_ids(out)) == list(range(6))


def test_a_study_killed_half_way_and_resumed_has_every_run_exactly_once(tmp_path):
    p = tmp_path / "s.toml"
    # 30 runs of 30 s (a tenth of a second or more each: the kill lands while batches of up
    # to 8 runs are still going, however fast the machine).
    text = STUDY.replace("runs = 3", "runs = 15").replace(SHORT, SHORT.replace("2.0", "30.0"))
    p.write_text(text)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "aanexo.cli", "study", str(p), "--out", str(out), "-q"]
    proc = subprocess.Popen(cmd + ["--workers", "2"], start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            parts = list((out / "runs").glob("part-*.parquet")) if (out / "runs").exists() else []
            if len(parts) >= 2 or proc.poll() is not None:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)  # the study and its workers, mid-run
    finally:
        proc.wait(timeout=30)
    first = done_ids(out)
    assert 0 < len(first) < 30, len(first)
    assert main(["study", str(p), "--out", str(out), "-q"]) == 2  # not without --resume
    assert main(["study", str(p), "--out", str(out), "--resume", "-q", "--workers", "1"]) == 0
    _, runs, env = load_results(out)
    assert sorted(runs["run_id"].tolist()) == list(range(30))  # each once
    per_run = {}
    for rid in env["run_id"].to_pylist():
        per_run[rid] = per_run.get(rid, 0) + 1
    assert sorted(per_run) == list(range(30)) and len(set(per_run.values())) == 1
    other = tmp_path / "other.toml"
    other.write_text(STUDY.replace("seed = 7", "seed = 8"))
    with pytest.raises(StudyError, match="another study"):
        run_study(study(other.read_text(), tmp_path), out, resume=True)


def test_batches_shrink_to_single_runs_so_the_workers_finish_together():
    for n, workers in ((1, 2), (6, 2), (30, 2), (1000, 2), (1000, 64)):
        sizes = batch_sizes(n, workers)
        assert sum(sizes) == n and max(sizes) <= 20 and sizes[-1] == 1
        assert sizes == sorted(sizes, reverse=True)


def test_local_and_dask_give_identical_results(tmp_path):
    """A real ``dask scheduler`` and two ``dask worker`` processes on loopback."""
    pytest.importorskip("distributed")
    from aanexo.study.cluster import local_cluster

    s = study(tmp=tmp_path)
    calls: list[str] = []  # what this process does while the workers run: once each
    with local_cluster(2) as address:
        run_study(s, tmp_path / "dask", dask=address, meanwhile=lambda: calls.append("dask"))
    run_study(s, tmp_path / "local", workers=2, meanwhile=lambda: calls.append("local"))
    run_study(s, tmp_path / "serial", workers=1, meanwhile=lambda: calls.append("serial"))
    assert calls == ["dask", "local"]
    assert_same(comparable(tmp_path / "dask"), comparable(tmp_path / "local"))
    assert_same(comparable(tmp_path / "serial"), comparable(tmp_path / "local"))
    assert len(comparable(tmp_path / "dask")["run_id"]) == 6


def test_no_scheduler_is_a_clear_error(tmp_path):
    pytest.importorskip("distributed")
    from aanexo.study.cluster import free_port

    address = f"tcp://127.0.0.1:{free_port()}"
    with pytest.raises(StudyError, match=f"--dask {address}: no scheduler answered"):
        run_study(study(tmp=tmp_path), tmp_path / "out", dask=address)


# --- the report --------------------------------------------------------------------------


def test_the_report_of_a_small_study(tmp_path):
    p = tmp_path / "s.toml"
    text = STUDY + (
        '\n[[criteria]]\nname = "tight"\nmetric = "error"\njoint = 4\nmin = -0.005\nmax = 0.005\n'
    )
    p.write_text(text)
    assert main(["study", str(p), "--out", str(tmp_path / "out"), "--workers", "2", "-q"]) == 0
    out = tmp_path / "out"
    md = (out / "report.md").read_text()
    for section in (
        "Pass rate",
        "## Envelopes",
        "## Distributions",
        "## The worst runs",
        "### By controller.theta",
        "triangle inequality",
    ):
        assert section in md, section
    for fig in ("envelope.png", "distributions.png"):
        assert (out / "figures" / fig).stat().st_size > 10_000 and f"figures/{fig}" in md
    summary = json.loads((out / "summary.json").read_text())
    _, runs, _ = load_results(out)
    e4 = np.maximum(np.abs(runs["error_min_j4"]), np.abs(runs["error_max_j4"]))
    tight = int((e4 <= 0.005).sum())
    assert summary["criteria"]["tight"]["passed"] == tight and summary["passed"] == tight
    assert summary["runs"] == 6 and summary["pass_rate_ci95"] == list(wilson(tight, 6))
    # Failures keep their series; the report re-made from the folder alone is the same.
    failed = set(runs["run_id"][~runs["passed"].astype(bool)].tolist())
    kept = {int(f.stem.split("-")[1]) for f in (out / "series").glob("run-*.parquet")}
    assert kept == failed | {1}
    assert report(out).read_text() == md
    one = tmp_path / "run4"
    assert main(["study", str(p), "--out", str(one), "--run", "4", "-q", "--no-plots"]) == 0
    saved = json.loads((one / "metrics.json").read_text())
    i = int(np.flatnonzero(runs["run_id"] == 4)[0])
    assert next(iter(saved["scenarios"].values()))["error_max"][3] == runs["error_max_j4"][i]


def test_wilson_interval():
    lo, hi = wilson(950, 1000)
    assert lo == pytest.approx(0.93469, abs=2e-5) and hi == pytest.approx(0.96187, abs=2e-5)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)


def test_the_robustness_section_of_reproduce(tmp_path):
    from aanexo.report.experiments import robustness_check
    from aanexo.report.markdown import robustness_lines

    rb = robustness_check(tmp_path / "rb", runs=4, progress=False)
    assert rb.runs == 4 and set(rb.criteria) == {
        "paper_bounds_error",
        "paper_bounds_torque",
        "s5_1_error_j4",
        "s5_1_torque_j4",
    }
    _, runs, _ = load_results(tmp_path / "rb")
    assert rb.criteria["paper_bounds_error"].passed == int((runs["max_abs_error"] <= 0.05).sum())
    text = "\n".join(robustness_lines(rb))
    assert "4 random plants" in text and "§5.1 joint-4 error range" in text
    assert "95 % interval (Clopper–Pearson)" in text
    for c in rb.criteria.values():  # the exact interval of each pass count, shown outwards
        assert c.ci95 == clopper_pearson(c.passed, 4)
    if all(rb.criteria[k].passed == 4 for k in ("paper_bounds_error", "paper_bounds_torque")):
        assert "hold on 4/4 plants: at 95 % confidence they hold on at least 39.7 %" in text
    assert (tmp_path / "rb" / "figures" / "envelope.png").exists()


def test_clopper_pearson_interval():
    lo, hi = clopper_pearson(200, 200)
    assert lo == pytest.approx(0.025 ** (1 / 200)) and hi == 1.0
    lo, hi = clopper_pearson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 10))
    lo, hi = clopper_pearson(5, 20)  # the exact interval is wider than Wilson's (0.112, 0.469)
    assert lo == pytest.approx(0.08657, abs=2e-5) and hi == pytest.approx(0.49105, abs=2e-5)


def _robustness(n: int, passed: dict[str, int]):
    from aanexo.report.experiments import Criterion, Robustness

    crit = {k: Criterion(k, p, p / n, clopper_pearson(p, n)) for k, p in passed.items()}
    return Robustness(runs=n, criteria=crit, summary={}, folder=Path("robustness"))


def test_the_robustness_section_states_what_the_plants_say_of_the_family():
    from aanexo.report.markdown import robustness_lines

    bounds = {"paper_bounds_error": 200, "paper_bounds_torque": 200}
    tight = {"s5_1_error_j4": 70, "s5_1_torque_j4": 20}
    text = "\n".join(robustness_lines(_robustness(200, {**bounds, **tight})))
    assert "## Robustness: 200 random plants" in text
    # 0.025 ** (1 / 200) = 0.98172: shown as 98.1, never rounded up past the exact lower end.
    assert "| 200/200 (100.0 %) | 98.1–100.0 % |" in text
    assert (
        "The ±5e−2 rad / ±5 N·m bounds hold on 200/200 plants: at 95 % confidence they hold on "
        "at least 98.1 % of the ±20 % family (the exact interval's lower end, 0.025^(1/200); "
        "`--robustness-runs 1000` for a tighter one)." in text
    )
    assert "hold on 35 % (28–43 %) and 10 % (6–16 %) of them (error, torque)" in text
    assert "`robustness/report.md`" in text and "(robustness/figures/envelope.png)" in text
    full = "\n".join(robustness_lines(_robustness(1000, {k: 1000 for k in bounds})))
    assert "at least 99.6 % of the ±20 % family" in full and "tighter" not in full
    failing = "\n".join(robustness_lines(_robustness(200, {**bounds, "paper_bounds_torque": 198})))
    assert "bounds fail on 2 of the 200 plants: at 95 % confidence they hold on 96.4–99.9 %" in (
        failing
    )


@pytest.mark.parametrize("name", ["paper-smc-robustness", "theta-sweep", "cohort"])
def test_the_bundled_studies_check(name):
    from aanexo.study import load

    s = load(name)
    s.check()
    assert s.n_runs >= 100


def test_a_study_that_is_not_toml_is_refused(tmp_path):
    from aanexo.study import load

    with pytest.raises(StudyError, match="expected a .toml study file or a bundled study"):
        load(tmp_path / "study.txt")


def test_a_run_that_raised_keeps_the_other_rows_metrics(tmp_path):
    from aanexo.study.execute import _write

    rows = [
        {"run_id": 0, "passed": False, "error": "ValueError: bad"},
        {"run_id": 1, "passed": True, "error": "", "error_max_j4": 0.01},
    ]
    _write(tmp_path / "part.parquet", rows)
    back = pq.read_table(tmp_path / "part.parquet").to_pylist()
    assert back[1]["error_max_j4"] == 0.01 and back[0]["error_max_j4"] is None


def test_a_label_among_the_metrics_stays_a_string():
    from aanexo.study.execute import flatten

    m = {"lambda_mean": 15, "error_max": [0.1, None], "work_share_source": "simulated", "x": None}
    assert flatten(m) == {
        "lambda_mean": 15.0,
        "error_max_j1": 0.1,
        "error_max_j2": None,
        "work_share_source": "simulated",
        "x": None,
    }
