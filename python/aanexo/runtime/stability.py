"""Is a scenario's control law stable at the runtime's rate? The laws that declare their gains
are analysed (``_core.control_laws()``'s ``analysis``): the sliding mode (``aan-fuzzy-smc``,
``smc``: :func:`check`) and PD with gravity compensation (``pd-gravity``: :func:`pd_check`).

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

PD with gravity compensation is linear everywhere: ``M_jj ë = −k_p e − k_d ė`` per joint (the
model exact, the joints decoupled), the same discrete loop with ``c0 = k_p / M_jj`` and
``c1 = k_d / M_jj``, at the joint's lightest and heaviest ``M_jj`` along the trajectory. An
unstable loop is refused, and so is one that rings (damping under 0.2), as a sliding mode's is.
On the paper's elbow at 250 Hz, ``k_p = 60`` with the default ``k_d = 4`` rings (damping 0.14:
in lock-step its torque chatters and the elbow reaches its soft limit), ``k_d = 2`` is damped
0.25, ``k_d = 8`` is unstable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_DAMPING = 0.2
TARGET_DAMPING = 0.3


def law_matrix(
    c0: float, c1: float, dt: float, bandwidth_hz: float, fine_every: int = 1
) -> np.ndarray:
    """The map over one period of the schedule (``fine_every`` ticks) of the state
    ``[e, ė, q̂, v̂, y]`` (``y``: the measurement in flight) under the linear law
    ``ë = −c1 v̂ − c0 q̂``: the fine angle is requested on the period's first tick and its reply
    corrects the α-β filter on the next tick; on the other ticks the filter only predicts."""
    r = math.exp(-2 * math.pi * bandwidth_hz * dt)
    alpha, beta = 1 - r * r, (1 - r) ** 2
    m = max(1, int(fine_every))

    def step(s: np.ndarray, k: int) -> np.ndarray:
        e, ed, qh, vh, y = s
        qh = qh + dt * vh
        if (k - 1) % m == 0:  # the reply to the period's request is in
            res = y - qh
            qh, vh = qh + alpha * res, vh + beta / dt * res
        u = -c1 * vh - c0 * qh
        y = e if k % m == 0 else y  # the request goes out
        return np.array([e + dt * ed + 0.5 * dt * dt * u, ed + dt * u, qh, vh, y])

    total = np.eye(5)
    for k in range(m):
        total = np.column_stack([step(col, k) for col in total.T])
    return total


def loop_matrix(a: float, lam: float, dt: float, bandwidth_hz: float, fine_every: int = 1):
    """The sliding-mode law inside its boundary layer, ``ë = −Λ ė − a (ė + Λ e)``."""
    return law_matrix(a * lam, lam + a, dt, bandwidth_hz, fine_every)


def poles_damping(mat: np.ndarray, period: float) -> tuple[float, float]:
    """``(spectral radius, smallest damping ratio of the oscillating poles)`` of a map over
    ``period`` s (−1 for the damping when unstable)."""
    z = np.linalg.eigvals(mat)
    rho = float(np.abs(z).max())
    zeta = 1.0
    for p in z:
        if abs(p) < 1e-12:
            continue
        s = np.log(complex(p)) / period
        if abs(s.imag) > 1e-9:
            zeta = min(zeta, -s.real / abs(s))
    return rho, zeta if rho < 1 else -1.0


def damping(
    a: float, lam: float, dt: float, bandwidth_hz: float, fine_every: int = 1
) -> tuple[float, float]:
    """``(spectral radius, smallest damping ratio of the poles)`` of the discrete loop."""
    m = max(1, int(fine_every))
    return poles_damping(loop_matrix(a, lam, dt, bandwidth_hz, m), m * dt)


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
    k: float,
    m: float,
    lam: float,
    dt: float,
    bandwidth_hz: float,
    target: float = TARGET_DAMPING,
    fine_every: int = 1,
) -> float | None:
    """The smallest θ whose loop has damping ≥ ``target`` (bisection), or None."""
    lo, hi = 1e-4, 1e4

    def good(theta: float) -> bool:
        rho, z = damping(k / (theta * m), lam, dt, bandwidth_hz, fine_every)
        return rho < 1 and z >= target

    if not good(hi):
        return None
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if good(mid) else (mid, hi)
    return hi


def check(model, theta, eta, dist, lam, rho, traj, rate: float, bandwidth_hz: float, fine_every=1):
    """Per joint, the worst case over ``traj``'s poses (sampled every 0.1 s), with a fine angle
    every ``fine_every`` ticks."""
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
        radius, zeta = damping(a, lam[j], dt, bandwidth_hz, fine_every)
        c = JointCheck(j + 1, a, radius, zeta, float(theta[j]), None)
        if not c.ok:
            c.theta_needed = theta_for(k, m_min[j], lam[j], dt, bandwidth_hz, fine_every=fine_every)
            c.theta_passing = theta_for(
                k, m_min[j], lam[j], dt, bandwidth_hz, MIN_DAMPING, fine_every
            )
        out.append(c)
    return out


def stop_law_check(model, kp: float, kd: float, poses, rate, bandwidth_hz, fine_every=1):
    """The controlled stop's position law ``k_p (r − q) + k_d' (ṙ − q̇)`` (gravity compensated;
    ``k_d'`` the stop law's own damping of ``k_d`` on that inertia,
    :func:`aanexo._core.stop_law_damping`) on every joint at its lightest and heaviest ``M_jj``
    over ``poses``: per joint ``(joint, radius, damping)`` of the worst, for those below
    ``MIN_DAMPING`` or unstable."""
    from aanexo import _core

    n = model.dof
    m_lo, m_hi = np.full(n, np.inf), np.zeros(n)
    for q in poses:
        d = np.diag(model.mass_matrix(np.asarray(q, dtype=float)))
        m_lo, m_hi = np.minimum(m_lo, d), np.maximum(m_hi, d)
    dt, m = 1.0 / rate, max(1, int(fine_every))
    bad = []
    for j in range(n):
        worst = (2.0, 1.0)
        for mass in (m_lo[j], m_hi[j]):
            damp = _core.stop_law_damping(kp, kd, float(mass))
            radius, zeta = poles_damping(
                law_matrix(kp / mass, damp / mass, dt, bandwidth_hz, m), m * dt
            )
            if (radius, -zeta) > (worst[0], -worst[1]) or worst[0] == 2.0:
                worst = (radius, zeta)
        radius, zeta = worst
        if not (radius < 1 and zeta >= MIN_DAMPING):
            bad.append((j + 1, radius, zeta))
    return bad


# --- PD with gravity compensation (the law "pd-gravity") -------------------------------------


@dataclass
class PdCheck:
    """The PD law's sampled loop on one joint, ``M_jj ë = −k_p e − k_d ė`` (gravity compensated,
    the model exact), the worse of the joint's lightest and heaviest ``M_jj``."""

    joint: int  # 1-based
    kp: float
    kd: float
    m_lo: float  # kg·m², the lightest and heaviest M_jj along the trajectory
    m_hi: float
    radius: float
    damping: float
    #: The loop's tick (s), velocity filter (Hz) and fine-angle period (ticks).
    loop: tuple[float, float, int] = (0.004, 25.0, 1)
    #: The k_d nearest the given one (same k_p) with damping TARGET_DAMPING (or, failing that,
    #: MIN_DAMPING); None when no k_d damps the loop that well at this k_p.
    kd_hint: float | None = None

    @property
    def stable(self) -> bool:
        return self.radius < 1

    @property
    def ok(self) -> bool:
        return self.stable and self.damping >= MIN_DAMPING

    def describe(self, rate: float, hint: bool = True) -> str:
        state = "is unstable" if not self.stable else f"has damping ratio {self.damping:.2f}"
        line = (
            f"joint {self.joint}: at {rate:g} Hz with kp = {self.kp:g}, kd = {self.kd:g} on "
            f"M_jj {self.m_lo:.3g}..{self.m_hi:.3g} kg·m² the sampled PD loop {state}"
        )
        if self.stable and not self.ok:
            line += f" (it rings: under {MIN_DAMPING})"
        if hint and not self.ok:
            if self.kd_hint is None:
                line += f"; no kd damps it to {MIN_DAMPING} at this kp: lower kp or raise the rate"
            else:
                zeta = pd_damping(self.kp, self.kd_hint, self.m_lo, self.m_hi, *self.loop)[1]
                line += f"; kd = {self.kd_hint:g} gives damping {zeta:.2f}"
        return line


