"""Assist-as-needed on several joints from several muscles, and who did the work."""

from __future__ import annotations

import numpy as np
import pytest

from aanexo import _core, assemble, sim
from aanexo.emg import synthetic
from aanexo.scenario import Scenario, ScenarioError, to_toml

SHORT = 20.0


def short(name: str, **over) -> Scenario:
    return Scenario.load(name).with_overrides({"scenario.duration": SHORT, **over})


def test_one_adapted_joint_is_the_case_of_several():
    """``[aan]`` and a one-table ``[[aan]]`` naming its channel wire the same controller."""
    base = short("paper-aan-s2")
    raw = dict(base.raw)
    raw["aan"] = [{**base.raw["aan"], "channels": [0]}]  # [[aan]], its channel named
    multi = Scenario.from_text(to_toml(raw), "multi.toml")
    wa, wb = assemble.build(base).wiring, assemble.build(multi).wiring
    assert (wa.columns, wb.columns) == ([0], [0]) and wa.units[0]["channels"] == [0]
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
        trajectory=assemble.build(sc).trajectory,
        muscles=list(e["muscles"]),
    )
    last = np.floor(r.t * e["fs"] + 1e-9).astype(int)
    out = {}
    for name in names:
        trace = assemble.muscle_effort(sc, e["fs"]).process(rec.signal(name))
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
    path, _ = four_channel_csv(tmp_path, sc, nan_in="triceps")  # the elbow's antagonist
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
    plant = assemble.build(sc).plant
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
        assemble.build(sc.with_overrides({"emg.muscles": ["pectoralis"]}))
    with pytest.raises(ScenarioError, match="aan\\[0\\].agonist: .*'pectoralis' is not a channel"):
        assemble.build(sc.with_overrides({"aan.0.agonist": ["pectoralis"]}))
    with pytest.raises(ScenarioError, match="direction.? needs agonist and antagonist"):
        sc.with_overrides({"aan.0.antagonist": []})
    with pytest.raises(ScenarioError, match="adapted twice"):
        assemble.build(sc.with_overrides({"aan.1.joint": 3}))
    with pytest.raises(ScenarioError, match="weights: expected 2"):
        assemble.build(sc.with_overrides({"aan.1.combine": "weighted", "aan.1.weights": [1.0]}))
    with pytest.raises(ScenarioError, match="one gain per joint"):
        assemble.build(sc.with_overrides({"human.gains": [1.0]}))


def test_every_metrics_json_has_the_sharing_metrics(tmp_path):
    r = sim.simulate(short("shoulder-elbow-s3"))
    r.save(tmp_path)
    import json

    m = json.loads((tmp_path / "metrics.json").read_text())["scenarios"]["shoulder-elbow-s3"]
    for k in ("exo_work_share", "exo_impulse_share", "assistance_mean", "human_positive_work"):
        assert k in m
    saved = np.load(tmp_path / "shoulder-elbow-s3.npz")
    assert saved["lambdas"].shape == (len(r.t), 2) and saved["tau_human"].shape == r.tau.shape


def four_channel_csv(tmp_path, sc: Scenario, nan_in: str | None = None, at=(14.0, 14.5)):
    """The scenario's four muscles as a CSV recording, one of them NaN over ``at``."""
    muscles = list(sc.raw["emg"]["muscles"])
    rec = synthetic(2, sc.duration, trajectory=assemble.build(sc).trajectory, muscles=muscles)
    x = rec.samples.copy()
    if nan_in:
        x[(rec.t >= at[0]) & (rec.t < at[1]), muscles.index(nan_in)] = np.nan
    path = tmp_path / "four.csv"
    header = "time," + ",".join(muscles)
    np.savetxt(path, np.column_stack([rec.t, x]), delimiter=",", header=header, comments="")
    return path, rec


