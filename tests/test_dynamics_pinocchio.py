"""Our dynamics against Pinocchio (an independent implementation) loading our URDF export."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers import full, pin_fext, pinocchio_of, seven_dof

import aanexo

N_STATES = 120
TOL = 1e-10


@pytest.fixture(params=["paper", "seven"])
def model(request) -> aanexo.Model:
    return aanexo.Model.paper() if request.param == "paper" else seven_dof()


def states(n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    for _ in range(N_STATES):
        yield (
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-3, 3, n),
            rng.uniform(-5, 5, n),
            rng.uniform(-2, 2, 6),
        )


def test_mass_gravity_rnea_coriolis_forward_match_pinocchio(model):
    pm, pd, tool = pinocchio_of(model)
    worst = {"M": 0.0, "g": 0.0, "rnea": 0.0, "rnea_ftip": 0.0, "C": 0.0, "aba": 0.0, "h": 0.0}
    for q, qd, qdd, f_tip in states(model.dof):
        M = model.mass_matrix(q)
        worst["M"] = max(worst["M"], np.abs(M - full(pin.crba(pm, pd, q))).max())
        g = model.gravity(q)
        worst["g"] = max(worst["g"], np.abs(g - pin.computeGeneralizedGravity(pm, pd, q)).max())
        tau = model.rnea(q, qd, qdd)
        worst["rnea"] = max(worst["rnea"], np.abs(tau - pin.rnea(pm, pd, q, qd, qdd)).max())
        fext = pin_fext(pm, tool, f_tip)
        tau_f = model.rnea(q, qd, qdd, f_tip=f_tip)
        ref = pin.rnea(pm, pd, q, qd, qdd, fext)
        worst["rnea_ftip"] = max(worst["rnea_ftip"], np.abs(tau_f - ref).max())
        h = model.gravity(q, f_tip=f_tip)
        ref_h = pin.rnea(pm, pd, q, np.zeros(model.dof), np.zeros(model.dof), fext)
        worst["h"] = max(worst["h"], np.abs(h - ref_h).max())
        C = model.coriolis_matrix(q, qd)
        worst["C"] = max(worst["C"], np.abs(C - pin.computeCoriolisMatrix(pm, pd, q, qd)).max())
        a = model.forward_dynamics(q, qd, tau_f, f_tip=f_tip)
        worst["aba"] = max(worst["aba"], np.abs(a - qdd).max())
        a_pin = pin.aba(pm, pd, q, qd, tau)
        worst["aba"] = max(worst["aba"], np.abs(model.forward_dynamics(q, qd, tau) - a_pin).max())
    assert all(v < TOL for v in worst.values()), worst


def test_controller_terms_equal_the_separate_calls(model):
    for q, qd, _, _ in states(model.dof, seed=7):
        M, C, g = model.controller_terms(q, qd)
        np.testing.assert_allclose(M, model.mass_matrix(q), rtol=0, atol=1e-14)
        np.testing.assert_allclose(C, model.coriolis_matrix(q, qd), rtol=0, atol=1e-14)
        np.testing.assert_allclose(g, model.gravity(q), rtol=0, atol=1e-13)


def test_coriolis_properties(model):
    """Ṁ − 2C skew (Ṁ by central differences along q̇), and C q̇ = RNEA velocity terms."""
    eps = 1e-6
    for q, qd, _, _ in list(states(model.dof, seed=3))[:30]:
        C = model.coriolis_matrix(q, qd)
        mdot = (model.mass_matrix(q + eps * qd) - model.mass_matrix(q - eps * qd)) / (2 * eps)
        N = mdot - 2 * C
        assert np.abs(N + N.T).max() < 1e-7
        vel = model.rnea(q, qd, np.zeros(model.dof)) - model.gravity(q)
        np.testing.assert_allclose(C @ qd, vel, rtol=0, atol=1e-12)


def test_tool_pose_matches_pinocchio(model):
    pm, pd, tool = pinocchio_of(model)
    for q, _, _, _ in list(states(model.dof, seed=5))[:20]:
        pin.framesForwardKinematics(pm, pd, q)
        np.testing.assert_allclose(model.tool_pose(q), pd.oMf[tool].homogeneous, atol=1e-12)