def pd_damping(
    kp: float, kd: float, m_lo: float, m_hi: float, dt: float, bandwidth_hz: float, fine_every=1
) -> tuple[float, float]:
    """``(spectral radius, damping ratio)`` of the worse of the PD loops on the inertias
    ``m_lo`` and ``m_hi``: an unstable one (the larger radius), else the less damped."""
    m = max(1, int(fine_every))
    loops = [
        poles_damping(law_matrix(kp / mass, kd / mass, dt, bandwidth_hz, m), m * dt)
        for mass in (m_lo, m_hi)
    ]
    return max(loops, key=lambda r: (r[0] >= 1, r[0] if r[0] >= 1 else -r[1]))


def _kd_hint(kp, kd, m_lo, m_hi, dt, bandwidth_hz, fine_every) -> float | None:
    """The ``k_d`` nearest ``kd`` (on a log scale, same ``kp``) that reaches TARGET_DAMPING, else
    MIN_DAMPING (None if none does); with two significant digits, on the passing side."""

    def loop(x: float) -> tuple[float, float]:
        return pd_damping(kp, x, m_lo, m_hi, dt, bandwidth_hz, fine_every)

    grid = kd * np.logspace(-3, 2, 101)
    res = [loop(x) for x in grid]
    for want in (TARGET_DAMPING, MIN_DAMPING):

        def good(r, want=want) -> bool:
            return r[0] < 1 and r[1] >= want

        passing = [k for k, r in enumerate(res) if good(r)]
        if not passing:
            continue
        k = min(passing, key=lambda i: abs(math.log(grid[i] / kd)))
        near = float(grid[k])
        # The edge between that grid point and its failing neighbour toward kd.
        step = -1 if near > kd else 1
        if 0 <= k + step < len(grid) and not good(res[k + step]):
            ok, bad = near, float(grid[k + step])
            for _ in range(40):
                mid = math.sqrt(ok * bad)
                ok, bad = (mid, bad) if good(loop(mid)) else (ok, mid)
            near = ok
        for digits in (2, 3):
            e = math.floor(math.log10(near)) - digits + 1
            x = (math.ceil if step < 0 else math.floor)(near / 10**e - 1e-9) * 10**e
            x = round(x, max(0, -e))
            if x > 0 and good(loop(x)):
                return x
        return near
    return None


