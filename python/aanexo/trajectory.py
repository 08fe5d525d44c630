"""Desired joint trajectories: trapezoidal velocity profiles through waypoints, and Fourier
excitations for identification (Rust core)."""

from __future__ import annotations

import numpy as np

from aanexo import _core

# The paper's exercise (Section 5.1): elbow flexion 0 → 120° → 0, v_max 0.24 rad/s, a_max 1 rad/s².
PAPER_V_MAX = 0.24
PAPER_A_MAX = 1.0
PAPER_FLEXION = np.deg2rad(120.0)


class Trajectory(_core.Trajectory):
    """A joint-space trajectory through ``waypoints`` (shape ``(k, dof)``), each move a
    trapezoidal velocity profile with per-joint ``v_max`` and ``a_max`` (joints synchronised to
    the slowest), ``dwell`` seconds after each move, the sequence run ``repeats`` times.

    >>> tr = Trajectory.paper()
    >>> round(tr.duration, 2)  # ten moves of 0 ↔ 120° at 0.24 rad/s
    89.67
    >>> q, qd, qdd = tr.sample([0.0, 5.0])
    >>> q.shape, round(float(qd[1, 3]), 2)
    ((2, 4), 0.24)
    """

    __slots__ = ()

    def __new__(
        cls, waypoints, v_max, a_max, dwell: float = 0.0, repeats: int = 1, *, _fourier=None
    ):
        if _fourier is not None:
            return super().__new__(cls, fourier=_fourier)
        w = np.atleast_2d(np.asarray(waypoints, dtype=float))
        n = w.shape[1]
        v = np.broadcast_to(np.asarray(v_max, dtype=float), (n,))
        a = np.broadcast_to(np.asarray(a_max, dtype=float), (n,))
        return super().__new__(cls, w.tolist(), v.tolist(), a.tolist(), float(dwell), int(repeats))

    @classmethod
    def paper(cls, cycles: int = 5, dof: int = 4) -> Trajectory:
        """Joints 1–3 at 0, the elbow (last joint) 0 → 120° → 0 ``cycles`` times (≈ 90 s)."""
        down = np.zeros(dof)
        up = down.copy()
        up[-1] = PAPER_FLEXION
        return cls([down, up, down], PAPER_V_MAX, PAPER_A_MAX, repeats=cycles)

    @classmethod
    def fourier(
        cls,
        offset,
        a,
        b,
        period_s: float,
        periods: int,
        ramp_periods: int = 1,
    ) -> Trajectory:
        """An excitation for identification (Swevers et al. 1997): per joint ``j``,
        ``q_j = offset_j + s(t) Σ_l [a_jl/(ωl) sin(ωlt) − b_jl/(ωl) cos(ωlt)]`` with
        ``ω = 2π/period_s``, over ``periods`` periods; the envelope ``s`` rises from 0 to 1 over
        the first ``ramp_periods`` and falls back over the last, so the arm starts and ends at
        rest at ``offset``. ``a`` and ``b``: one row of harmonics (rad/s) per joint.

        >>> tr = Trajectory.fourier([0.0, 0.5], [[0.2, 0.1], [0.1, 0.0]], [[0.0, 0.1], [0.2, 0.0]],
        ...                         period_s=4.0, periods=3)
        >>> tr.duration, tr.is_excitation
        (12.0, True)
        >>> q, qd, _ = tr.sample([0.0, 12.0])
        >>> q[1].tolist(), qd[1].tolist()
        ([0.0, 0.5], [0.0, 0.0])
        """
        rows = lambda m: np.atleast_2d(np.asarray(m, dtype=float)).tolist()  # noqa: E731
        spec = {
            "offset": np.asarray(offset, dtype=float).ravel().tolist(),
            "a": rows(a),
            "b": rows(b),
            "period_s": float(period_s),
            "periods": int(periods),
            "ramp_periods": int(ramp_periods),
        }
        return cls(None, None, None, _fourier=spec)

    def sample(self, t):
        """``(q, qd, qdd)`` at times ``t``, each of shape ``(len(t), dof)``."""
        ts = np.ascontiguousarray(np.atleast_1d(np.asarray(t, dtype=float)))
        if not np.isfinite(ts).all():
            raise ValueError("t: contains NaN or infinity")
        return self._sample(ts)
