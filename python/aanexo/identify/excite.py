"""The excitation for identification: a finite Fourier series per joint (Swevers, Ganseman,
Tükel, De Schutter & Van Brussel 1997), its coefficients chosen for a well-conditioned base
regressor within the limits.

Joint ``j`` follows

    q_j(t) = offset_j + s(t) · Σ_{l=1..L} [ a_jl/(ω l) · sin(ω l t) − b_jl/(ω l) · cos(ω l t) ]

with ``ω = 2π / period_s``, over ``periods`` periods; ``a`` and ``b`` are in rad/s (the
velocity's Fourier coefficients). The envelope ``s`` rises from 0 to 1 over the first
``ramp_periods`` periods and falls back over the last ones (smootherstep ``6x⁵ − 15x⁴ + 10x³``),
so the motion starts and ends at the offset at rest, and the amplitude grows gently: the prior
knows the exoskeleton but not the person, whose arm can triple the gravity torque.

The design (:func:`design`) maximises the information of the motion: the condition number of
the base regressor (rows weighted by each joint's torque limit) over one steady period, by SLSQP
from a random start (``seed``), subject to the position, velocity and acceleration limits (the
subject's where given, inside the rig's soft margin) and to the torque limit with a margin: the
prior's torque times ``load_factor`` at most ``torque_fraction`` of each joint's limit (the rest
is the sliding mode's headroom).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aanexo.identify import base as basemod
from aanexo.identify.errors import IdentifyError


def envelope(t, period_s: float, periods: int, ramp_periods: int):
    """``s(t)``, ``ṡ(t)``, ``s̈(t)``: 0 → 1 over the first ``ramp_periods`` periods, 1 → 0
    over the last ones (smootherstep), 1 in between.

    >>> s, sd, sdd = envelope(np.array([0.0, 5.0, 10.0, 30.0, 60.0]), 10.0, 6, 1)
    >>> s.round(3).tolist(), abs(float(sd[0])), abs(float(sd[-1]))
    ([0.0, 0.5, 1.0, 1.0, 0.0], 0.0, 0.0)
    """
    t = np.asarray(t, dtype=float)
    total = period_s * periods
    if ramp_periods <= 0:
        one = np.ones_like(t)
        return one, 0 * t, 0 * t
    r = period_s * ramp_periods
    s, sd, sdd = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
    for x, sign, mask in (
        (t / r, 1.0, t < r),
        ((total - t) / r, -1.0, t > total - r),
    ):
        x = np.clip(x, 0.0, 1.0)
        v = x**3 * (10 - 15 * x + 6 * x**2)
        dv = 30 * x**2 * (1 - x) ** 2 / r
        ddv = 60 * x * (1 - x) * (1 - 2 * x) / r**2
        s = np.where(mask, v, s)
        sd = np.where(mask, sign * dv, sd)
        sdd = np.where(mask, ddv, sdd)
    return s, sd, sdd


@dataclass
class Fourier:
    """A ``kind = "fourier"`` trajectory (see the module's description); angles in rad."""

    period_s: float
    periods: int
    ramp_periods: int
    offset: np.ndarray
    a: np.ndarray
    b: np.ndarray

    @property
    def dof(self) -> int:
        return len(self.offset)

    @property
    def harmonics(self) -> int:
        return self.a.shape[1]

    @property
    def duration(self) -> float:
        return self.period_s * self.periods

    def sample(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``q``, ``q̇``, ``q̈`` at times ``t`` (s), each of shape ``(len(t), n)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w = 2 * np.pi / self.period_s
        wl = w * np.arange(1, self.harmonics + 1)
        sin, cos = np.sin(np.outer(t, wl)), np.cos(np.outer(t, wl))  # (T, L)
        f = sin @ (self.a / wl).T - cos @ (self.b / wl).T  # (T, n)
        fd = cos @ self.a.T + sin @ self.b.T
        fdd = -sin @ (self.a * wl).T + cos @ (self.b * wl).T
        s, sd, sdd = (x[:, None] for x in envelope(t, self.period_s, self.periods,
                                                    self.ramp_periods))  # fmt: skip
        q = self.offset + s * f
        qd = sd * f + s * fd
        qdd = sdd * f + 2 * sd * fd + s * fdd
        return q, qd, qdd

    def table(self) -> dict:
        """The scenario's ``[trajectory]`` table."""
        return {
            "kind": "fourier",
            "period_s": float(self.period_s),
            "periods": int(self.periods),
            "ramp_periods": int(self.ramp_periods),
            "offset_deg": [float(np.rad2deg(x)) for x in self.offset],
            "a": [[float(v) for v in row] for row in self.a],
            "b": [[float(v) for v in row] for row in self.b],
        }


@dataclass
class Limits:
    """What the excitation must stay within, per joint (rad, rad/s, rad/s², N·m)."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray


#: Defaults of a rehabilitation exoskeleton with a person in it (not the motors' limits).
MAX_SPEED = 1.5  # rad/s
MAX_ACCELERATION = 5.0  # rad/s²
MAX_EXCURSION_DEG = 60.0  # from the offset, for a joint with a wide (or no) limit
EXTRA_MARGIN_DEG = 5.0  # inside the rig's soft limits


def limits_for(
    model,
    *,
    subject=None,
    rig=None,
    max_speed: float = MAX_SPEED,
    max_acceleration: float = MAX_ACCELERATION,
    max_excursion_deg: float = MAX_EXCURSION_DEG,
) -> Limits:
    """The model's limits narrowed by the subject's (``aanexo.runtime.subject``), kept inside
    the rig's soft limits (its ``soft_margin_deg``, default 5°) and 5° more, and within
    ``max_excursion_deg`` of the middle; speed and acceleration capped at ``max_speed`` and
    ``max_acceleration``; the torque at the model's (and subject's, and rig's rated) limit."""
    from aanexo.runtime.rig import SAFETY_DEFAULTS
    from aanexo.runtime.subject import effective_limits

    lim = np.array(effective_limits(model, subject), dtype=float)
    margin_deg = (rig.safety if rig is not None else SAFETY_DEFAULTS)["soft_margin_deg"]
    margin = math.radians(float(margin_deg) + EXTRA_MARGIN_DEG)
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi) + margin
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi) - margin
    if np.any(lo >= hi):
        j = int(np.flatnonzero(lo >= hi)[0])
        raise IdentifyError(f"joint {j + 1}: no room to move inside the limits less the margin")
    mid = 0.5 * (lo + hi)
    half = np.minimum(0.5 * (hi - lo), math.radians(max_excursion_deg))
    torque = lim[:, 3].copy()
    if rig is not None:
        for m in rig.motors:
            if 1 <= m.joint <= len(torque):
                torque[m.joint - 1] = min(torque[m.joint - 1], m.rated_torque)
    n = len(lim)
    return Limits(
        mid - half,
        mid + half,
        np.minimum(lim[:, 2], max_speed),
        np.full(n, float(max_acceleration)),
        torque,
    )