def pd_check(model, kp, kd, traj, rate: float, bandwidth_hz: float, fine_every=1) -> list[PdCheck]:
    """Per joint, the PD law with gravity compensation (``pd-gravity``) at ``rate``: the sampled
    loop of :func:`law_matrix` with ``c0 = k_p / M_jj`` and ``c1 = k_d / M_jj`` at the lightest
    and the heaviest ``M_jj`` over ``traj``'s poses (sampled every 0.1 s), with the one tick of
    delay and the α-β velocity, a fine angle every ``fine_every`` ticks."""
    n = model.dof
    ts = np.arange(0.0, max(traj.duration, 0.1), 0.1)
    qs, _, _ = traj.sample(ts)
    m_lo, m_hi = np.full(n, np.inf), np.zeros(n)
    for q in qs:
        d = np.diag(model.mass_matrix(q))
        m_lo, m_hi = np.minimum(m_lo, d), np.maximum(m_hi, d)
    loop = (1.0 / rate, float(bandwidth_hz), max(1, int(fine_every)))
    out = []
    for j in range(n):
        p, d = float(kp[j]), float(kd[j])
        radius, zeta = pd_damping(p, d, m_lo[j], m_hi[j], *loop)
        c = PdCheck(j + 1, p, d, float(m_lo[j]), float(m_hi[j]), radius, zeta, loop)
        if not c.ok:
            c.kd_hint = _kd_hint(p, d, m_lo[j], m_hi[j], *loop)
        out.append(c)
    return out
