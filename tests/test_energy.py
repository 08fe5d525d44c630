"""Unforced motion conserves energy under a fine integrator (scipy's DOP853)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from helpers import pinocchio_of
from scipy.integrate import solve_ivp

import aanexo


def test_unforced_motion_conserves_energy():
    model = aanexo.Model.paper()
    pm, pd, _ = pinocchio_of(model)
    n = model.dof
    zero = np.zeros(n)

    def rhs(_t, x):
        return np.concatenate([x[n:], model.forward_dynamics(x[:n], x[n:], zero)])

    def energy(x):
        q, qd = x[:n], x[n:]
        kinetic = 0.5 * qd @ model.mass_matrix(q) @ qd
        return kinetic + pin.computePotentialEnergy(pm, pd, q)

    x0 = np.array([0.3, -0.4, 0.5, 1.0, 1.5, -1.0, 2.0, -2.5])
    sol = solve_ivp(
        rhs,
        (0.0, 3.0),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        dense_output=False,
        t_eval=np.linspace(0, 3, 31),
    )
    assert sol.success
    e = np.array([energy(x) for x in sol.y.T])
    drift = np.abs(e - e[0]).max()
    # The motion is violent (kinetic energy ~ 1 J swapping with potential): the drift is
    # integration error only.
    assert np.ptp([0.5 * x[n:] @ model.mass_matrix(x[:n]) @ x[n:] for x in sol.y.T]) > 0.1
    assert drift < 1e-8 * max(1.0, abs(e[0])), drift
