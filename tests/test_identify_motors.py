"""Identification through the runtime: an excitation designed by ``aanexo excite`` runs on the
simulated RMD-X8 motors in lock-step at 250 Hz (their current rounding, reply delay and own
friction), the torque taken from the replied currents × kt as from a session log; the identified
model predicts a held-out run on the same motors (benchmarks/identification.py has the 60 s
version and the tracking comparison)."""

from __future__ import annotations

import numpy as np
import pytest
from test_identify import true_plant

import aanexo
from aanexo.cli import main
from aanexo.identify import fit, identify
from aanexo.identify.data import from_ticks
from aanexo.runtime.lockstep import lockstep
from aanexo.runtime.prepare import prepare
from aanexo.runtime.rig import Rig

SIM_MOTOR_VISCOUS = 0.05  # the simulated motors' own friction (hw/sim_motor.rs)


def on_motors(sc: aanexo.Scenario, rig: Rig, name: str):
    kt = np.array([m.kt for m in sorted(rig.motors, key=lambda m: m.joint)])
    return from_ticks(lockstep(prepare(sc, rig)), name, kt=kt, kt_from=rig.source)


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    d = tmp_path_factory.mktemp("ident")
    truth = true_plant()
    truth.to_toml(d / "truth.toml")
    plant = {"model.plant": str(d / "truth.toml"), "model.uncertainty": "none"}
    assert main(["excite", "paper", "--out", str(d / "e.toml"), "--duration", "30"]) == 0
    rig = Rig.load("paper-x8")
    fitting = on_motors(aanexo.Scenario.load(d / "e.toml").with_overrides(plant), rig, "excite")
    held = aanexo.Scenario.load("paper-smc").with_overrides(
        {**plant, "controller.theta": 2.0, "disturbance.0.amplitude": 0.0, "scenario.duration": 40}
    )
    ident = identify([fitting], aanexo.Model.paper())
    ident.model.to_toml(d / "model.toml")
    return truth, ident, ident.prepare([on_motors(held, rig, "held out")]), d


def test_the_identified_model_predicts_the_held_out_elbow(result):
    _, ident, s, _ = result
    moving = np.sqrt((s.qd**2).mean(0)) > 0.05
    assert moving.tolist() == [False, False, False, True]

    def rel(which, j):
        e = ident.predict(which, s)[:, j] - s.tau[:, j]
        return np.sqrt((e**2).mean()) / np.sqrt((s.tau[:, j] ** 2).mean())

    assert rel("identified", 3) <= 0.10 and rel("prior", 3) >= 0.30
    assert rel("identified", 2) <= 0.10  # the shoulder holds the upper arm's weight


def test_bodies_are_physical_and_friction_is_near_the_truth(result):
    truth, ident, _, _ = result
    assert all(fit.is_physical(ident.phi[10 * i : 10 * i + 10]) for i in range(4))
    assert ident.model.validate() == []
    got = ident.model.joint_parameters().reshape(4, 3)
    want = truth.joint_parameters().reshape(4, 3)
    want[:, 0] += SIM_MOTOR_VISCOUS
    np.testing.assert_allclose(got[:, :2], want[:, :2], rtol=0.25)


def test_the_loop_closes_the_session_runs_with_the_identified_model(result, tmp_path):
    """``--set model.controller=DIR/model.toml``: the runtime's checks now see the real arm. The
    rig's default stop law passes them on it (its damping is at least a damping ratio of 0.5 on
    each joint's inertia, the identified one's too: it once had to be raised by hand); the
    session on the true arm tracks far closer than with the prior."""
    *_, d = result
    base = {
        "model.plant": str(d / "truth.toml"),
        "model.uncertainty": "none",
        "controller.theta": 2.0,
        "scenario.duration": 30,
    }
    sc = aanexo.Scenario.load("paper-smc").with_overrides(
        {**base, "model.controller": str(d / "model.toml")}
    )
    rig = Rig.load("paper-x8")
    prepare(sc, rig)  # not refused
    errors = {}
    for which, model in (("identified", str(d / "model.toml")), ("prior", "paper")):
        log = lockstep(prepare(sc.with_overrides({"model.controller": model}), rig))
        run = log["state"] <= 1
        assert log["cause"][-1] == 1  # the end of the trajectory
        errors[which] = np.abs(log["q4"] - log["q_d4"])[run].max()
    assert errors["identified"] < 0.5 * errors["prior"], errors
