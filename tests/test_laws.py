"""Control laws as plug-ins, through what a researcher runs: a Python law in ``aanexo simulate``
(it tracks; its signals are ``law_NAME`` columns; the same run as the built-in PD to the bit; its
faults and bad ``python:`` specs one line naming its own file and line, exit 2), a built-in law's
parameters checked, the rate check per law and the law's budget in the rig file, the law in
lock-step and in ``aanexo run --motors sim`` (a slow one ends in a controlled stop, not a cut of
the torque), and a study varying the law and its parameters, locally and on Dask."""

from __future__ import annotations

import csv
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from test_runtime import RIG, rig

from aanexo import _core
from aanexo.cli import main
from aanexo.runtime.exits import CAUSE_END, CAUSE_LAW
from aanexo.runtime.lockstep import lockstep
from aanexo.runtime.log import read_log
from aanexo.runtime.prepare import prepare
from aanexo.runtime.rig import RigError
from aanexo.runtime.session import Session
from aanexo.scenario import Scenario
from aanexo.study import parse, run_study

LAW = '''\
import time

import numpy as np

import aanexo


class Pd(aanexo.ControlLaw):
    """PD with gravity compensation, as pd-gravity computes it."""

    def __init__(self, model, params, dt):
        super().__init__(model, params, dt)
        self.kp = float(params.get("kp", 30.0))
        self.kd = float(params.get("kd", 2.0))
        self.calls = 0
        self.err = np.zeros(model.dof)
        self.tick_dt = float("nan")
        self.q0 = None

    def reset(self, q0):
        self.q0 = np.array(q0)

    def step(self, tick):
        self.calls += 1
        self.tick_dt = tick.dt
        self.err = tick.q_des - tick.q
        return tick.g + self.kp * self.err + self.kd * (tick.qd_des - tick.qd)

    def signals(self):
        return {
            "err4": float(self.err[-1]),
            "calls": float(self.calls),
            "dt": self.dt,
            "tick_dt": self.tick_dt,
            "reset": float(self.q0 is not None),
        }


class Raises(Pd):
    def step(self, tick):
        if tick.t > 0.5:
            raise RuntimeError("the law gave up")  # RAISE_LINE
        return super().step(tick)


class Short(Pd):
    def step(self, tick):
        tau = super().step(tick)
        return tau[:3] if tick.t > 0.5 else tau


class Nan(Pd):
    def step(self, tick):
        tau = super().step(tick)
        if tick.t > 0.5:
            tau[3] = np.nan
        return tau


class Slow(Pd):
    """Takes 3 ms a tick after 1 s: over the 1.2 ms budget at 250 Hz, within the tick."""

    def step(self, tick):
        if tick.t > 1.0:
            time.sleep(0.003)
        return super().step(tick)
'''
RAISE_LINE = LAW.splitlines().index(next(x for x in LAW.splitlines() if x.endswith("# RAISE_LINE")))


def scenario_text(law: str = "python:my_law.py:Pd", duration: float = 3.0, extra: str = "") -> str:
    return textwrap.dedent(
        f"""\
        [scenario]
        name = "mine"
        duration = {duration}

        [controller]
        law = "{law}"
        {extra}
        [[disturbance]]
        joint = 4
        amplitude = 0.3
        period = 2.0
        """
    )


@pytest.fixture
def lab(tmp_path: Path) -> Path:
    """A folder with the law file, a scenario using it and a rig file."""
    (tmp_path / "my_law.py").write_text(LAW)
    (tmp_path / "mine.toml").write_text(scenario_text())
    (tmp_path / "rig.toml").write_text(RIG)
    return tmp_path