def test_the_runtime_takes_a_multi_joint_scenario(tmp_path):
    """On simulated motors in lock-step at the runtime's 250 Hz: each adapted joint's λ, effort
    and assist bits in the log row; a fault on the elbow's triceps is full assistance on the
    elbow only."""
    from aanexo.runtime.lockstep import lockstep
    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.rig import Rig

    sc = short("shoulder-elbow-s2", **{"controller.theta": 2.0})
    path, _ = four_channel_csv(tmp_path, sc, nan_in="triceps")
    recorded = sc.with_overrides({"emg.source": str(path), "emg.muscles": []})
    p = prepare(recorded, Rig.load("paper-x8"))
    assert {"lambda_j3", "alpha_j3", "assist_j3", "lambda_j4", "assist_j4"} <= set(p.names)
    log = lockstep(p)
    run = log["state"] <= 1
    t = log["t"]
    e = np.column_stack([log[f"q{j}"] - log[f"q_d{j}"] for j in range(1, 5)])[run]
    # The simulated motors carry the person's torque as the offline loop does: the session
    # tracks as the offline run at the same rate and θ (whose shoulder peaks at 0.066 rad).
    offline = sim.simulate(sc.with_overrides({"controller.rate_hz": 250.0}))
    assert np.abs(e).max() < 1.1 * np.abs(offline.e).max()
    window = run & (t >= 14.0) & (t < 14.5)
    assert (log["lambda_j4"][window] == 15).all()
    assert (log["assist_j4"][window].astype(int) & _core.ASSIST_EMG_FAULT).all()
    calibrated = run & (t > 10.5)
    assert (log["assist_j3"][calibrated] == 0).all() and (log["lambda_j3"][calibrated] < 15).all()
    assert (log["lambda_j4"][calibrated & (t > 16)] < 15).any()
    # The paper's scenario keeps its row: one adapted joint, its columns beside the old ones.
    one = prepare(Scenario.load("paper-aan-s2"), Rig.load("paper-x8"))
    assert one.names[-3:] == ["lambda_j4", "alpha_j4", "assist_j4"]


def test_a_live_multi_channel_stream_feeds_each_joint(tmp_path):
    """Four channels from one LSL stream, picked by label in the controller's order."""
    from test_lsl import Outlet
    from test_runtime import rig

    from aanexo.runtime.log import read_log
    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.session import Session

    sc = short("shoulder-elbow-s2", **{"controller.theta": 2.0, "emg.calibration_s": 1.0})
    _, rec = four_channel_csv(tmp_path, sc)
    out_path = tmp_path / "s.mcap"
    with Outlet(rec.samples, rec.fs, labels=list(rec.channels)) as out:
        p = prepare(sc, rig(), duration=3.0)
        s = Session(p, motors="sim", emg=f"lsl:{out.name}", log=out_path, status=None)
        summary = s.run()
    assert summary.exit_status == 0
    log = read_log(out_path)
    x = np.concatenate([np.array(m["samples"], dtype=float) for m in log["topics"]["/emg"]])
    assert x.shape[1] == 4
    order = [rec.channels.index(c) for c in s.p.built.wiring.specs]
    sent = np.concatenate([c for _, c in out.sent])[:, order]
    first = int(np.flatnonzero(sent[:, 0] == x[0, 0])[0])
    assert np.array_equal(x, sent[first : first + len(x)])
    ticks = log["topics"]["/tick"]
    lam3 = np.array([r["lambda_j3"] for r in ticks])
    lam4 = np.array([r["lambda_j4"] for r in ticks])
    assert (lam3 < 15).any() and (lam4 < 15).any()


def test_every_field_of_the_foxglove_layout_is_a_column_of_the_log_row():
    import json
    from pathlib import Path

    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.rig import Rig

    layout = json.loads((Path(__file__).parents[1] / "docs" / "foxglove_layout.json").read_text())
    fields = {
        p["value"].split(".", 1)[1]
        for panel in layout["configById"].values()
        for p in panel.get("paths", [])
        if p["value"].startswith("/tick.")
    }
    rig = Rig.load("paper-x8")
    theta = {"controller.theta": 2.0}
    names = set(prepare(Scenario.load("paper-aan-s2").with_overrides(theta), rig).names)
    multi = set(prepare(Scenario.load("shoulder-elbow-s1").with_overrides(theta), rig).names)
    assert fields <= names | multi, fields - names - multi
    assert {"lambda_j3", "lambda_j4", "assist_j3"} <= fields & multi
