"""The identification from prepared data to an identified model (:func:`identify`)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from aanexo.identify import base as basemod
from aanexo.identify import fit as fitmod
from aanexo.identify.data import Preprocessing, Recording, Samples, preprocess
from aanexo.identify.errors import IdentifyError

#: The delays tried when the torque's lag is estimated, in ticks of the first recording.
DELAY_GRID_TICKS = np.arange(-1.0, 3.01, 0.25)


@dataclass
class Identification:
    """What :func:`identify` found: the identified model and how it was found."""

    prior: object
    model: object
    phi: np.ndarray
    phi_prior: np.ndarray
    base: basemod.BaseParameters
    ls: fitmod.LeastSquares
    samples: Samples
    preprocessing: Preprocessing
    #: The torque's delay (s) per fitting recording, and how it was found: "known" (each
    #: recording's own: a simulation's half tick), "estimated" or "given".
    delays: list[float]
    delay_mode: str
    rate_hz: float
    regularization: float
    recordings: list[Recording]
    notes: list[str] = field(default_factory=list)
    #: The delay search: (delay s, weighted residual) per delay tried.
    delay_search: list[tuple[float, float]] = field(default_factory=list)

    @property
    def n(self) -> int:
        return self.samples.n

    @property
    def delay_s(self) -> float | None:
        """The delay when it is one for every fitting recording (else None)."""
        return self.delays[0] if len(set(self.delays)) == 1 else None

    @property
    def delay_estimated(self) -> bool:
        return self.delay_mode == "estimated"

    def delay_for(self, rec: Recording) -> float:
        """The delay to prepare another recording with: the given one; else the recording's
        own, when it knows it; else the fit's."""
        if self.delay_mode != "given" and rec.delay_s is not None:
            return float(rec.delay_s)
        return self.delay_s if self.delay_s is not None else float(np.median(self.delays))

    def predict(self, which: str, samples: Samples) -> np.ndarray:
        """The torque ``(M, n)`` the ``"prior"``, the ``"identified"`` model or the ``"wls"``
        base parameters predict for ``samples``."""
        w = basemod.regressor(self.prior, samples.q, samples.qd, samples.qdd)
        if which == "wls":
            tau = self.base.columns(w) @ self.ls.beta
        else:
            tau = w @ (self.phi if which == "identified" else self.phi_prior)
        return tau.reshape(len(samples), self.n)

    def prepare(self, recordings: list[Recording]) -> Samples:
        """Other recordings (a validation run) prepared as the fitting data were (the delay:
        :meth:`delay_for`)."""
        return preprocess(recordings, self.preprocessing, [self.delay_for(r) for r in recordings])


def _weighted_rows(w, samples: Samples, sigma=None):
    n = samples.n
    use = samples.use.ravel()
    joint = fitmod.joint_of_rows(len(samples), n)[use]
    y = samples.tau.ravel()[use]
    w = w[use]
    if sigma is not None:
        s = 1.0 / sigma[joint]
        return w * s[:, None], y * s, joint
    return w, y, joint


def _residual(wb_w, y_w) -> float:
    beta, *_ = np.linalg.lstsq(wb_w, y_w, rcond=None)
    e = y_w - wb_w @ beta
    return float(e @ e)


