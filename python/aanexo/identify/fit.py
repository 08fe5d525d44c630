"""The two fits: weighted least squares on the base parameters, then the physically consistent
fit in the full parameters.

**Weighted least squares** (Gautier & Poignet 2001): ``τ = W_b β``, each joint's rows divided
by that joint's residual standard deviation from a first, ordinary pass; the standard deviation
of each ``β`` from ``(W_bᵀ Σ⁻¹ W_b)⁻¹`` (relative standard deviations over a few tens of percent
say that the data did not excite that combination).

**The physically consistent fit.** Every body is physical exactly when its 4×4 pseudo-inertia

    J = [[Σ, h], [hᵀ, m]],   Σ = ½ tr(I) 1 − I,  h = m c

(``I`` about the frame origin) is positive semi-definite (Wensing, Kim & Slotine 2017): mass
positive, the second moments of mass about the centre of mass those of a real distribution
(the triangle inequality). The fit is over ``J = U Uᵀ`` with ``U`` upper triangular and
exponentials on its diagonal (the log-Cholesky parametrisation of Rucker & Wensing 2022): any
ten numbers are a physical body, so ``scipy.optimize.least_squares`` searches freely. The cost
is the weighted torque residual plus a small pull toward the prior model (each parameter's
difference over its scale: the prior's mass, first moment and second moment of that body), so
the combinations the data do not determine keep the prior's values; friction and armature are
bounded below by zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The pull toward the prior: the cost of a parameter off its prior by its scale, relative to
#: the mean square weighted residual of a sample.
REGULARIZATION = 1e-4


# --- pseudo-inertia and its log-Cholesky parametrisation -------------------------------------


def pseudo_inertia(pi10) -> np.ndarray:
    """The 4×4 pseudo-inertia of one body's ten parameters
    ``[m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` (inertia about the frame origin)."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = np.asarray(pi10, dtype=float)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    j = np.zeros((4, 4))
    j[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    j[:3, 3] = j[3, :3] = (hx, hy, hz)
    j[3, 3] = m
    return j


def parameters_of(j: np.ndarray) -> np.ndarray:
    """The ten parameters of a pseudo-inertia (the inverse of :func:`pseudo_inertia`)."""
    sigma = j[:3, :3]
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array(
        [
            j[3, 3],
            j[0, 3],
            j[1, 3],
            j[2, 3],
            inertia[0, 0],
            inertia[0, 1],
            inertia[1, 1],
            inertia[0, 2],
            inertia[1, 2],
            inertia[2, 2],
        ]
    )


# θ = (α, d1, d2, d3, s12, s23, s13, t1, t2, t3):
# U = e^α [[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]].
_OFF = {4: (0, 1), 5: (1, 2), 6: (0, 2), 7: (0, 3), 8: (1, 3), 9: (2, 3)}


def _u(theta) -> np.ndarray:
    a, d1, d2, d3 = theta[:4]
    u = np.diag([np.exp(d1), np.exp(d2), np.exp(d3), 1.0])
    for k, (r, c) in _OFF.items():
        u[r, c] = theta[k]
    return np.exp(a) * u


def body_of_theta(theta) -> tuple[np.ndarray, np.ndarray]:
    """One body's ten parameters from its log-Cholesky coordinates, and their Jacobian (10×10)."""
    u = _u(theta)
    params = parameters_of(u @ u.T)
    jac = np.zeros((10, 10))
    for k in range(10):
        du = np.zeros((4, 4))
        if k == 0:
            du = u
        elif k <= 3:
            du[k - 1, k - 1] = u[k - 1, k - 1]
        else:
            r, c = _OFF[k]
            du[r, c] = u[3, 3]  # e^α
        dj = du @ u.T + u @ du.T
        jac[:, k] = parameters_of(dj)
    return params, jac


def theta_of_body(pi10) -> np.ndarray:
    """The log-Cholesky coordinates of a body with a positive-definite pseudo-inertia."""
    j = pseudo_inertia(pi10)
    flip = j[::-1, ::-1]
    low = np.linalg.cholesky(flip)  # J = P L Lᵀ P = U Uᵀ with U = P L P upper triangular
    u = low[::-1, ::-1]
    e_a = u[3, 3]
    v = u / e_a
    theta = np.zeros(10)
    theta[0] = np.log(e_a)
    theta[1:4] = np.log(np.diag(v)[:3])
    for k, (r, c) in _OFF.items():
        theta[k] = v[r, c]
    return theta


def is_physical(pi10, tol: float = 0.0) -> bool:
    """Whether a body's pseudo-inertia is positive semi-definite (eigenvalues ≥ −tol·scale)."""
    j = pseudo_inertia(pi10)
    w = np.linalg.eigvalsh(j)
    return bool(w.min() >= -tol * max(np.abs(w).max(), 1e-300))


def nearest_physical(pi10, floor: float = 1e-3) -> np.ndarray:
    """A body made physical with as little change as possible: the mass and the centre of mass
    kept, the second moments about the centre of mass raised to at least ``floor`` times their
    sum (a body that already satisfies that comes back unchanged)."""
    p = np.asarray(pi10, dtype=float).copy()
    m = max(p[0], 1e-9)
    c = p[1:4] / m
    j = pseudo_inertia(p)
    sigma_c = j[:3, :3] - m * np.outer(c, c)
    w, v = np.linalg.eigh(sigma_c)
    low = floor * max(w.sum(), 1e-12)
    if w.min() >= low:
        return p
    w = np.maximum(w, low)
    j[:3, :3] = v @ np.diag(w) @ v.T + m * np.outer(c, c)
    j[3, 3] = m
    return parameters_of(j)


# --- weighted least squares ------------------------------------------------------------------


@dataclass
class LeastSquares:
    """The weighted least-squares estimate of the base parameters."""

    beta: np.ndarray
    #: Standard deviations (NaN for a parameter held at the prior: not estimated; inf for one
    #: the data do not determine at all).
    std: np.ndarray
    #: Per joint: the residual standard deviation the rows were weighted by (N·m).
    sigma: np.ndarray
    #: The condition number of the weighted base regressor (every base column, whether fitted
    #: or held), and with unit-norm columns.
    condition: float
    condition_scaled: float
    #: How many base parameters the data determine (were fitted).
    rank: int
    #: The base parameters held at the prior's value (not fitted: the data do not determine
    #: them, :func:`undetermined`).
    fixed: np.ndarray | None = None

    @property
    def rel_std(self) -> np.ndarray:
        """Relative standard deviations, percent (inf where the data do not determine it or the
        parameter was held at the prior)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            r = 100.0 * self.std / np.abs(self.beta)
        return np.where(np.isfinite(r), r, np.inf)


def joint_of_rows(m: int, n: int) -> np.ndarray:
    """The joint of each row of a regressor stacked sample-major over ``m`` samples."""
    return np.tile(np.arange(n), m)


def _condition(a: np.ndarray) -> tuple[float, float]:
    s = np.linalg.svd(a, compute_uv=False)
    cols = np.linalg.norm(a, axis=0)
    cols[cols == 0] = 1.0
    ss = np.linalg.svd(a / cols, compute_uv=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else np.inf
    cond_s = float(ss[0] / ss[-1]) if ss[-1] > 0 else np.inf
    return cond, cond_s


def weighted_least_squares(
    wb: np.ndarray,
    y: np.ndarray,
    joint: np.ndarray,
    n: int,
    passes: int = 2,
    fixed: np.ndarray | None = None,
    values: np.ndarray | None = None,
) -> LeastSquares:
    """``y ≈ wb β`` (rows of ``joint``), each joint's rows weighted by its residual's inverse
    standard deviation from the pass before (the first pass ordinary least squares). The base
    parameters marked in ``fixed`` are held at ``values`` (the prior's) and only the others are
    fitted."""
    sigma = np.ones(n)
    rows, r = wb.shape
    if rows <= r:
        raise ValueError(f"{rows} samples for {r} base parameters: record more data")
    fixed = np.zeros(r, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    held = np.zeros(r) if values is None else np.where(fixed, np.asarray(values, float), 0.0)
    free = ~fixed
    y_free = y - wb[:, fixed] @ held[fixed]
    wf = wb[:, free]
    for _ in range(max(passes, 1)):
        w = 1.0 / sigma[joint]
        a = wf * w[:, None]
        u, s, vt = np.linalg.svd(a, full_matrices=False)
        keep = s > 1e-10 * s[0] if len(s) else np.zeros(0, dtype=bool)
        inv = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
        beta_f = vt.T @ (inv * (u.T @ (y_free * w)))
        e = y_free - wf @ beta_f
        dof = (rows - r) / rows
        new = np.array(
            [np.sqrt(np.mean(e[joint == j] ** 2) / dof) if np.any(joint == j) else 1.0
             for j in range(n)]
        )  # fmt: skip
        sigma = np.where(new > 0, new, 1.0)
    # The covariance of the last pass's estimate (its rows weighted by the previous sigmas),
    # scaled by how well those weights fit.
    ew = e * w
    s2 = float(ew @ ew) / (rows - int(keep.sum()))
    v2 = vt.T**2
    var = v2[:, keep] @ (1.0 / s[keep] ** 2)
    # A parameter with a share in a direction the data do not determine is not determined.
    var[v2[:, ~keep].sum(axis=1) > 1e-12] = np.inf
    beta = held.copy()
    beta[free] = beta_f
    std = np.full(r, np.nan)
    std[free] = np.sqrt(var * s2)
    cond, cond_s = _condition(wb * w[:, None])
    return LeastSquares(beta, std, sigma, cond, cond_s, int(keep.sum()), fixed)


#: A base parameter is determined by the data when its standard deviation is at most this many
#: times its scale (:func:`base_scales`: the size the prior gives it): beyond it the data know
#: it no better than the prior does, and it keeps the prior's value.
MAX_STD_SCALE = 1.0


def parameter_scales(phi: np.ndarray, n: int, effort: np.ndarray) -> np.ndarray:
    """The size of each parameter of ``φ`` (a physical prior's): per body its mass ``m``, first
    moments ``m·ℓ`` and second moments ``m·ℓ²``, with ``ℓ² = tr Σ / m`` (the root-mean-square
    distance of its mass from the frame origin); per joint a tenth of its torque limit for the
    friction and the bodies' mean second moment ``tr Σ`` for the armature."""
    s = np.ones(13 * n)
    masses = np.array([phi[10 * i] for i in range(n)])
    floor = 1e-3 * max(float(masses.max()), 1e-9)
    second = []
    for i in range(n):
        p = phi[10 * i : 10 * i + 10]
        m = max(p[0], floor)
        tr = max(np.trace(pseudo_inertia(p)[:3, :3]), 1e-12)
        ell = np.sqrt(tr / m)
        s[10 * i] = m
        s[10 * i + 1 : 10 * i + 4] = m * ell
        s[10 * i + 4 : 10 * i + 10] = m * ell**2
        second.append(tr)
    for j in range(n):
        s[10 * n + 3 * j : 10 * n + 3 * j + 2] = 0.1 * effort[j]
        s[10 * n + 3 * j + 2] = float(np.mean(second))
    return s


def base_scales(matrix: np.ndarray, phi_scales: np.ndarray) -> np.ndarray:
    """The size of each base parameter ``β = E φ``: ``√Σ_j (E_ij s_j)²`` of its terms'."""
    return np.sqrt((matrix**2) @ phi_scales**2)


def undetermined(a: np.ndarray, scale: np.ndarray, max_std: float = MAX_STD_SCALE):
    """Which base parameters the weighted base regressor ``a`` (rows divided by each joint's
    residual standard deviation) does not determine: a column that is zero (no data see it), or
    a standard deviation above ``max_std`` times its ``scale``. Greedy: the worst is held, the
    others' standard deviations computed again without it, until every remaining one is
    determined (two columns the data cannot tell apart: the one with the larger standard
    deviation is held, the other is then determined). Returns the mask of the held parameters
    and each parameter's standard deviation in units of its scale when it was decided (inf for
    an unexcited column)."""
    a = np.asarray(a, dtype=float) * scale
    r = a.shape[1]
    held = np.zeros(r, dtype=bool)
    ratio = np.full(r, np.inf)
    norms = np.linalg.norm(a, axis=0)
    held[norms <= 1e-9 * max(norms.max(), 1e-300)] = True
    if not held.all():
        rm = np.linalg.qr(a, mode="r")  # AᵀA = RᵀR: the loop works on r×r
        while not held.all():
            free = np.flatnonzero(~held)
            _, s, vt = np.linalg.svd(rm[:, free], full_matrices=False)
            keep = s > 1e-10 * s[0]
            v2 = vt.T**2
            std = np.sqrt(v2[:, keep] @ (1.0 / s[keep] ** 2))
            std[v2[:, ~keep].sum(axis=1) > 1e-12] = np.inf
            ratio[free] = std
            worst = int(np.argmax(std))
            if std[worst] <= max_std:
                break
            held[free[worst]] = True
    return held, ratio


# --- the physically consistent fit -----------------------------------------------------------


def scales(phi_prior: np.ndarray, n: int, effort: np.ndarray) -> np.ndarray:
    """Each coordinate's scale for the pull toward the prior, in the coordinates of the fit
    (:func:`physical_fit`): per body 1 for ``α`` and ``d`` (logarithms) and the root-mean-square
    distance ``ℓ`` of its mass from the frame origin for ``s`` and ``t`` (``ℓ² = tr Σ / m``,
    metres); per joint a tenth of its torque limit for the friction (N·m, N·m·s/rad) and the mean
    of the bodies' second moments ``tr Σ`` for the armature (kg·m²)."""
    s = np.ones(13 * n)
    second = []
    for i in range(n):
        p = phi_prior[10 * i : 10 * i + 10]
        m = max(p[0], 1e-9)
        tr = max(np.trace(pseudo_inertia(p)[:3, :3]), 1e-12)
        s[10 * i + 4 : 10 * i + 10] = np.sqrt(tr / m)
        second.append(tr)
    for j in range(n):
        s[10 * n + 3 * j] = 0.1 * effort[j]
        s[10 * n + 3 * j + 1] = 0.1 * effort[j]
        s[10 * n + 3 * j + 2] = float(np.mean(second))
    return s


#: The weight of a held combination in the physical fit, per unit of its scale.
HOLD_WEIGHT = 1e3


@dataclass
class PhysicalFit:
    phi: np.ndarray
    cost: float
    evaluations: int
    message: str


def physical_fit(
    w: np.ndarray,
    y: np.ndarray,
    phi_prior: np.ndarray,
    scale: np.ndarray,
    n: int,
    gamma: float = REGULARIZATION,
    phi_start: np.ndarray | None = None,
    hold: tuple[np.ndarray, np.ndarray] | None = None,
) -> PhysicalFit:
    """Minimise ``|w φ(x) − y|² / rows + γ Σ ((x − x_prior) / scale)²`` over ``x``: per body its
    log-Cholesky coordinates θ (any θ is a physical body), per joint its friction and armature
    (bounded below by zero). ``w`` and ``y`` are the weighted regressor (all 13n columns) and
    torques; ``phi_prior`` and ``phi_start`` (where the search starts; default the prior) must
    be physical (see :func:`nearest_physical`).

    The pull is on θ, not on φ: in logarithms of the pseudo-inertia's Cholesky factor a body
    cannot be pulled through the boundary of the physical ones (a thin body stays a thin body,
    not a degenerate one), and the combinations the data do not determine keep the prior's
    values.

    ``hold = (G, g)``: combinations of φ held at values, ``G φ = g`` (the base parameters the data
    do not determine, at the prior's; each row divided by its scale): a penalty of
    :data:`HOLD_WEIGHT` ² per unit, so that 1e-3 of a scale off costs as much as the whole torque
    residual."""
    from scipy import optimize

    rows = w.shape[0]
    # |w φ − y|² = |R φ − Qᵀ y|² + const: the fit runs on 13n rows instead of thousands.
    qm, rm = np.linalg.qr(w, mode="reduced")
    z = qm.T @ y
    rm, z = rm / np.sqrt(rows), z / np.sqrt(rows)
    g = np.sqrt(gamma) / scale

    def coordinates(phi):
        return np.concatenate(
            [theta_of_body(phi[10 * i : 10 * i + 10]) for i in range(n)]
            + [np.maximum(phi[10 * n :], 0.0)]
        )

    x_prior = coordinates(phi_prior)
    x0 = x_prior if phi_start is None else coordinates(phi_start)

    def phi_jac(x):
        phi = np.empty(13 * n)
        jac = np.zeros((13 * n, 13 * n))
        for i in range(n):
            sl = slice(10 * i, 10 * i + 10)
            phi[sl], jac[sl, sl] = body_of_theta(x[sl])
        phi[10 * n :] = x[10 * n :]
        jac[10 * n :, 10 * n :] = np.eye(3 * n)
        return phi, jac

    gh, th = (np.zeros((0, 13 * n)), np.zeros(0)) if hold is None else hold
    gh, th = HOLD_WEIGHT * np.asarray(gh, float), HOLD_WEIGHT * np.asarray(th, float)

    def fun(x):
        phi, _ = phi_jac(x)
        return np.concatenate([rm @ phi - z, gh @ phi - th, g * (x - x_prior)])

    def jac(x):
        _, d = phi_jac(x)
        return np.vstack([rm @ d, gh @ d, np.diag(g)])

    lo = np.concatenate([np.full(10 * n, -np.inf), np.zeros(3 * n)])
    # The coordinates are scaled already (logarithms, lengths of a body's size).
    res = optimize.least_squares(
        fun, x0, jac=jac, bounds=(lo, np.inf), method="trf", x_scale=1.0, max_nfev=1000
    )
    phi, _ = phi_jac(res.x)
    return PhysicalFit(phi, float(2 * res.cost), int(res.nfev), str(res.message))