@dataclass
class Design:
    """The designed excitation and what it achieves."""

    fourier: Fourier
    limits: Limits
    #: The condition number of the weighted base regressor over a steady period (and of the
    #: random start the optimiser began from).
    condition: float
    start_condition: float
    #: Per joint: the largest |q − offset|, |q̇|, |q̈| and the prior's |τ| along the trajectory.
    excursion: np.ndarray
    speed: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray
    load_factor: float
    torque_fraction: float
    iterations: int
    message: str
    notes: list[str] = field(default_factory=list)


#: Samples of the steady period (the information and the limits) and of each ramp period.
STEADY_SAMPLES = 80
RAMP_SAMPLES = 40
#: The limit the design keeps on its samples, as a fraction of the real one: between them
#: (16 a cycle of the 5th harmonic) a peak can rise by 1 − cos(π/16) ≈ 2 %; and the optimiser,
#: which ends within about 1e-6 of its constraints, is given a little less.
WITHIN = 0.98
TIGHTER = 0.975


def periods_for(duration: float, period_s: float, ramp_periods: int = 1) -> tuple[int, str | None]:
    """How many periods a design of ``duration`` s has (whole periods, at least a ramp up, one
    steady period and a ramp down), and, when that is not ``duration``, a line that says why.

    >>> periods_for(60.0, 10.0)
    (6, None)
    >>> periods_for(5.0, 10.0)[0]
    3
    """
    least = 2 * ramp_periods + 1
    periods = max(int(round(duration / period_s)), least)
    total = periods * period_s
    if abs(total - duration) <= 1e-9 * max(duration, 1.0):
        return periods, None
    if periods == least and duration < total:
        why = (
            f"duration {duration:g} s: the excitation is {total:g} s, the shortest there is with "
            f"periods of {period_s:g} s ({ramp_periods} to ramp up, one steady, {ramp_periods} "
            f"to ramp down); for a shorter one shorten the period (--period "
            f"{duration / least:.3g} gives about {duration:g} s, with faster harmonics)"
        )
    else:
        why = (
            f"duration {duration:g} s: the excitation is {total:g} s, a whole number of periods "
            f"({periods} of {period_s:g} s)"
        )
    return periods, why