def write(lab: Path, name: str, text: str) -> str:
    p = lab / name
    p.write_text(text)
    return str(p)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return {
        k: np.array([float(r[i]) if r[i] != "" else np.nan for r in rows[1:]])
        for i, k in enumerate(rows[0])
    }


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.startswith("aanexo: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert err.rstrip().endswith(lines[0]), err  # nothing after it
    return lines[0]


# --- aanexo simulate ---------------------------------------------------------------------


def test_a_python_law_tracks_in_simulate_and_logs_its_signals(lab, capsys):
    out = lab / "out"
    assert main(["simulate", str(lab / "mine.toml"), "--out", str(out), "--no-plots", "-q"]) == 0
    assert "law python:my_law.py:Pd" in capsys.readouterr().out
    c = read_csv(out / "mine.csv")
    assert np.abs(c["e4"]).max() < 0.05 and np.abs(c["e1"]).max() < 0.05
    for name in ("law_err4", "law_calls", "law_dt", "law_tick_dt", "law_reset"):
        assert name in c, sorted(c)
    # Its signal is its own view of the error, at every tick; step() ran once a tick.
    assert np.allclose(c["law_err4"][1:], -c["e4"][1:], atol=1e-12)
    assert np.array_equal(c["law_calls"], np.arange(1, len(c["t"]) + 1))
    assert np.all(c["law_dt"] == 1e-3) and np.allclose(c["law_tick_dt"], 1e-3)
    assert np.all(c["law_reset"] == 1.0)  # reset(q0) before the first tick
    assert "law_err4" in np.load(out / "mine.npz").files


def test_a_python_pd_law_is_the_built_in_pd_gravity_to_the_bit(lab):
    """The tick a Python law sees is the engine's own: q, q_d, q̇, q̇_d and g exactly."""
    from aanexo.sim import simulate

    mine = simulate(Scenario.load(lab / "mine.toml"))
    built_in = simulate(
        Scenario.load(lab / "mine.toml").with_overrides(
            {"controller.law": "pd-gravity", "controller.kp": 30.0, "controller.kd": 2.0}
        )
    )
    assert np.array_equal(mine.tau, built_in.tau) and np.array_equal(mine.q, built_in.q)
    assert mine.signals and not built_in.signals


@pytest.mark.parametrize(
    "cls, what",
    [
        (
            "Raises",
            "step() raised RuntimeError: the law gave up ({file}:{line} in step)",
        ),
        ("Short", "step() returned shape (3,), expected (4,): one torque per joint"),
        ("Nan", "returned NaN on joint 4"),
    ],
)
def test_a_law_that_fails_in_simulate_is_one_line_naming_it(lab, capsys, cls, what):
    path = write(lab, f"{cls}.toml", scenario_text(f"python:my_law.py:{cls}"))
    assert main(["simulate", path, "--out", str(lab / "o"), "--no-plots", "-q"]) == 2
    line = one_error_line(capsys)
    want = what.format(file=lab / "my_law.py", line=RAISE_LINE + 1)
    assert line == (
        f"aanexo: error: {path}: law python:my_law.py:{cls} at tick 501 (t = 0.501 s): {want}"
    )


@pytest.mark.parametrize(
    "law, files, what",
    [
        ("python:no_such_lab_module:Pd", {}, "no module 'no_such_lab_module'"),
        ("python:my_law.py:Nope", {}, "the module has no Nope"),
        ("python:missing.py:Pd", {}, "no file {lab}/missing.py"),
        ("python:time:sleep", {}, "sleep is not a class"),
        ("python:my_law.py", {}, "expected python:MODULE:CLASS (MODULE a module or a .py file)"),
        (
            "python:broken.py:Pd",
            {"broken.py": "import numpy\n\nx = 1 / 0\n"},
            "importing it raised ZeroDivisionError: division by zero ({lab}/broken.py:3 in "
            "<module>)",
        ),
        (
            "python:syntax.py:Pd",
            {"syntax.py": "def step(:\n"},
            "importing it raised SyntaxError",
        ),
        (
            "python:ctor.py:Law",
            {
                "ctor.py": "class Law:\n    def __init__(self, model, params, dt):\n        "
                "raise ValueError('no gains')\n"
            },
            "constructing it raised ValueError: no gains ({lab}/ctor.py:3 in __init__)",
        ),
        (
            "python:nostep.py:Law",
            {"nostep.py": "class Law:\n    def __init__(self, model, params, dt):\n        pass\n"},
            "a control law needs a step(tick) method",
        ),
        ("pid", {}, "no built-in law 'pid' (the built-in: aan-fuzzy-smc, smc, pd-gravity, "),
    ],
)
def test_a_bad_law_spec_is_one_line_exit_2(lab, capsys, law, files, what):
    for name, text in files.items():
        write(lab, name, text)
    path = write(lab, "bad.toml", scenario_text(law))
    assert main(["simulate", path, "--out", str(lab / "o"), "--no-plots", "-q"]) == 2
    line = one_error_line(capsys)
    assert line.startswith(f"aanexo: error: {path}: controller.law: ")
    assert what.format(lab=lab) in line, line


@pytest.mark.parametrize(
    "law, extra, what",
    [
        ("pd-gravity", "theta = 1.0", "controller.theta: not a parameter of law pd-gravity"),
        ("smc", "kp = 10.0", "controller.kp: not a parameter of law smc"),
        ("pd-gravity", "kd = -1.0", "controller.kd: must be"),
        ("pd-gravity", "kp = [1.0, 2.0]", "controller.kp: expected 4 numbers"),
        (
            "pd-gravity",
            "[controller.params]\nstiffness = 1.0",
            "controller.params: only a Python law (python:MODULE:CLASS) takes",
        ),
        (
            "python:my_law.py:Pd",
            "kp = 10.0",
            "controller.kp: a parameter of pd-gravity and emg-proportional; a Python law's "
            "parameters go in "
            "[controller.params]",
        ),
    ],
)
def test_a_built_in_law_takes_its_own_parameters_only(lab, capsys, law, extra, what):
    path = write(lab, "bad.toml", scenario_text(law, extra=extra))
    assert main(["simulate", path, "--out", str(lab / "o"), "--no-plots", "-q"]) == 2
    assert what in one_error_line(capsys)


def test_set_reaches_a_python_laws_params_and_another_law_drops_them(lab, capsys):
    sc = Scenario.load(lab / "mine.toml").with_overrides({"controller.params.kp": 50.0})
    assert sc.raw["controller"]["params"] == {"kp": 50.0}
    pd = sc.with_overrides({"controller.law": "pd-gravity"})
    assert pd.raw["controller"]["params"] == {} and pd.raw["controller"]["kp"] == 60.0
    args = ["simulate", str(lab / "mine.toml"), "--out", str(lab / "o"), "--no-plots", "-q"]
    assert main([*args, "--set", "controller.law=pd-gravity", "--set", "controller.kd=3"]) == 0
    capsys.readouterr()
    bad = ["--set", "controller.law=smc", "--set", "controller.params.kp=1"]
    assert main([*args, *bad]) == 2
    assert "controller.params: only a Python law" in one_error_line(capsys)


# --- the runtime: the rate check, the budget, lock-step, real time -----------------------


def paper(**over) -> Scenario:
    return Scenario.load("paper-smc").with_overrides(
        {"controller.law": "pd-gravity", "scenario.duration": 5.0, **over}
    )


def test_the_rate_check_follows_the_law():
    # PD: the sampled loop with the one tick of delay and the filtered velocity.
    stiff = prepare(paper(**{"controller.kd": 40.0}), rig())
    assert stiff.analysis == "pd"
    refused = stiff.unstable
    assert refused is not None and "\n" not in refused
    assert refused.startswith("controller.kd = 40 is refused at 250 Hz: joint 1: ")
    assert "the sampled PD loop is unstable" in refused
    fix = refused.split("--set controller.kd=")[1]
    again = prepare(
        paper(**{"controller.kd": [float(x) for x in fix.strip("[]").split(",")]}), rig()
    )
    assert again.unstable is None and all(c.ok for c in again.checks)
    # Stable but ringing is refused too (the default kd on the elbow at 250 Hz): it chatters on
    # the arm, and in lock-step the elbow met its soft limit within a second.
    default = prepare(paper(), rig())
    refused = default.unstable
    assert refused is not None and refused.startswith("controller.kd = 4 is refused at 250 Hz: ")
    assert "joint 4: " in refused and "the sampled PD loop has damping ratio" in refused
    fix = [float(x) for x in refused.split("--set controller.kd=")[1].strip("[]").split(",")]
    assert fix[:3] == [4.0, 4.0, 4.0] and fix[3] < 4.0
    again = prepare(paper(**{"controller.kd": fix}), rig())
    assert again.unstable is None and again.warnings == []
    # A sliding mode: the boundary layer, as before.
    smc = prepare(Scenario.load("paper-smc"), rig())
    assert smc.analysis == "sliding-mode" and "controller.theta = 0.5" in smc.unstable
    # A Python law: never silence.
    py = prepare(Scenario.load(_example()), rig())
    assert py.analysis == "" and py.unstable is None and py.checks == []
    note = [w for w in py.warnings if "the rate check cannot analyse this law" in w]
    assert len(note) == 1 and note[0].startswith("controller.law = python:impedance_law.py:")


def _example() -> str:
    return str(Path(__file__).parent.parent / "examples" / "impedance.toml")


def test_a_run_refused_by_the_pd_check_is_exit_2_before_any_torque(tmp_path, capsys):
    (tmp_path / "rig.toml").write_text(RIG)
    args = ["run", "paper-smc", "--rig", str(tmp_path / "rig.toml"), "--motors", "sim"]
    args += ["--log", "none", "--set", "controller.law=pd-gravity", "--set", "controller.kd=40"]
    assert main(args) == 2
    assert "controller.kd = 40 is refused at 250 Hz" in one_error_line(capsys)


@pytest.mark.parametrize(
    "extra, what",
    [
        ("law_budget_ms = 4.0", "runtime.law_budget_ms: must be > 0 and below the tick (4 ms at "),
        ("law_budget_ms = 0", "runtime.law_budget_ms: must be > 0"),
        ('law_budget_ms = "fast"', "runtime.law_budget_ms: expected a number"),
    ],
)
def test_the_law_budget_in_the_rig_file_is_checked(extra, what):
    with pytest.raises(RigError) as e:
        rig("[runtime]\n" + extra + "\n")
    assert str(e.value).startswith("rig.toml: ") and what in str(e.value), str(e.value)
    assert "\n" not in str(e.value)


def test_a_python_laws_budget_is_the_rig_files_or_30_percent_of_the_tick(lab):
    sc = Scenario.load(lab / "mine.toml")
    assert prepare(sc, rig()).law_budget_s == pytest.approx(_core.LAW_BUDGET_SHARE / 250.0)
    assert prepare(sc, rig(), rate=200.0).law_budget_s == pytest.approx(0.3 / 200.0)
    given = rig("[runtime]\nlaw_budget_ms = 2.5\n")
    assert prepare(sc, given).law_budget_s == pytest.approx(2.5e-3)
    with pytest.raises(RigError, match="runtime.law_budget_ms: must be > 0 and below the tick"):
        prepare(sc, given, rate=500.0)  # 2.5 ms is more than a 2 ms tick
    assert prepare(paper(), rig()).law_budget_s is None  # a built-in law: timed, not budgeted


def test_a_python_law_in_lock_step_runs_at_the_runtimes_tick_and_logs_its_signals(lab):
    p = prepare(Scenario.load(lab / "mine.toml"), rig())
    assert [n for n in p.names if n.startswith("law_")] == [
        "law_err4",
        "law_calls",
        "law_dt",
        "law_tick_dt",
        "law_reset",
    ]
    log = lockstep(p)
    assert log["cause"][-1] == CAUSE_END and log["state"][-1] == 3  # off, at the end
    run = log["state"] <= 1
    assert np.abs((log["q4"] - log["q_d4"])[run]).max() < 0.05
    # Constructed for the runtime's 250 Hz (not the scenario's 1 kHz), and ticked at it.
    assert np.all(log["law_dt"] == 1 / 250.0)
    assert np.allclose(log["law_tick_dt"][run][1:], 1 / 250.0)
    assert log["law_reset"][0] == 1.0 and np.all(np.diff(log["law_calls"][run]) == 1)
    again = lockstep(prepare(Scenario.load(lab / "mine.toml"), rig()))
    assert all(np.array_equal(log[k], again[k], equal_nan=True) for k in log)  # deterministic


def test_lock_step_never_budgets_a_law(lab):
    """The Slow law takes 3 ms a tick: over its budget, but lock-step only times it."""
    sc = Scenario.from_text(
        scenario_text("python:my_law.py:Slow", duration=1.5), "slow.toml", base_dir=lab
    )
    p = prepare(sc, rig())
    log = lockstep(p)
    assert log["cause"][-1] == CAUSE_END, log["cause"][-1]
    assert p.runtime.law_fault is None and p.runtime.law_timing["max"] > 2.5e-3


def session(lab: Path, law: str, duration: float):
    sc = Scenario.from_text(scenario_text(law, duration=duration), "mine.toml", base_dir=lab)
    p = prepare(sc, rig())
    s = Session(p, motors="sim", log=lab / "s.mcap", status=None)
    summary = s.run()
    return summary, read_log(lab / "s.mcap"), s


def test_a_python_law_on_simulated_motors_in_real_time_ends_normally(lab, capsys):
    args = ["run", str(lab / "mine.toml"), "--rig", str(lab / "rig.toml"), "--motors", "sim"]
    assert main([*args, "--duration", "2", "--log", str(lab / "s.mcap")]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("law python:my_law.py:Pd compute"))
    p50, p99, top = (float(line.split(k)[1].split()[0]) for k in ("p50", "p99", "max"))
    assert 0 < p50 <= p99 <= top < 1200.0, line  # µs, within the 1.2 ms budget
    assert "stop: end of the trajectory (category 1)" in out
    log = read_log(lab / "s.mcap")
    rows = log["topics"]["/tick"]
    assert {"law_err4", "law_calls"} <= set(rows[0])
    err = np.array([r["law_err4"] for r in rows if r["state"] <= 1])
    assert np.isfinite(err).all() and np.abs(err).max() < 0.05
    meta = log["metadata"]["session"]
    assert meta["law"] == "python:my_law.py:Pd" and meta["law_budget_ms"] == "1.2"


def test_a_python_law_over_its_budget_is_a_controlled_stop_naming_it(lab):
    summary, log, s = session(lab, "python:my_law.py:Slow", duration=4.0)
    assert summary.category == 1 and summary.exit_status == 3, summary.cause
    assert summary.cause.startswith("the control law python:my_law.py:Slow failed at tick ")
    assert "over its budget of 1.200 ms (3 ticks in a row)" in summary.cause
    assert "the stop's own law lowers the limb" in summary.cause
    tick, t, what = s.p.runtime.law_fault
    assert 1.0 < t < 1.1 and f"at tick {tick} (t = {t:.3f} s)" in summary.cause
    rows = log["topics"]["/tick"]
    stop = next(r for r in rows if r["state"] == 2)
    assert stop["cause"] == CAUSE_LAW and 1.0 < stop["t"] < 1.1
    # Lowered and let go at rest, never dropped: finite torque to the end, every motor off.
    assert all(np.isfinite(r["tau4"]) for r in rows)
    assert not any(s.sim.motor_on(m)[0] for m in range(4))
    stops = [e["text"] for e in log["topics"]["/events"] if e["kind"] == "stop"]
    assert "python:my_law.py:Slow failed at tick" in stops[0]
    assert any(x.startswith("law python:my_law.py:Slow compute (us): p50") for x in summary.lines())


# --- studies -------------------------------------------------------------------------------

STUDY = """
[study]
scenario = "paper-smc"
set = { "scenario.duration" = 2.0 }

[[grid]]
key = "controller.law"
values = ["pd-gravity", "python:my_law.py:Pd"]

[[grid]]
key = "disturbance.0.amplitude"
values = [0.0, 0.5]
"""

PARAMS = """
[study]
scenario = "mine.toml"
set = { "scenario.duration" = 2.0 }

[[grid]]
key = "controller.params.kp"
values = [20.0, 40.0]
"""


def results(out: Path) -> dict:
    t = pq.read_table(out / "runs").to_pydict()
    order = np.argsort(t["run_id"])
    return {k: [v[i] for i in order] for k, v in t.items() if not k.endswith("time_s")}


def test_a_study_varies_the_law_and_its_params_locally_and_on_dask(lab, monkeypatch):
    from aanexo.study.cluster import local_cluster

    monkeypatch.chdir(lab.parent)  # the workers' folder is not the study's
    laws = parse(STUDY, str(lab / "laws.toml"), lab)
    params = parse(PARAMS, str(lab / "params.toml"), lab)
    run_study(laws, lab / "laws-local", workers=2)
    run_study(params, lab / "params-local", workers=1)
    with local_cluster(2) as address:
        run_study(laws, lab / "laws-dask", dask=address)
        run_study(params, lab / "params-dask", dask=address)
    local, dask = results(lab / "laws-local"), results(lab / "laws-dask")
    assert local == dask
    assert local["controller.law"] == ["pd-gravity"] * 2 + ["python:my_law.py:Pd"] * 2
    assert local["error"] == [""] * 4 and all(local["passed"])
    local, dask = results(lab / "params-local"), results(lab / "params-dask")
    assert local == dask and local["error"] == [""] * 2
    assert local["controller.params.kp"] == [20.0, 40.0]
    # A stiffer law tracks better: the parameter reached the law on every worker.
    assert local["max_abs_error"][1] < local["max_abs_error"][0]


def test_a_study_whose_law_cannot_load_names_the_axis(lab, capsys):
    path = write(lab, "bad.toml", STUDY.replace("my_law.py:Pd", "my_law.py:Nope"))
    assert main(["study", path, "--out", str(lab / "o")]) == 2
    line = one_error_line(capsys)
    assert "[[grid]] 1 (controller.law): value 'python:my_law.py:Nope'" in line
    assert "the module has no Nope" in line
