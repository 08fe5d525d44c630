"""The regressor of the whole model and its base parameters.

``τ = W(q, q̇, q̈) φ`` with ``W = [Y | Y_joint]`` (:meth:`Model.regressor`,
:meth:`Model.joint_regressor`) and ``φ = [π, π_joint]``: ten inertial parameters per body
(``m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz``: mass, first moment ``m·c`` and the inertia
about the link frame's origin, in the model's canonical link frame) and three per joint
(``fv`` viscous, ``fc`` Coulomb friction, ``Ia`` armature).

Not every parameter moves the torque: a column of ``W`` can be zero for every motion (the first
link's mass, whose joint axis carries it), or a fixed combination of others (the mass of a
link shows only together with the links before it). The base parameters are the combinations
the torque does determine. They come from ``W`` stacked over random states (Gautier 1990,
numerically): each column, in φ's order, is independent (a base column) when it is not a
combination of the independent ones before it (a QR decomposition, column by column); every
other column is a fixed combination of the base columns, ``W_d = W_b K``, so
``τ = W_b β`` with ``β = φ_b + K φ_d``. A base parameter is named after its terms, e.g.
``Izz3 + 0.1706·m4 + 0.826·mx4``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

INERTIAL = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
JOINT = ("fv", "fc", "Ia")


def parameter_names(n: int) -> list[str]:
    """The names of ``φ = [π, π_joint]`` for ``n`` joints, 1-based: ``m1 … Izz1 … fv1 fc1 Ia1``.

    >>> parameter_names(2)[:3], parameter_names(2)[-3:]
    (['m1', 'mx1', 'my1'], ['fv2', 'fc2', 'Ia2'])
    """
    return [f"{p}{i + 1}" for i in range(n) for p in INERTIAL] + [
        f"{p}{i + 1}" for i in range(n) for p in JOINT
    ]


def regressor(model, q, qd, qdd) -> np.ndarray:
    """``W = [Y | Y_joint]`` for N states: shape (N·n, 13n), rows sample-major."""
    return np.hstack([model.regressor(q, qd, qdd), model.joint_regressor(qd, qdd)])


def parameters(model) -> np.ndarray:
    """``φ = [π, π_joint]`` of a model, (13n,)."""
    return np.concatenate([model.dynamic_parameters(), model.joint_parameters()])


def random_states(model, count: int, rng: np.random.Generator):
    """``count`` random states within the model's position and velocity limits (an infinite
    limit is read as ±π), accelerations within ±10 rad/s²."""
    lim = model.limits
    lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
    hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
    v = np.minimum(lim[:, 2], 3.0)
    n = model.dof
    q = rng.uniform(lo, hi, (count, n))
    qd = rng.uniform(-v, v, (count, n))
    qdd = rng.uniform(-10.0, 10.0, (count, n))
    return q, qd, qdd


@dataclass
class BaseParameters:
    """The base parameters of a model: ``β = E φ`` (``E`` of shape (r, 13n)) and
    ``τ = W[:, base] β`` for every state."""

    names: list[str]
    #: Indices into φ of the base (independent) columns, and of the dependent ones.
    base: np.ndarray
    dependent: np.ndarray
    #: ``K`` (r, 13n − r): ``W[:, dependent] = W[:, base] @ K``.
    coefficients: np.ndarray
    #: The names of φ.
    full_names: list[str]
    #: Per base parameter, the joints (0-based) whose torque it enters: a base parameter of a
    #: joint that does not move is seen by no data.
    joints: list[list[int]] = field(default_factory=list)

    @property
    def rank(self) -> int:
        return len(self.base)

    @property
    def matrix(self) -> np.ndarray:
        """``E`` with ``β = E φ``."""
        e = np.zeros((self.rank, len(self.full_names)))
        e[np.arange(self.rank), self.base] = 1.0
        e[:, self.dependent] = self.coefficients
        return e

    def of(self, phi: np.ndarray) -> np.ndarray:
        """The base parameters of ``φ``."""
        phi = np.asarray(phi, dtype=float)
        return phi[self.base] + self.coefficients @ phi[self.dependent]

    def columns(self, w: np.ndarray) -> np.ndarray:
        """The base regressor ``W_b`` (the base columns of ``W``)."""
        return w[:, self.base]


def base_parameters(
    model, *, states: int = 400, seed: int = 0, tol: float = 1e-8
) -> BaseParameters:
    """The base parameters of ``model`` (see the module's description), from ``states`` random
    states.

    The columns are taken in φ's order, link by link from the base and the joint parameters
    last; a column is dependent when what is left of it outside the span of the independent
    columns before it is below ``tol`` of its norm. So a dependent parameter is grouped into
    those of the links before it, as in Khalil's rules (``Izz3 + 0.1706·m4``, ``Ixx2 − Iyy2``,
    ``Izz1 + Iyy2 + … + Ia1``)."""
    rng = np.random.default_rng(seed)
    w = regressor(model, *random_states(model, states, rng))
    norms = np.linalg.norm(w, axis=0)
    basis = np.zeros((w.shape[0], 0))
    base: list[int] = []
    for i in range(w.shape[1]):
        if norms[i] <= 1e-10 * norms.max():  # zero for every motion (up to rounding)
            continue
        v = w[:, i] / norms[i]
        for _ in range(2):  # twice is enough (Kahan, Parlett)
            v = v - basis @ (basis.T @ v)
        left = np.linalg.norm(v)
        if left > tol:
            base.append(i)
            basis = np.column_stack([basis, v / left])
    b = np.array(base, dtype=int)
    dep = np.setdiff1d(np.arange(w.shape[1]), b)
    k, *_ = np.linalg.lstsq(w[:, b], w[:, dep], rcond=None)
    k[np.abs(k) < 1e-9] = 0.0
    err = np.linalg.norm(w[:, b] @ k - w[:, dep], axis=0)
    if np.any(err > 1e-6 * norms[dep] + 1e-9 * norms.max()):
        raise RuntimeError("base parameters: a dependent column is not a combination")
    names = parameter_names(model.dof)
    n = model.dof
    per_joint = np.linalg.norm(w[:, b].reshape(-1, n, len(b)), axis=0)  # (n, r)
    joints = [np.flatnonzero(col > 1e-9 * col.max()).tolist() for col in per_joint.T]
    return BaseParameters(
        [_name(names, i, dep, row) for i, row in zip(b, k, strict=True)], b, dep, k, names, joints
    )


def _name(names: list[str], i: int, dep: np.ndarray, row: np.ndarray) -> str:
    out = names[i]
    for j, c in zip(dep, row, strict=True):
        if c == 0.0:
            continue
        sign = "−" if c < 0 else "+"
        mag = abs(c)
        coef = "" if abs(mag - 1.0) < 1e-9 else f"{mag:.4g}·"
        out += f" {sign} {coef}{names[j]}"
    return out