class _Problem:
    """The design problem, evaluated for a batch of coefficient vectors at once (one regressor
    call for a point and its finite differences)."""

    def __init__(self, model, lim: Limits, period_s, periods, ramp, harmonics, load, frac):
        self.model, self.lim = model, lim
        self.n, self.L = model.dof, harmonics
        self.period_s, self.periods, self.ramp = period_s, periods, ramp
        self.mid = 0.5 * (lim.lower + lim.upper)
        self.half = 0.5 * (lim.upper - lim.lower)
        self.load, self.frac = load, frac
        self.bp = basemod.base_parameters(model)
        self.phi = basemod.parameters(model)
        # One steady period (every steady period is the same) for the information and the
        # limits, and each ramp period (where the envelope moves) for the limits.
        steady = (ramp + np.arange(0, 1, 1 / STEADY_SAMPLES)) * period_s
        ramps = [k + np.arange(0, 1, 1 / RAMP_SAMPLES) for k in range(ramp)]
        ramps += [periods - ramp + k + np.arange(0, 1, 1 / RAMP_SAMPLES) for k in range(ramp)]
        self.t = np.concatenate([steady, *(r * period_s for r in ramps)])
        self.info = np.arange(len(steady))
        self.weight = 1.0 / lim.torque
        self._cache: dict[bytes, tuple[float, np.ndarray]] = {}

    def fourier(self, x) -> Fourier:
        """``x`` = [a (n·L), b (n·L), offset − middle of the range (n)]."""
        x = np.asarray(x)
        k = self.n * self.L
        a, b = x[: 2 * k].reshape(2, self.n, self.L)
        return Fourier(self.period_s, self.periods, self.ramp, self.mid + x[2 * k :], a, b)

    def states(self, x):
        return self.fourier(x).sample(self.t)

    def evaluate(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each row of ``xs``: the log condition number, and per sample, kind (position,
        speed, acceleration, torque) and joint how much of its limit the motion uses (≤ 1 is
        within)."""
        xs = np.atleast_2d(xs)
        k, m, n = len(xs), len(self.t), self.n
        st = [self.states(x) for x in xs]
        q, qd, qdd = (np.concatenate([s[i] for s in st]) for i in range(3))
        y = basemod.regressor(self.model, q, qd, qdd)
        tau = (y @ self.phi).reshape(k, m, n)
        wb = self.bp.columns(y).reshape(k, m, n, -1)[:, self.info]
        wb = (wb * self.weight[None, None, :, None]).reshape(k, len(self.info) * n, -1)
        # cond(W) = √(λ_max / λ_min) of WᵀW: a 32×32 eigenproblem instead of an SVD.
        ev = np.linalg.eigvalsh(np.einsum("kri,krj->kij", wb, wb))
        with np.errstate(divide="ignore", invalid="ignore"):
            logc = 0.5 * (np.log(ev[:, -1]) - np.log(ev[:, 0]))
        logc = np.where(np.isfinite(logc), logc, 1e3)
        q, qd, qdd = (x.reshape(k, m, n) for x in (q, qd, qdd))
        lim = self.lim
        # Every sample's: the optimiser linearises each (a maximum over samples would jump).
        ratios = np.concatenate(
            [
                np.abs(q - self.mid) / self.half,
                np.abs(qd) / lim.velocity,
                np.abs(qdd) / lim.acceleration,
                self.load * np.abs(tau) / (self.frac * lim.torque),
            ],
            axis=1,
        )
        return logc, ratios.reshape(k, -1)

    def at(self, x) -> tuple[float, np.ndarray]:
        key = np.asarray(x, dtype=float).tobytes()
        if key not in self._cache:
            c, r = self.evaluate(np.asarray(x, dtype=float)[None])
            self._cache = {key: (float(c[0]), r[0])}
        return self._cache[key]

    def gradients(self, x) -> tuple[np.ndarray, np.ndarray]:
        """Forward differences of the log condition number and of the ratios."""
        x = np.asarray(x, dtype=float)
        h = 1e-6 * np.maximum(1.0, np.abs(x))
        c, r = self.evaluate(np.vstack([x, x + np.diag(h)]))
        return (c[1:] - c[0]) / h, ((r[1:] - r[0]) / h[:, None]).T

    def feasible(self, x) -> bool:
        return bool(self.at(x)[1].max() <= WITHIN)

    def largest(self, make) -> float:
        """The largest ``u`` in [0, 1] for which ``make(u)`` is within every limit (bisection;
        0 when none is)."""
        if self.feasible(make(1.0)):
            return 1.0
        if not self.feasible(make(0.0)):
            return 0.0
        lo, hi = 0.0, 1.0
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.feasible(make(mid)) else (lo, mid)
        return lo


def design(
    model,
    *,
    limits: Limits | None = None,
    period_s: float = 10.0,
    duration: float = 60.0,
    ramp_periods: int = 1,
    harmonics: int = 5,
    load_factor: float = 3.0,
    torque_fraction: float = 0.6,
    seed: int = 0,
    max_iter: int = 100,
    progress=None,
) -> Design:
    """An excitation for ``model`` (the prior) within ``limits`` (default :func:`limits_for`
    the model alone): ``duration`` s rounded to whole periods (at least ``2·ramp_periods + 1``;
    :func:`periods_for`, whose line is then among the design's ``notes``).
    ``progress`` is called with a line every ten iterations."""
    from scipy import optimize

    if not (math.isfinite(period_s) and period_s > 0):
        raise IdentifyError(f"period: must be > 0 s, got {period_s}")
    if harmonics < 1:
        raise IdentifyError(f"harmonics: must be 1 or more, got {harmonics}")
    if ramp_periods < 0:
        raise IdentifyError(f"ramp periods: must be 0 or more, got {ramp_periods}")
    if not (math.isfinite(duration) and duration > 0):
        raise IdentifyError(f"duration: must be > 0 s, got {duration}")
    if not (load_factor >= 1 and 0 < torque_fraction <= 1):
        raise IdentifyError("load factor must be >= 1 and the torque fraction in (0, 1]")
    periods, rounded = periods_for(duration, period_s, ramp_periods)
    lim = limits or limits_for(model)
    p = _Problem(model, lim, period_s, periods, ramp_periods, harmonics, load_factor,
                 torque_fraction)  # fmt: skip
    rng = np.random.default_rng(seed)
    n, L = model.dof, harmonics
    # The start: the offsets at the middle of the range, or as far toward it from the model's
    # zero (the paper's arm hanging down) as the torque limit allows; a random motion, its
    # harmonics falling off, scaled into the limits.
    rest = np.clip(-p.mid, -0.9 * p.half, 0.9 * p.half)  # the zero pose, inside the range
    zero = np.zeros(2 * n * L)
    u = p.largest(lambda u: np.concatenate([zero, (1 - u) * rest]))
    if u == 0.0 and not p.feasible(np.concatenate([zero, rest])):
        raise IdentifyError(
            "the prior's torque at rest is over the torque limit with the margin (check the "
            "torque limits, --load-factor and --torque-fraction)"
        )
    offset = (1 - (0.5 * u if u < 1 else 1.0)) * rest  # room left for the motion
    # Each joint's motion in turn as large as the limits allow with the others', then 80 % of
    # it (one joint's tight limit does not keep the others still).
    coef = rng.standard_normal((2, n, L)) / np.arange(1, L + 1)
    scaled = np.zeros_like(coef)
    for j in range(n):

        def with_joint(k, j=j):
            c = scaled.copy()
            c[:, j] = k * coef[:, j]
            return np.concatenate([c.ravel(), offset])

        scaled[:, j] = 0.8 * p.largest(with_joint) * coef[:, j]
    if not scaled.any():
        raise IdentifyError("no motion fits the limits (check the torque limits)")
    x0 = np.concatenate([scaled.ravel(), offset])

    seen = [x0]

    def step(xk):
        seen.append(np.array(xk))
        if progress and len(seen) % 10 == 1:
            c, r = p.at(xk)
            progress(f"iteration {len(seen) - 1}: condition number {math.exp(c):.4g}, "
                     f"{100 * r.max():.0f} % of the tightest limit")  # fmt: skip

    res = optimize.minimize(
        lambda x: p.at(x)[0],
        x0,
        jac=lambda x: p.gradients(x)[0],
        method="SLSQP",
        constraints=[
            {
                "type": "ineq",
                "fun": lambda x: TIGHTER - p.at(x)[1],  # the optimiser's slack inside
                "jac": lambda x: -p.gradients(x)[1],
            }
        ],
        options={"maxiter": max_iter, "ftol": 1e-4},
        callback=step,
    )
    seen.append(res.x)
    # The best iterate within the limits, an iterate slightly outside shrunk into them.
    notes = [rounded] if rounded else []
    m = 2 * n * L
    best, best_c = x0, p.at(x0)[0]
    for xk in seen[-10:]:
        k = (
            1.0
            if p.feasible(xk)
            else p.largest(lambda k, xk=xk: np.concatenate([k * xk[:m], xk[m:]]))
        )
        cand = np.concatenate([k * xk[:m], xk[m:]])
        if k > 0 and p.feasible(cand) and p.at(cand)[0] < best_c:
            best, best_c = cand, p.at(cand)[0]
    x = best
    if x is x0:
        notes.append("the optimiser did not improve on the start within the limits")
    q, qd, qdd = p.states(x)
    tau = (basemod.regressor(model, q, qd, qdd) @ p.phi).reshape(len(q), n)
    offset = p.fourier(x).offset
    return Design(
        p.fourier(x),
        lim,
        float(np.exp(p.at(x)[0])),
        float(np.exp(p.at(x0)[0])),
        np.abs(q - offset).max(0),
        np.abs(qd).max(0),
        np.abs(qdd).max(0),
        np.abs(tau).max(0),
        load_factor,
        torque_fraction,
        int(res.nit),
        str(res.message),
        notes,
    )


def theta_per_joint(model, fourier: Fourier, rate_hz: float, bandwidth_hz: float,
                    eta, dist, rho: float, lam) -> list[float]:  # fmt: skip
    """A boundary layer per joint at which the sliding mode is damped (``stability.theta_for``)
    along the trajectory, at the runtime's rate; 2.0 where none is found."""
    from aanexo.runtime import stability

    ts = np.arange(0.0, fourier.duration, 0.1)
    qs, _, _ = fourier.sample(ts)
    m_min = np.min([np.diag(model.mass_matrix(q)) for q in qs], axis=0)
    g_max = np.max([np.abs(model.gravity(q)) for q in qs], axis=0)
    out = []
    for j in range(model.dof):
        k = eta[j] + dist[j] + rho * g_max[j]
        th = stability.theta_for(k, m_min[j], lam[j], 1.0 / rate_hz, bandwidth_hz)
        out.append(round(1.25 * th, 3) if th is not None else 2.0)
    return out


def scenario_text(d: Design, model, model_ref: str, *, rate_hz: float, runtime_rate_hz: float,
                  bandwidth_hz: float, name: str = "excite") -> str:  # fmt: skip
    """A scenario for ``aanexo simulate`` and ``aanexo run``: the paper's sliding mode at a
    damped θ, no assistance, no sEMG, no disturbance, the designed trajectory."""
    from aanexo._files import dump_toml

    n = model.dof
    lam, eta = [15.0] * n, [4.0] * n
    dist, rho = [0.0] * n, 0.2
    theta = theta_per_joint(model, d.fourier, runtime_rate_hz, bandwidth_hz, eta, dist, rho, lam)
    f = d.fourier
    head = [
        "# An excitation for identification (aanexo excite): a finite Fourier series per joint",
        "# (Swevers et al. 1997) with a smooth start and end, designed for the condition number of",
        f"# the base regressor ({d.condition:.4g}) within the limits; the prior's torque times "
        f"{d.load_factor:g}",
        f"# stays within {100 * d.torque_fraction:g} % of each joint's limit. theta is damped at "
        f"{runtime_rate_hz:g} Hz",
        "# (the runtime's rate). Run it with a relaxed arm, then",
        "# aanexo identify LOG --model MODEL --out DIR (docs/identification.md).",
    ]
    data = {
        "scenario": {
            "name": name,
            "description": f"Excitation for identification: {f.periods} periods of "
            f"{f.period_s:g} s, {f.harmonics} harmonics",
            "duration": float(f.duration),
        },
        "model": {"controller": model_ref, "uncertainty": "none"},
        "controller": {
            "rate_hz": float(rate_hz),
            "lambda": lam,
            "eta": eta,
            "theta": theta,
            "rho": rho,
            "disturbance_bound": dist,
        },
        "trajectory": dict(f.table()),
    }
    return "\n".join(head) + "\n" + dump_toml(data)
