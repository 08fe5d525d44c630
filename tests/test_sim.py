"""The closed loop: trajectories, the RK4 loop against scipy's solve_ivp, the paper's claims,
the safety fallbacks, scenarios and their errors, saving and plotting."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aanexo import _core, assemble, laws, sim
from aanexo.scenario import MULTI_JOINT_SCENARIOS, PAPER_SCENARIOS, Scenario, ScenarioError
from aanexo.trajectory import Trajectory


@pytest.fixture(scope="module")
def paper_runs():
    return {
        name: sim.simulate(name)
        for name in ("paper-smc", "paper-aan-s1", "paper-aan-s2", "paper-aan-s3", "paper-aan-s4")
    }


@pytest.mark.parametrize(
    ("fc", "fs", "n"), [(10.0, 1000.0, 5000), (10.0, 250.0, 30), (40.0, 2000.0, 777)]
)
def test_the_chattering_filter_is_scipys_zero_phase_butterworth(fc, fs, n):
    from scipy import signal as sps

    rng = np.random.default_rng(4)
    tau = np.cumsum(rng.standard_normal((n, 3)), axis=0) + 5 * rng.standard_normal((n, 3))
    ref = sps.sosfiltfilt(sps.butter(2, fc, "lowpass", fs=fs, output="sos"), tau, axis=0)
    got = _core.lowpass_zero_phase(tau, fc, fs)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(tau).max())
    # The index: what is left above sim.CHATTER_HZ, by the same filter.
    low = sps.sosfiltfilt(
        sps.butter(2, sim.CHATTER_HZ, "lowpass", fs=fs, output="sos"), tau, axis=0
    )
    chatter = np.sqrt(((tau - low) ** 2).mean(axis=0))
    np.testing.assert_allclose(sim.chattering_index(tau, fs), chatter, rtol=1e-12)


def test_the_chattering_filter_refuses_what_it_cannot_filter():
    with pytest.raises(ValueError, match="between 0 and half the rate"):
        _core.lowpass_zero_phase(np.ones((100, 1)), 600.0, 1000.0)
    with pytest.raises(ValueError, match="need more than the 9"):
        _core.lowpass_zero_phase(np.ones((9, 2)), 10.0, 1000.0)


def test_paper_trajectory_from_python():
    tr = Trajectory.paper()
    t = np.arange(0, 95, 0.001)
    q, qd, qdd = tr.sample(t)
    assert np.abs(qd).max() <= 0.24 + 1e-12 and np.abs(qdd).max() <= 1.0 + 1e-12
    assert np.abs(np.diff(q[:, 3])).max() <= 0.24 * 0.001 + 1e-12
    assert np.abs(np.diff(qd[:, 3])).max() <= 1.0 * 0.001 + 1e-12
    assert q[:, :3].max() == 0 and q[:, 3].max() == pytest.approx(np.deg2rad(120), abs=1e-6)
    assert q[-1, 3] == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match="v_max: must be positive"):
        Trajectory([[0, 0], [1, 1]], [1, -1], 1.0)


def test_rk4_loop_matches_solve_ivp():
    """Same controller (ticked from Python), same plant; the plant integrated by DOP853 at tight
    tolerance between ticks instead of one RK4 step."""
    sc = Scenario.load("paper-smc")
    sc.raw["scenario"]["duration"] = 2.0
    ours = sim.simulate(sc)
    built = assemble.build(sc)
    ctrl, plant, dist = built.controller, built.plant, built.disturbances
    n = plant.dof

    def disturbance(t):
        d = np.zeros(n)
        for x in dist:
            d[x["joint"]] += x["amplitude"] * np.sin(2 * np.pi * t / x["period"] + x["phase"])
        return d

    x = np.concatenate([ours.q[0], ours.qd[0]])
    worst = 0.0
    for k, t in enumerate(ours.t):
        worst = max(worst, np.abs(x[:n] - ours.q[k]).max())
        tau, _, _ = ctrl.tick(float(t), x[:n], x[n:], [])
        np.testing.assert_allclose(tau, ours.tau[k], rtol=0, atol=1e-6)

        def rhs(tt, y, tau=tau):
            return np.concatenate(
                [y[n:], plant.forward_dynamics(y[:n], y[n:], tau + disturbance(tt))]
            )

        x = solve_ivp(rhs, (t, t + built.dt), x, method="DOP853", rtol=1e-11, atol=1e-13).y[:, -1]
    assert worst < 1e-9, worst


def test_paper_claims(paper_runs):
    for name, r in paper_runs.items():
        m = r.metrics
        assert max(map(abs, m["error_min"] + m["error_max"])) <= 0.05, name
        assert max(map(abs, m["torque_min"] + m["torque_max"])) <= 5.0, name
        assert max(m["chattering_index"]) < 0.05, f"{name}: chattering"
        assert m["in_band_fraction"] == 1.0
    smc = paper_runs["paper-smc"].metrics
    # Without assistance the elbow torque spans about [-0.5, 1.5] N·m (SPEC §4).
    assert smc["torque_min"][3] == pytest.approx(-0.5, abs=0.15)
    assert smc["torque_max"][3] == pytest.approx(1.5, abs=0.15)
    assert smc["lambda_min"] == smc["lambda_max"] == 15.0
    # Higher effort, less aggressive control: λ lower for subjects 3-4 than for subject 1, and
    # subject 2's high peaks drive λ to the Low set.
    lam = {s: paper_runs[f"paper-aan-s{s}"].metrics["lambda_mean"] for s in (1, 2, 3, 4)}
    assert lam[3] < lam[1] and lam[4] < lam[1] and lam[2] < lam[1]
    assert paper_runs["paper-aan-s2"].metrics["lambda_min"] < 2.0


def test_full_assistance_during_calibration(paper_runs):
    r = paper_runs["paper-aan-s1"]
    cal = r.t < 10.0
    assert (r.lam[cal] == 15.0).all()
    assert ((r.flags[cal] & sim.ASSIST_CALIBRATING) != 0).all()
    assert (r.lam[~cal] < 15.0).any()


def test_bad_emg_falls_back_to_full_assistance(tmp_path):
    """A recording whose electrode fails (NaN, then a flat line) for a while: λ is 15 there,
    never lower."""
    from aanexo.emg import synthetic

    rec = synthetic(3, 30.0)
    x = rec.samples[:, 0].copy()
    x[int(15 * rec.fs) : int(17 * rec.fs)] = np.nan
    x[int(22 * rec.fs) : int(24 * rec.fs)] = 0.25
    path = tmp_path / "bad.csv"
    path.write_text("EMG\n" + "\n".join(str(v) for v in x.tolist()))
    sc = Scenario.from_text(
        '[scenario]\nname = "bad-electrode"\nduration = 30.0\n[aan]\n[emg]\nsource = "bad.csv"\n'
        "[[disturbance]]\njoint = 4\n",
        base_dir=tmp_path,
    )
    with pytest.raises(ScenarioError):  # a CSV without a time column needs the rate
        sim.simulate(sc)
    path.write_text("time,EMG\n" + "\n".join(f"{k / 2000.0},{v}" for k, v in enumerate(x.tolist())))
    r = sim.simulate(sc)
    fault = (r.flags & sim.ASSIST_EMG_FAULT) != 0
    nan_ticks = (r.t >= 15.0) & (r.t < 17.0)
    flat_ticks = (r.t >= 22.1) & (r.t < 24.0)
    assert fault[nan_ticks].all() and fault[flat_ticks].all()
    assert (r.lam[fault] == 15.0).all()
    assert (r.lam[(r.t > 11) & (r.t < 14)] < 15).any(), (
        "assistance is lowered when the signal is good"
    )


def test_human_torque_unloads_the_motor():
    sc = Scenario.load("paper-aan-s3")
    sc.raw["scenario"]["duration"] = 20.0
    base = sim.simulate(sc)
    sc.raw["human"] = {"gain": 0.5, "joint": 4}
    helped = sim.simulate(sc)
    late = base.t > 12
    assert helped.tau[late, 3].mean() < base.tau[late, 3].mean() - 0.1


def test_random_uncertainty_is_seeded():
    sc = Scenario.load("paper-smc")
    sc.raw["scenario"]["duration"] = 3.0
    sc.raw["model"]["uncertainty"] = "random"
    a, b = sim.simulate(sc), sim.simulate(sc)
    np.testing.assert_array_equal(a.q, b.q)
    sc.raw["model"]["seed"] = 1
    assert not np.array_equal(sim.simulate(sc).q, a.q)


def test_save_and_plot(tmp_path, paper_runs):
    r = paper_runs["paper-aan-s2"]
    r.save(tmp_path)
    data = np.load(tmp_path / "paper-aan-s2.npz")
    assert (
        data["q"].shape == r.q.shape
        and len(data["emg_raw"]) == len(data["emg_filtered"]) == 179_999
    )
    r.save(tmp_path)  # saving again replaces the entry
    paper_runs["paper-smc"].save(tmp_path)
    table = json.loads((tmp_path / "metrics.json").read_text())["scenarios"]
    assert sorted(table) == ["paper-aan-s2", "paper-smc"]
    m = table["paper-aan-s2"]
    for key in (
        "error_min",
        "error_max",
        "error_rms",
        "torque_min",
        "torque_max",
        "chattering_index",
        "in_band_fraction",
        "lambda_min",
        "lambda_mean",
        "lambda_max",
        "alpha_mean",
        "sim_time_s",
        "wall_time_s",
    ):
        assert key in m
    header = (tmp_path / "paper-aan-s2.csv").read_text().splitlines()[0]
    assert header.startswith("t,q1,q2,q3,q4,qd1") and header.endswith("alpha,lam,flags,emg_quality")
    paths = r.plot(tmp_path)
    assert len(paths) == 5 and all(p.stat().st_size > 10_000 for p in paths)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[scenario]\nname = "x"\ncolour = "red"\n', "scenario: unknown key 'colour'"),
        (
            '[scenario]\nname = "x"\nduration = "long"\n',
            "scenario.duration: expected a number, got str",
        ),
        ("[scenario]\nduration = 1.0\n", "scenario.name: missing"),
        ('[scenario]\nname = "x"\n[robot]\n', "unknown table [robot]"),
        (
            '[scenario]\nname = "x"\n[model]\nuncertainty = "huge"\n',
            "model.uncertainty: expected one of",
        ),
        ('[scenario]\nname = "x"\n[aan]\nfis = "paper"\n', "[aan] needs an [emg] source"),
        (
            '[scenario]\nname = "x"\n[controller]\nlambda = [15, 15]\n',
            "controller.lambda: expected 4 numbers",
        ),
        (
            '[scenario]\nname = "x"\n[model]\ncontroller = "robot.toml"\n',
            "robot.toml: no such file",
        ),
        ("[scenario\n", "invalid TOML"),
    ],
)
def test_bad_scenarios_are_clear_errors(tmp_path, text, message):
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(
        (ScenarioError, ValueError), match=message.replace("[", r"\[").replace("(", r"\(")
    ):
        sim.simulate(Scenario.load(p))
    r = subprocess.run(
        [sys.executable, "-m", "aanexo", "simulate", str(p), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert (
        len(r.stderr.strip().splitlines()) == 1 and message.split(":")[0].split("[")[0] in r.stderr
    )


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[human]\njoints = [3, 4]\ngains = [1.0]\n",
            "x.toml: human: joints and gains: one gain per joint, got 2 and 1",
        ),
        (
            "[human]\nlimbs = [{ link = 4, weight = 1.0 }]\n",
            "x.toml: human.limbs[0]: expected { link, mass, com }",
        ),
        ("[human]\nlimbs = [{ link = 4, com = [0.1, 0.0] }]\n", "x.toml: human.limbs[0]: 'mass'"),
        (
            '[aan]\n[emg]\nsource = "synthetic:x"\n',
            "x.toml: emg.source: expected synthetic:N, got synthetic:x",
        ),
    ],
)
def test_what_the_file_alone_decides_is_refused_when_it_is_read(text, message):
    """Checks that need nothing but the scenario file are its validation's, not the assembly's:
    the file is refused when it is read (and with --set), before any model is loaded."""
    with pytest.raises(ScenarioError, match=f"^{re.escape(message)}$"):
        Scenario.from_text('[scenario]\nname = "x"\n' + text, "x.toml")


def test_an_override_the_file_alone_refuses_is_refused_when_set():
    base = Scenario.load("shoulder-elbow-s1")
    with pytest.raises(ScenarioError, match=r"\(with --set\): human: joints and gains: one gain"):
        base.with_overrides({"human.gains": [1.0]})


def test_set_begins_a_table_the_scenario_leaves_out():
    """``--set human.gain=1.0`` on ``paper-smc`` (no [human]): the table is begun, its other keys
    their defaults; a key no such table has, and a table that still needs a key, are refused by
    name."""
    sc = Scenario.load("paper-smc").with_overrides({"human.gain": 1.0})
    assert sc.raw["human"]["gain"] == 1.0 and sc.raw["human"]["joint"] == 4
    assert "human" not in Scenario.load("paper-smc").raw
    with pytest.raises(ScenarioError, match=r"--set human.bogus: no such key"):
        Scenario.load("paper-smc").with_overrides({"human.bogus": 1.0})
    with pytest.raises(ScenarioError, match=r"\(with --set\): emg.source: missing"):
        Scenario.load("paper-smc").with_overrides({"emg.band": [20.0, 450.0]})
    with pytest.raises(ScenarioError, match=r"--set nothing.x: no \[nothing\]"):
        Scenario.load("paper-smc").with_overrides({"nothing.x": 1.0})


def test_a_controller_ticked_by_hand_takes_its_semg_as_an_array():
    """``Controller.tick``'s samples: a ``(samples, channels)`` array, or the same values flat
    (a list will do); the same numbers either way, and the wrong shape refused by name."""
    sc = Scenario.load("shoulder-elbow-s2").with_overrides({"scenario.duration": 1.0})
    by_array, by_list = assemble.build(sc), assemble.build(sc)
    emg, per_tick = by_array.emg, round(by_array.emg_fs * by_array.dt)
    ref = sim.simulate(sc)
    for k, t in enumerate(ref.t[:600]):
        x = emg[k * per_tick : (k + 1) * per_tick]
        a = by_array.controller.tick(float(t), ref.q[k], ref.qd[k], x)
        b = by_list.controller.tick(float(t), ref.q[k], ref.qd[k], x.ravel().tolist())
        assert np.array_equal(a[0], b[0]) and a[1:] == b[1:]
    ctrl = by_array.controller
    with pytest.raises(ValueError, match=r"emg: expected shape \(samples, 4\), got \(2, 3\)"):
        ctrl.tick(0.6, ref.q[0], ref.qd[0], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="emg: 5 values are not whole samples of 4 channels"):
        ctrl.tick(0.6, ref.q[0], ref.qd[0], np.zeros(5))
    with pytest.raises(ValueError, match="emg: expected a .samples, channels. array"):
        ctrl.tick(0.6, ref.q[0], ref.qd[0], np.zeros((1, 2, 4)))


def test_settings_cross_into_the_engine_by_name():
    """The controller and the closed loop take their settings by keyword, as mappings keyed by
    the Rust fields' names and numpy arrays: a tuple in their place, a missing key or a list
    for an array is refused, never read in the wrong order; sEMG in either memory layout is
    read sample by sample."""
    from aanexo import _core

    sc = Scenario.load("shoulder-elbow-s2").with_overrides({"scenario.duration": 12.0})
    b = assemble.build(sc)
    law = assemble.control_law(sc, b.model, b.dt)
    assert law["law"] == "aan-fuzzy-smc" and set(law["params"]) == {
        "lambda",
        "eta",
        "theta",
        "rho",
        "disturbance_bound",
    }
    rest = {"units": [], "efforts": [], "stale_s": 0.05}
    _core.Controller(b.model, b.trajectory, **law, **rest)
    with pytest.raises(TypeError):
        _core.Controller(b.model, b.trajectory, law["law"], *rest.values())  # positional
    with pytest.raises(TypeError):
        _core.Controller(b.model, b.trajectory, law="smc", params=(1.0, 2.0), **rest)
    with pytest.raises(ValueError, match="controller.kp: not a parameter of law smc"):
        _core.Controller(b.model, b.trajectory, law="smc", params={"kp": 1.0}, **rest)
    with pytest.raises(ValueError, match=r"controller.eta: expected 4 numbers"):
        _core.Controller(b.model, b.trajectory, law="smc", params={"eta": [4.0] * 3}, **rest)
    unit = {**b.wiring.units[0]}
    del unit["blend"]
    with pytest.raises(KeyError, match="blend"):
        _core.Controller(b.model, b.trajectory, **law, **{**rest, "units": [unit]})
    with pytest.raises(TypeError):
        _core.Simulation(
            b.controller,
            b.plant,
            disturbances=[(3, 0.5, 2.0, 0.0)],  # a tuple, not by name
            human=[],
            dt=b.dt,
            substeps=1,
            duration=1.0,
            emg=np.zeros((0, 1)),
            emg_fs=0.0,
        )

    def run(emg: np.ndarray) -> dict:
        s = _core.Simulation(
            b.controller,
            b.plant,
            disturbances=assemble.disturbances(sc),
            human=assemble.human_torques(sc),
            dt=b.dt,
            substeps=1,
            duration=sc.duration,
            emg=emg,
            emg_fs=b.emg_fs,
        )
        s.advance(s.ticks)
        return s.log()

    assert b.emg.shape[1] == 4
    ref = sim.simulate(sc)
    for layout in (np.ascontiguousarray, np.asfortranarray):
        log = run(layout(b.emg))
        assert np.array_equal(log["lambdas"], ref.lambdas) and np.array_equal(log["tau"], ref.tau)
    with pytest.raises(ValueError, match=r"emg: expected shape \(samples, 4\)"):
        run(b.emg[:, :2])


def test_a_result_is_built_by_keyword_from_its_log():
    sc = Scenario.load("paper-aan-s2").with_overrides({"scenario.duration": 12.0})
    ref = sim.simulate(sc)
    b = assemble.build(sc)
    b.simulation.advance(b.simulation.ticks)
    log = b.simulation.log()
    r = sim.Result.from_log(
        sc,
        log,
        emg_fs=b.emg_fs,
        emg_raw=b.emg[: len(log["emg_filtered"]), 0],
        wall_time_s=ref.wall_time_s,
        aan_joint=b.aan_joint,
        adapted_joints=b.controller.adapted_joints,
    )
    assert r.metrics == ref.metrics and r.adapted_joints == [3]
    with pytest.raises(TypeError):
        sim.Result(sc, r.t, r.q)  # positional


def test_cli_simulate_and_missing_file(tmp_path):
    sc = tmp_path / "short.toml"
    sc.write_text('[scenario]\nname = "short"\nduration = 2.0\n[[disturbance]]\njoint = 4\n')
    r = subprocess.run(
        [sys.executable, "-m", "aanexo", "simulate", str(sc), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "short.npz").exists() and (
        tmp_path / "out" / "short_errors.png"
    ).exists()
    r = subprocess.run(
        [sys.executable, "-m", "aanexo", "simulate", "nope.toml", "--out", "o"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2 and "nope.toml: no such file" in r.stderr


def test_human_limb_masses_load_the_plant():
    sc = Scenario.load("paper-smc")
    sc.raw["scenario"]["duration"] = 20.0
    base = sim.simulate(sc)
    # A forearm-and-hand segment of 1.5 kg, its centre 43 % of the way from elbow to wrist
    # (DH frame 4 sits at the wrist, the elbow at x = +0.297).
    sc.raw["human"] = {
        "gain": 0.0,
        "joint": 4,
        "limbs": [{"link": 4, "mass": 1.5, "com": [0.297 * 0.57, 0.0, 0.0]}],
    }
    loaded = sim.simulate(sc)
    extra = 1.5 * 9.81 * 0.297 * 0.43
    assert loaded.tau[:, 3].max() == pytest.approx(base.tau[:, 3].max() + extra, abs=0.15)
    assert max(map(abs, loaded.metrics["error_min"] + loaded.metrics["error_max"])) < 0.05
    sc.raw["human"]["limbs"] = [{"link": 9, "mass": 1.0}]
    with pytest.raises(ScenarioError, match=r"human.limbs\[0\]: link: must be 0..3"):
        sim.simulate(sc)


def test_emg_that_stops_falls_back_to_full_assistance(tmp_path):
    """A recording shorter than the run: once the samples stop, the effort is stale."""
    from aanexo.emg import synthetic

    rec = synthetic(3, 15.0)
    path = tmp_path / "short.csv"
    path.write_text(
        "time,EMG\n"
        + "\n".join(f"{k / rec.fs},{v}" for k, v in enumerate(rec.samples[:, 0].tolist()))
    )
    sc = Scenario.from_text(
        '[scenario]\nname = "short-emg"\nduration = 20.0\n[aan]\n[emg]\nsource = "short.csv"\n',
        base_dir=tmp_path,
    )
    r = sim.simulate(sc)
    after = r.t > 15.06
    assert (r.lam[after] == 15.0).all() and ((r.flags[after] & sim.ASSIST_EMG_FAULT) != 0).all()
    assert (r.lam[(r.t > 11) & (r.t < 15)] < 15).any()


def test_report_has_every_figure_and_claim(tmp_path, paper_runs):
    from aanexo.report import experiments, figures, markdown

    rt = experiments.runtime_check()
    exp = experiments.Experiments(paper_runs, experiments.heavier_plant_check(), rt)
    figs = figures.draw(exp, tmp_path / "figures")
    assert sorted(figs.paper, key=int) == ["3", "4", "5", "7", "8", "9", "10", "11", "12", "13"]
    for rel in figs.paper.values():
        assert (tmp_path / rel).stat().st_size > 10_000
    assert (tmp_path / figs.runtime).stat().st_size > 10_000
    text = markdown.report(exp, figs, 1.0)
    assert "| claim | paper | aanexo | agreement and explanation |" in text
    assert "## On the real-time runtime" in text and "![The runtime beside" in text
    for name in paper_runs:
        assert rt.runs[f"{name}@theta=2"].within_paper_bounds, name
        assert not rt.runs[f"{name}@theta=0.5"].within_paper_bounds, name
    for k in figs.paper:
        assert f"### Figure {k}." in text and f"![Figure {k}]({figs.paper[k]})" in text
    assert "[−20e−3, 4e−3]" in text and "[−0.5, 1.5]" in text and "1.69 … 13.31" in text
    for name in paper_runs:
        assert f"| {name} |" in text


def test_the_runtime_check_takes_its_ranges_from_the_tracking_metrics():
    """A lock-step run's ranges, from Result.compute_metrics, are its tracking ticks' own."""
    from aanexo.runtime.lockstep import lockstep
    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.review import tracking_result
    from aanexo.runtime.rig import Rig

    sc = Scenario.load("paper-smc").with_overrides({"controller.theta": 2.0})
    log = lockstep(prepare(sc, Rig.load("paper-x8")))
    r = tracking_result(sc, log)
    run = log["state"] <= 1
    e = np.column_stack([log[f"q{j}"] - log[f"q_d{j}"] for j in range(1, 5)])[run]
    tau = np.column_stack([log[f"tau{j}"] for j in range(1, 5)])[run]
    assert r.metrics["error_min"] == e.min(axis=0).tolist()
    assert r.metrics["error_max"] == e.max(axis=0).tolist()
    assert r.metrics["torque_min"] == tau.min(axis=0).tolist()
    assert r.metrics["torque_max"] == tau.max(axis=0).tolist()
    assert len(r.t) == run.sum() and r.adapted_joints == []


def test_reproduce_writes_the_report_metrics_and_figures(tmp_path):
    from aanexo.report import reproduce

    path = reproduce(tmp_path, progress=False, robustness_runs=3)
    assert path == tmp_path / "report.md"
    text = path.read_text()
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert set(m) == {"scenarios", "runtime", "multi_joint", "robustness", "baselines"}
    assert set(m["scenarios"]) == set(PAPER_SCENARIOS)
    assert set(m["multi_joint"]) == set(MULTI_JOINT_SCENARIOS)
    assert len(m["runtime"]) == 2 * len(PAPER_SCENARIOS) and m["robustness"]["runs"] == 3
    # Every subject with every built-in law; the paper's law is the paper's own run.
    assert set(m["baselines"]) == {f"paper-aan-s{k}" for k in range(1, 5)}
    for name, by_law in m["baselines"].items():
        assert list(by_law) == list(laws.BUILT_IN)
        assert by_law["aan-fuzzy-smc"]["error_rms"] == m["scenarios"][name]["error_rms"]
        assert by_law["smc"]["sim_time_s"] == m["scenarios"][name]["sim_time_s"]
    for section in (
        "## The paper's numbers beside ours",
        "## Runs",
        "## How the runs are set up",
        "## On the real-time runtime",
        "## Beyond the paper: the shoulder and the elbow",
        "## Robustness: 3 random plants",
        "## The paper's law beside the field's baselines",
        "## Figures",
    ):
        assert section in text, section
    for rel in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):
        assert (tmp_path / rel).is_file(), rel
    assert (tmp_path / "runs" / "paper-smc.npz").is_file()
    assert (tmp_path / "robustness" / "report.md").is_file()


@pytest.mark.parametrize(
    ("over", "message"),
    [
        ({"disturbance.0.joint": 7}, r"disturbance\[0\]\.joint: must be in 1\.\.4, got 7"),
        ({"aan.joint": 5}, r"aan\.joint: must be in 1\.\.4, got 5"),
        ({"controller.eta": [4.0, 4.0]}, r"controller\.eta: expected 4 numbers"),
        ({"observer.gain": [20.0] * 5}, r"observer\.gain: expected 4 numbers"),
        (
            {"trajectory.waypoints_deg": [[0, 0, 0], [0, 0, 90]]},
            r"trajectory\.waypoints_deg: expected rows of 4 angles",
        ),
    ],
)
def test_what_needs_the_model_is_checked_before_anything_is_built(over, message):
    """The joints a scenario names and its per-joint settings are checked against the
    controller's model (``Scenario.check_joints``) by ``build``, one line naming the file."""
    sc = Scenario.load("paper-aan-s2").with_overrides(over)
    with pytest.raises(ScenarioError, match=message):
        sc.check_joints(4)
    with pytest.raises(ScenarioError, match=r"^paper-aan-s2: " + message):
        assemble.build(sc)


def test_a_human_joint_outside_the_model_is_refused():
    sc = Scenario.load("shoulder-elbow-s1")
    sc.check_joints(4)
    sc = sc.with_overrides({"human.joints": [3, 6]})
    with pytest.raises(ScenarioError, match=r"human\.joints\[1\]: must be in 1\.\.4, got 6"):
        sc.check_joints(4)
