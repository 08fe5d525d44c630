"""Assist-as-needed on several joints from several muscles, and who did the work."""

from __future__ import annotations

import numpy as np
import pytest

from aanexo import _core, sim
from aanexo.emg import synthetic
from aanexo.scenario import Scenario, ScenarioError, to_toml

SHORT = 20.0


def short(name: str, **over) -> Scenario:
    return Scenario.load(name).with_overrides({"scenario.duration": SHORT, **over})


def test_one_adapted_joint_through_the_multi_joint_controller_is_bit_identical():
    base = short("paper-aan-s2")
    raw = dict(base.raw)
    raw["aan"] = [{**base.raw["aan"], "channels": [0]}]  # [[aan]], its channel named
    multi = Scenario.from_text(to_toml(raw), "multi.toml")
    assert sim.multi_channel(multi) and not sim.multi_channel(base)
    a, b = sim.simulate(base), sim.simulate(multi)
    for k in ("q", "tau", "lam", "alpha", "flags", "emg_filtered"):
        assert np.array_equal(a.arrays()[k], b.arrays()[k], equal_nan=True), k
    assert np.array_equal(b.lambdas[:, 0], a.lam) and b.adapted_joints == [3]


def per_channel_alpha(sc: Scenario, r: sim.Result, names: list[str]) -> dict[str, np.ndarray]:
    """Each channel's α offline with the scenario's pipeline, at every tick's last sample."""
    e = sc.raw["emg"]
    rec = synthetic(
        int(e["source"].split(":")[1]),
        sc.duration,
        fs=e["fs"],
        seed=e["seed"],
        trajectory=sim.build(sc).trajectory,
        muscles=list(e["muscles"]),
    )
    last = np.floor(r.t * e["fs"] + 1e-9).astype(int)
    out = {}
    for name in names:
        trace = sim.muscle_effort(sc, e["fs"]).process(rec.signal(name))
        out[name] = trace.alpha[last]
    return out


def test_direction_aware_effort_follows_the_agonist_in_each_phase():
    sc = short("shoulder-elbow-s2")
    r = sim.simulate(sc)
    alpha = per_channel_alpha(sc, r, ["biceps", "triceps", "deltoid_anterior", "deltoid_posterior"])
    blend = 0.05
    for k, (j, ag, an) in enumerate(
        ((2, "deltoid_anterior", "deltoid_posterior"), (3, "biceps", "triceps"))
    ):
        assert r.adapted_joints[k] == j
        v = r.qd_d[:, j]
        after = r.t > 10.5  # calibrated
        flex, ext = after & (v > blend), after & (v < -blend)
        assert flex.sum() > 1000 and ext.sum() > 1000
        assert np.array_equal(r.alphas[flex, k], alpha[ag][flex])
        assert np.array_equal(r.alphas[ext, k], alpha[an][ext])
        mid = after & (np.abs(v) <= blend)
        s = np.clip(0.5 * (v[mid] / blend + 1), 0, 1)
        w = s * s * (3 - 2 * s)
        np.testing.assert_allclose(
            r.alphas[mid, k], w * alpha[ag][mid] + (1 - w) * alpha[an][mid], rtol=0, atol=1e-12
        )
        # No step at the switch larger than the blend allows: the weight moves by at most
        # 0.75/blend per rad/s of reference velocity, on top of the channels' own change.
        da = np.abs(np.diff(r.alphas[after, k]))
        dv = np.abs(np.diff(v[after]))
        gap = np.abs(alpha[ag][after] - alpha[an][after])[1:]
        own = np.maximum(np.abs(np.diff(alpha[ag][after])), np.abs(np.diff(alpha[an][after])))
        assert (da <= 0.75 / blend * dv * gap + own + 1e-12).all()


