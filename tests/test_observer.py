"""The momentum observer's τ_ext against the known external torque of a simulation."""

from __future__ import annotations

import numpy as np
import pytest

import aanexo
from aanexo import assemble


def external(r: aanexo.Result) -> np.ndarray:
    """The simulated external torque per tick: the human's plus the scenario's sinusoidal
    disturbances (the paper's 0.5 N·m on the elbow)."""
    ext = r.tau_human.copy()
    for d in assemble.disturbances(r.scenario):
        ext[:, d["joint"]] += d["amplitude"] * np.sin(
            2 * np.pi * (r.t + 0.5 * (r.t[1] - r.t[0])) / d["period"] + d["phase"]
        )
    return ext


def low_pass(x: np.ndarray, gain: float, dt: float) -> np.ndarray:
    """The observer's own filter, ṙ = K (τ_ext − r), discretised as it is (implicit Euler)."""
    y = np.zeros_like(x)
    a = gain * dt / (1 + gain * dt)
    for k in range(1, len(x)):
        y[k] = y[k - 1] + a * (x[k] - y[k - 1])
    return y


def rel_rms(est: np.ndarray, truth: np.ndarray) -> float:
    return float(np.sqrt(np.mean((est - truth) ** 2)) / np.sqrt(np.mean(truth**2)))


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_with_the_true_model_tau_ext_follows_the_external_torque(k):
    sc = aanexo.Scenario.load(f"shoulder-elbow-s{k}").with_overrides({"model.uncertainty": "none"})
    r = aanexo.simulate(sc)
    dt = float(r.t[1] - r.t[0])
    truth = external(r)[:-1]  # τ_ext at tick k: the torque over the tick before
    est = r.tau_ext[1:]
    for j in (2, 3):  # the shoulder and the elbow, which the person drives
        # Through its own first-order filter the estimate is the external torque...
        assert rel_rms(est[:, j], low_pass(truth[:, j], 20.0, dt)) < 0.02, j
        # ... and the person's torque, on the shoulder where nothing else pushes, within 10 %
        # (the elbow also carries the 0.5 N·m disturbance at 0.5 Hz, which the 3.2 Hz filter
        # lags by 16 % of its amplitude).
        assert rel_rms(est[:, j], truth[:, j]) < (0.10 if j == 2 else 0.16), j
    assert r.metrics["observer_error"][2] < 0.10
    # Joints nobody pushes read (almost) nothing.
    assert np.abs(est[:, :2]).max() < 1e-6


def test_the_observer_sees_the_models_error_too():
    # The scenario's plant is 20 % lighter than the controller's model: τ_ext is far from the
    # human torque, by the gravity the model overestimates.
    r = aanexo.simulate(aanexo.Scenario.load("shoulder-elbow-s1"))
    assert r.metrics["observer_error"][3] > 0.5
    assert r.metrics["work_share_source"] == "simulated"


def test_a_session_on_simulated_motors_estimates_the_work_shares():
    """The simulated motors carry the person's torque; the session, which does not measure it,
    estimates who did the work from the observer, within 5 percentage points of the offline
    run's true shares (the true model, no test disturbance: the observer would count it as the
    person's)."""
    from aanexo.runtime.lockstep import lockstep
    from aanexo.runtime.prepare import prepare
    from aanexo.runtime.review import tracking_result
    from aanexo.runtime.rig import Rig

    sc = aanexo.Scenario.load("shoulder-elbow-s1").with_overrides(
        {
            "model.uncertainty": "none",
            "controller.theta": 2.0,
            "controller.rate_hz": 250.0,
            "disturbance.0.amplitude": 0.0,
        }
    )
    offline = aanexo.simulate(sc)
    session = tracking_result(sc, lockstep(prepare(sc, Rig.load("paper-x8"))))
    assert offline.metrics["work_share_source"] == "simulated"
    assert session.metrics["work_share_source"] == "estimated"
    for key in ("exo_work_share", "exo_impulse_share"):
        true, est = offline.metrics[key], session.metrics[key]
        assert est[:2] == [1.0, 1.0]  # below the observer's noise floor: not driven
        for j in (2, 3):
            assert abs(est[j] - true[j]) < 0.05, (key, j, est[j], true[j])