def identify(
    recordings: list[Recording],
    prior,
    *,
    preprocessing: Preprocessing | None = None,
    delay: str | float = "auto",
    regularization: float = fitmod.REGULARIZATION,
    progress: Callable[[str], None] | None = None,
) -> Identification:
    """Identify ``prior``'s inertial, friction and armature parameters from ``recordings``.

    ``delay``: the lag (s) of the torque that acted behind the logged sample; ``"estimate"``
    searches it (the delay whose least-squares residual is smallest); ``"auto"`` takes the
    recordings' own when they all know it (a simulation's half tick) and estimates it
    otherwise. Returns an :class:`Identification` whose ``model`` is physically consistent and
    loads everywhere a model does."""
    say = progress or (lambda _s: None)
    opt = preprocessing or Preprocessing()
    opt.check()
    n = prior.dof
    for r in recordings:
        if r.n != n:
            raise IdentifyError(f"{r.source}: {r.n} joints, the model {n}")
    if not (math.isfinite(regularization) and regularization > 0):
        raise IdentifyError(f"regularization: must be > 0, got {regularization}")
    rate = recordings[0].rate_hz
    notes = [f"{r.source}: {x}" for r in recordings for x in r.notes]
    t0 = time.perf_counter()
    bp = basemod.base_parameters(prior)
    say(f"base parameters: {bp.rank} of {13 * n} parameters are identifiable combinations")

    search: list[tuple[float, float]] = []
    if delay == "auto" and all(r.delay_s is not None for r in recordings):
        delays, mode = [float(r.delay_s) for r in recordings], "known"
    elif delay in ("auto", "estimate"):
        d, search = _estimate_delay(recordings, prior, bp, opt, 1.0 / rate)
        delays, mode = [d] * len(recordings), "estimated"
        say(f"torque delay estimated: {1e3 * d:.2f} ms")
    else:
        try:
            d = float(delay)
        except (TypeError, ValueError):
            raise IdentifyError(
                f"delay: expected a number of seconds, 'auto' or 'estimate', got {delay}"
            ) from None
        if not (math.isfinite(d) and abs(d) < 1.0):
            raise IdentifyError(f"delay: must be within ±1 s, got {delay}")
        delays, mode = [d] * len(recordings), "given"
    samples = preprocess(recordings, opt, delays)
    used = samples.use.sum(axis=0)
    say(
        f"{len(samples)} samples at {rate / opt.factor(rate):g} Hz from {len(recordings)} "
        f"recording(s); used per joint {used.tolist()}"
    )
    w = basemod.regressor(prior, samples.q, samples.qd, samples.qdd)
    wu, y, joint = _weighted_rows(w, samples)
    if len(y) <= bp.rank:
        raise IdentifyError(
            f"{len(y)} usable torque samples for {bp.rank} base parameters: record more (and "
            "faster: samples below the minimum speed are not used)"
        )
    ls = fitmod.weighted_least_squares(bp.columns(wu), y, joint, n)
    say(
        f"weighted least squares: condition number {ls.condition:.3g} "
        f"({ls.condition_scaled:.3g} with unit columns), residual std per joint "
        f"{np.round(ls.sigma, 4).tolist()} N·m"
    )
    if ls.rank < bp.rank:
        notes.append(
            f"the data determine {ls.rank} of the {bp.rank} base parameters: the others keep "
            "the prior's values (excite every joint: aanexo excite)"
        )
    phi_prior = basemod.parameters(prior)
    phys_prior = phi_prior.copy()
    for i in range(n):
        phys_prior[10 * i : 10 * i + 10] = fitmod.nearest_physical(phi_prior[10 * i : 10 * i + 10])
    phys_prior[10 * n :] = np.maximum(phys_prior[10 * n :], 0.0)
    s = 1.0 / ls.sigma[joint]
    say("physically consistent fit (log-Cholesky, least squares) ...")
    pf = fitmod.physical_fit(
        wu * s[:, None],
        y * s,
        phys_prior,
        fitmod.scales(phys_prior, n, prior.effort_limits),
        n,
        regularization,
    )
    phi = pf.phi
    phi[10 * n :][phi[10 * n :] < 1e-12] = 0.0  # at the bound: zero, not 1e-40
    try:
        model = prior.with_parameters(phi[: 10 * n], phi[10 * n :])
    except ValueError as e:
        raise IdentifyError(f"the identified parameters do not make a model: {e}") from None
    warnings = model.validate()
    if warnings:
        raise IdentifyError(f"the identified model is not physical: {warnings[0]}")
    say(f"done in {time.perf_counter() - t0:.2f} s ({pf.evaluations} evaluations)")
    return Identification(
        prior, model, phi, phi_prior, bp, ls, samples, opt, delays, mode, rate,
        regularization, list(recordings), notes, search,
    )  # fmt: skip


def _estimate_delay(recordings, prior, bp, opt, tick):
    """The delay (s) whose weighted least-squares residual on the base parameters is smallest:
    a grid of quarter ticks, refined by a parabola through the best three."""
    grid = DELAY_GRID_TICKS * tick
    first = preprocess(recordings, opt, 0.0)
    w = basemod.regressor(prior, first.q, first.qd, first.qdd)
    wu, y, joint = _weighted_rows(w, first)
    wb = bp.columns(wu)
    # Weights from an ordinary pass at half a tick.
    ls = fitmod.weighted_least_squares(
        wb, _weighted_rows(w, preprocess(recordings, opt, 0.5 * tick))[1], joint, prior.dof, 1
    )
    s = 1.0 / ls.sigma[joint]
    wbs = wb * s[:, None]
    res = []
    for d in grid:
        yd = _weighted_rows(w, preprocess(recordings, opt, float(d)))[1]
        res.append(_residual(wbs, yd * s))
    res = np.array(res)
    k = int(np.argmin(res))
    best = float(grid[k])
    if 0 < k < len(grid) - 1:
        a, b, c = res[k - 1], res[k], res[k + 1]
        den = a - 2 * b + c
        if den > 0:
            best += 0.5 * (a - c) / den * (grid[1] - grid[0])
    return best, list(zip(grid.tolist(), res.tolist(), strict=True))