def test_a_fault_on_one_channel_gives_full_assistance_on_its_joints_only(tmp_path):
    sc = short("shoulder-elbow-s2")
    muscles = list(sc.raw["emg"]["muscles"])
    rec = synthetic(2, SHORT, trajectory=sim.build(sc).trajectory, muscles=muscles)
    x = rec.samples.copy()
    bad = (rec.t >= 14.0) & (rec.t < 14.5)
    x[bad, muscles.index("triceps")] = np.nan  # the elbow's antagonist goes bad
    path = tmp_path / "four.csv"
    header = "time," + ",".join(muscles)
    np.savetxt(path, np.column_stack([rec.t, x]), delimiter=",", header=header, comments="")
    r = sim.simulate(sc.with_overrides({"emg.source": str(path), "emg.muscles": []}))
    window = (r.t >= 14.0) & (r.t < 14.5)
    elbow, shoulder = r.assists[:, 1], r.assists[:, 0]
    assert (elbow[window] & _core.ASSIST_EMG_FAULT).all() and (r.lambdas[window, 1] == 15).all()
    assert (shoulder[r.t > 10.5] == 0).all() and (r.lambdas[window, 0] < 15).any()
    # Elsewhere after calibration the elbow is adapted again.
    assert (elbow[(r.t > 16.0)] == 0).any()


def test_without_a_human_torque_the_exoskeleton_did_all_the_work():
    r = sim.simulate(short("shoulder-elbow-s1", **{"human.gains": [], "human.joints": []}))
    assert r.metrics["exo_work_share"] == [1.0] * 4
    assert r.metrics["exo_impulse_share"] == [1.0] * 4
    assert r.metrics["human_positive_work"] == [0.0] * 4
    assert 0 < r.metrics["assistance_mean"] < 1


def test_the_works_add_up_to_the_change_of_energy():
    """Without disturbances, the work of exoskeleton and human together is the change of the
    arm's kinetic and potential energy (the torques are held over a tick, so each tick's work
    is τ·Δq exactly; the rest is the integrator's error)."""
    sc = short("shoulder-elbow-s2", **{"disturbance.0.amplitude": 0.0})
    r = sim.simulate(sc)
    m = r.metrics
    assert 0 < m["exo_work_share"][2] < 1 and 0 < m["exo_work_share"][3] < 1
    plant = sim.build(sc).plant
    dq = np.diff(r.q, axis=0)
    work = float(((r.tau[:-1] + r.tau_human[:-1]) * dq).sum())
    ke = [0.5 * r.qd[k] @ plant.mass_matrix(r.q[k]) @ r.qd[k] for k in (0, -1)]
    g = np.array([plant.gravity(q) for q in r.q])
    pe = float((0.5 * (g[1:] + g[:-1]) * dq).sum())
    total = sum(m["exo_positive_work"]) + sum(m["human_positive_work"])
    assert work == pytest.approx(ke[1] - ke[0] + pe, abs=2e-3 * total)


def test_multi_joint_scenario_errors():
    sc = Scenario.load("shoulder-elbow-s1")
    with pytest.raises(ScenarioError, match="unknown muscle 'pectoralis'"):
        sim.build(sc.with_overrides({"emg.muscles": ["pectoralis"]}))
    with pytest.raises(ScenarioError, match="aan\\[0\\].agonist: .*'pectoralis' is not a channel"):
        sim.build(sc.with_overrides({"aan.0.agonist": ["pectoralis"]}))
    with pytest.raises(ScenarioError, match="direction.? needs agonist and antagonist"):
        sc.with_overrides({"aan.0.antagonist": []})
    with pytest.raises(ScenarioError, match="adapted twice"):
        sim.build(sc.with_overrides({"aan.1.joint": 3}))
    with pytest.raises(ScenarioError, match="weights: expected 2"):
        sim.build(sc.with_overrides({"aan.1.combine": "weighted", "aan.1.weights": [1.0]}))
    with pytest.raises(ScenarioError, match="one gain per joint"):
        sim.build(sc.with_overrides({"human.gains": [1.0]}))


def test_every_metrics_json_has_the_sharing_metrics(tmp_path):
    r = sim.simulate(short("shoulder-elbow-s3"))
    r.save(tmp_path)
    import json

    m = json.loads((tmp_path / "metrics.json").read_text())["scenarios"]["shoulder-elbow-s3"]
    for k in ("exo_work_share", "exo_impulse_share", "assistance_mean", "human_positive_work"):
        assert k in m
    saved = np.load(tmp_path / "shoulder-elbow-s3.npz")
    assert saved["lambdas"].shape == (len(r.t), 2) and saved["tau_human"].shape == r.tau.shape


def test_the_runtime_refuses_a_multi_channel_scenario_in_one_line(capsys):
    from aanexo.cli import main

    assert main(["run", "shoulder-elbow-s1", "--rig", "paper-x8", "--motors", "sim"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "simulation only so far" in err[0]
