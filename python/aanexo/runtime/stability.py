"""Is a scenario's sliding-mode law stable at the runtime's rate?

Inside its boundary layer the law of Eq. 12 is linear. With the model exact, each joint's error
obeys ``ë = −Λ ė − a (ė + Λ e)`` with ``a = K / (θ M_jj)``: the surface decays at the rate ``a``.
In continuous time any ``a > 0`` is stable; on a real rig the command is held for a tick (zero-
order hold), computed from the replies to the previous tick's requests (one tick of delay), with
the velocity from the α-β filter (:mod:`aanexo._core` ``JointEstimator``). This module builds that
discrete loop per joint — plant ``(e, ė)``, filter ``(q̂, v̂)``, the delayed measurement — and
reports its poles. The worst case takes the smallest ``M_jj`` along the trajectory and the gain
``K ≥ η + d + ρ|g|``.

A loop with poles outside the unit circle is unstable; one whose least damped oscillating pole
has a damping ratio under 0.2 rings (chatter, in practice): ``aanexo run`` refuses both, before
any torque, naming the smallest θ that passes. :func:`theta_for` finds the boundary
layer that restores a damping ratio of 0.3. On the paper model at 250 Hz with the 25 Hz velocity
filter, joint 4 (the elbow) is unstable with the paper's θ = 0.5, rings at θ = 1 (damping 0.04)
and is damped 0.26 at θ = 2; see ``docs/runtime.md`` for what that does to the tracking.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_DAMPING = 0.2
TARGET_DAMPING = 0.3


def loop_matrix(a: float, lam: float, dt: float, bandwidth_hz: float) -> np.ndarray:
    """The tick-to-tick map of the state ``[e, ė, q̂, v̂, y]`` (``y``: the last measurement)."""
    r = math.exp(-2 * math.pi * bandwidth_hz * dt)
    alpha, beta = 1 - r * r, (1 - r) ** 2

    def step(s: np.ndarray) -> np.ndarray:
        e, ed, qh, vh, y = s
        qh = qh + dt * vh
        res = y - qh
        qh, vh = qh + alpha * res, vh + beta / dt * res
        u = -lam * vh - a * (vh + lam * qh)
        return np.array([e + dt * ed + 0.5 * dt * dt * u, ed + dt * u, qh, vh, e])

    return np.column_stack([step(col) for col in np.eye(5)])


def damping(a: float, lam: float, dt: float, bandwidth_hz: float) -> tuple[float, float]:
    """``(spectral radius, smallest damping ratio of the poles)`` of the discrete loop."""
    z = np.linalg.eigvals(loop_matrix(a, lam, dt, bandwidth_hz))
    rho = float(np.abs(z).max())
    zeta = 1.0
    for p in z:
        if abs(p) < 1e-12:
            continue
        s = np.log(complex(p)) / dt
        if abs(s.imag) > 1e-9:
            zeta = min(zeta, -s.real / abs(s))
    return rho, zeta if rho < 1 else -1.0


@dataclass
class JointCheck:
    joint: int  # 1-based
    a: float  # 1/s: K / (θ M_jj), worst case
    radius: float
    damping: float
    theta: float
    theta_needed: float | None  # the θ for TARGET_DAMPING, when θ is too small
    theta_passing: float | None = None  # the smallest θ that passes (MIN_DAMPING), likewise

    @property
    def ok(self) -> bool:
        return self.radius < 1 and self.damping >= MIN_DAMPING

    def describe(self, rate: float, hint: bool = True) -> str:
        state = "unstable" if self.radius >= 1 else f"damping ratio {self.damping:.2f}"
        line = (
            f"joint {self.joint}: at {rate:g} Hz with theta = {self.theta:g} the sliding surface "
            f"decays at up to {self.a:.0f} 1/s and the sampled loop is {state}"
        )
        if hint and not self.ok and self.theta_needed is not None:
            line += f"; theta >= {self.theta_needed:.2g} gives damping {TARGET_DAMPING}"
        return line


def theta_for(
    k: float, m: float, lam: float, dt: float, bandwidth_hz: float, target: float = TARGET_DAMPING
) -> float | None:
    """The smallest θ whose loop has damping ≥ ``target`` (bisection), or None."""
    lo, hi = 1e-4, 1e4

    def good(theta: float) -> bool:
        rho, z = damping(k / (theta * m), lam, dt, bandwidth_hz)
        return rho < 1 and z >= target

    if not good(hi):
        return None
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if good(mid) else (mid, hi)
    return hi


def check(model, theta, eta, dist, lam, rho, traj, rate: float, bandwidth_hz: float):
    """Per joint, the worst case over ``traj``'s poses (sampled every 0.1 s)."""
    n = model.dof
    ts = np.arange(0.0, max(traj.duration, 0.1), 0.1)
    qs, _, _ = traj.sample(ts)
    m_min = np.full(n, np.inf)
    g_max = np.zeros(n)
    for q in qs:
        m_min = np.minimum(m_min, np.diag(model.mass_matrix(q)))
        g_max = np.maximum(g_max, np.abs(model.gravity(q)))
    dt = 1.0 / rate
    out = []
    for j in range(n):
        k = eta[j] + dist[j] + rho * g_max[j]
        a = k / (theta[j] * m_min[j])
        radius, zeta = damping(a, lam[j], dt, bandwidth_hz)
        c = JointCheck(j + 1, a, radius, zeta, float(theta[j]), None)
        if not c.ok:
            c.theta_needed = theta_for(k, m_min[j], lam[j], dt, bandwidth_hz)
            c.theta_passing = theta_for(k, m_min[j], lam[j], dt, bandwidth_hz, MIN_DAMPING)
        out.append(c)
    return out
