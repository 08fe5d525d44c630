"""The identification from prepared data to an identified model (:func:`identify`)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from aanexo.identify import base as basemod
from aanexo.identify import fit as fitmod
from aanexo.identify.data import Preprocessing, Recording, Samples, preprocess, shifted_torques
from aanexo.identify.errors import IdentifyError

#: The delays tried when the torque's lag is estimated, in ticks of the first recording.
DELAY_GRID_TICKS = np.arange(-1.0, 3.01, 0.25)
#: The identified model may predict a joint's fitting data worse than the prior by at most this
#: fraction of the prior's RMS error plus :data:`WORSE_TOLERANCE_OF_LIMIT` of the joint's torque
#: limit (0.018 N·m for a 9 N·m joint: about one current step of an RMD-X8, 0.01 A × 2.09 N·m/A);
#: beyond that the fit is refused (:class:`WorseThanPrior`). Weighted least squares trades one
#: joint's error against the others', and the quantisation and noise are in both: the tolerance
#: keeps that from refusing a good fit.
WORSE_TOLERANCE = 0.05
WORSE_TOLERANCE_OF_LIMIT = 0.002
#: A joint "moved enough" for the advice in the messages when it went through at least this
#: range and at least :data:`MIN_MOVING_FRACTION` of its samples were faster than the minimum
#: speed.
MIN_RANGE_DEG = 20.0
MIN_MOVING_FRACTION = 0.1
#: A joint with fewer samples faster than the minimum speed is not fitted at all (its rows are
#: dropped): its residual's standard deviation, which weights its rows, cannot be estimated from
#: so few, and a handful of rows weighted by a tiny one would steer the whole fit.
MIN_JOINT_SAMPLES = 50


def joint_label(model, joints) -> str:
    """``joint 2 (shoulder_2)`` or ``joints 1, 2 (shoulder_1, shoulder_2)`` (0-based in)."""
    joints = list(joints)
    names = model.joint_names
    nums = ", ".join(str(j + 1) for j in joints)
    return f"joint{'s' if len(joints) > 1 else ''} {nums} ({', '.join(names[j] for j in joints)})"


@dataclass
class Motion:
    """How each joint moved in prepared samples: its range (deg), its largest speed (rad/s) and
    the fraction of its samples faster than the minimum speed (those it is fitted on)."""

    range_deg: np.ndarray
    max_speed: np.ndarray
    moving_fraction: np.ndarray

    @classmethod
    def of(cls, samples: Samples) -> Motion:
        if not len(samples):
            z = np.zeros(samples.n)
            return cls(z, z, z)
        return cls(
            np.rad2deg(np.ptp(samples.q, axis=0)),
            np.abs(samples.qd).max(axis=0),
            samples.use.mean(axis=0),
        )

    @property
    def enough(self) -> np.ndarray:
        """Per joint: moved through :data:`MIN_RANGE_DEG` with :data:`MIN_MOVING_FRACTION` of
        its samples faster than the minimum speed."""
        return (self.range_deg >= MIN_RANGE_DEG) & (self.moving_fraction >= MIN_MOVING_FRACTION)

    def as_dict(self) -> dict:
        return {
            "range_deg": self.range_deg.tolist(),
            "max_speed_rad_s": self.max_speed.tolist(),
            "moving_fraction": self.moving_fraction.tolist(),
            "moved_enough": self.enough.tolist(),
        }


class WorseThanPrior(IdentifyError):
    """The identified model predicts its own fitting data worse than the prior on some joint
    (beyond :data:`WORSE_TOLERANCE`): it is not used. ``identification`` holds the refused fit
    for a look at it; ``joints`` (0-based), ``identified`` and ``prior`` the RMS errors (N·m)."""

    def __init__(self, ident: Identification, joints, identified, prior, tolerance):
        self.identification = ident
        self.joints = [int(j) for j in joints]
        self.identified = np.asarray(identified, float)
        self.prior = np.asarray(prior, float)
        self.tolerance = np.asarray(tolerance, float)
        super().__init__(self.line())

    def line(self, model_ref: str = "MODEL", out: str | None = None) -> str:
        ident = self.identification
        worse = "; ".join(
            f"{joint_label(ident.prior, [j])} {self.identified[j]:.3g} N·m against the "
            f"prior's {self.prior[j]:.3g} N·m"
            for j in self.joints
        )
        still = np.flatnonzero(~ident.motion.enough).tolist()
        if still:
            advice = (
                f"move {joint_label(ident.prior, still)} through at least {MIN_RANGE_DEG:g}° in "
                f"the excitation: `aanexo excite {model_ref} --out excite.toml`"
            )
        else:
            advice = (
                "excite every joint faster and through more of its range (`aanexo excite "
                f"{model_ref} --out excite.toml`), with a relaxed arm"
            )
        where = f"; nothing written to {out}" if out is not None else ""
        return (
            "refused: the identified model predicts its own fitting data worse than the prior "
            f"(RMS torque error, tolerance {100 * WORSE_TOLERANCE:g} % + "
            f"{100 * WORSE_TOLERANCE_OF_LIMIT:g} % of the torque limit) on {worse}{where}; "
            f"{advice}"
        )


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
    #: The prior made physical (what the fit starts from and is pulled toward).
    phi_prior_physical: np.ndarray | None = None
    #: Per base parameter: held at the (physical) prior's value because the data do not
    #: determine it, its standard deviation in units of its scale, its scale, and why it was
    #: held (None for a fitted one).
    held: np.ndarray | None = None
    held_ratio: np.ndarray | None = None
    base_scale: np.ndarray | None = None
    held_reasons: list[str | None] = field(default_factory=list)
    #: How each joint moved in the fitting data.
    motion: Motion | None = None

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

    def rms_errors(self, samples: Samples) -> tuple[np.ndarray, np.ndarray]:
        """Per joint, the RMS torque error (N·m) of the identified model and of the prior on
        ``samples`` (every sample, fitted or not)."""
        out = []
        for which in ("identified", "prior"):
            e = self.predict(which, samples) - samples.tau
            out.append(np.sqrt(np.mean(e**2, axis=0)) if len(e) else np.full(self.n, np.nan))
        return out[0], out[1]

    def prepare(self, recordings: list[Recording]) -> Samples:
        """Other recordings (a validation run) prepared as the fitting data were (the delay:
        :meth:`delay_for`)."""
        return preprocess(recordings, self.preprocessing, [self.delay_for(r) for r in recordings])


def _reasons(prior, bp, held, ratio, a_norms, motion: Motion, min_speed: float) -> list:
    """Why each held base parameter is held, in words (None for a fitted one)."""
    out: list[str | None] = []
    for i in range(bp.rank):
        if not held[i]:
            out.append(None)
            continue
        joints = bp.joints[i] if bp.joints else list(range(prior.dof))
        still = [j for j in joints if not motion.enough[j]]
        if a_norms[i] == 0.0 or not np.isfinite(ratio[i]):
            seen = [j for j in joints if motion.moving_fraction[j] > 0]
            if not seen:
                why = (
                    f"only in the torque of {joint_label(prior, joints)}, which did not move "
                    f"(no sample faster than {min_speed:g} rad/s)"
                )
            else:
                why = "the motion does not excite it (the data cannot tell it from the others)" + (
                    f": {joint_label(prior, still)} did not move enough" if still else ""
                )
        else:
            why = f"its standard deviation would be {ratio[i]:.3g} times its scale" + (
                f": {joint_label(prior, still)} did not move enough"
                if still
                else ": the motion hardly excites it"
            )
        out.append(why)
    return out


def _drop_sparse(samples: Samples) -> Samples:
    """``samples`` with the joints that have fewer than :data:`MIN_JOINT_SAMPLES` moving samples
    marked unused throughout."""
    few = samples.use.sum(axis=0) < MIN_JOINT_SAMPLES
    if few.any():
        samples.use[:, few] = False
    return samples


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

    # Motion first: a log in which no joint moves has nothing to fit (and no delay to find).
    first = _drop_sparse(preprocess(recordings, opt, 0.0))
    if not first.use.any():
        top = np.abs(first.qd).max(axis=0) if len(first) else np.zeros(n)
        raise IdentifyError(
            f"{', '.join(r.source for r in recordings)}: no motion: no joint moves faster than "
            f"{opt.min_speed:g} rad/s for {MIN_JOINT_SAMPLES} samples or more (the fastest: "
            f"{top.max():.3g} rad/s); identification needs an excitation (aanexo excite MODEL "
            "--out excite.toml)"
        )
    search: list[tuple[float, float]] = []
    if delay == "auto" and all(r.delay_s is not None for r in recordings):
        delays, mode = [float(r.delay_s) for r in recordings], "known"
    elif delay in ("auto", "estimate"):
        d, search = _estimate_delay(recordings, prior, bp, opt, 1.0 / rate, first)
        delays, mode = [d] * len(recordings), "estimated"
        say(f"torque delay estimated: {1e3 * d:.2f} ms")
        grid = DELAY_GRID_TICKS / rate
        if d <= grid[0] + 1e-12 or d >= grid[-1] - 1e-12:
            notes.append(
                f"the torque delay estimate ({1e3 * d:.2f} ms) is at the end of the range "
                f"searched ({1e3 * grid[0]:.3g} to {1e3 * grid[-1]:.3g} ms): the data do not "
                "determine it (too little motion, or torque the model cannot explain); give it "
                'with --delay-ms (docs/identification.md, "From a log to samples")'
            )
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
    samples = _drop_sparse(preprocess(recordings, opt, delays))
    used = samples.use.sum(axis=0)
    motion = Motion.of(samples)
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
    phi_prior = basemod.parameters(prior)
    phys_prior = phi_prior.copy()
    for i in range(n):
        phys_prior[10 * i : 10 * i + 10] = fitmod.nearest_physical(phi_prior[10 * i : 10 * i + 10])
    phys_prior[10 * n :] = np.maximum(phys_prior[10 * n :], 0.0)
    beta_prior = bp.of(phys_prior)
    # What the data determine: from an ordinary weighted pass, each base parameter's standard
    # deviation against its size; the others keep the prior's value, in the least squares and
    # in the physical fit.
    wb = bp.columns(wu)
    first_pass = fitmod.weighted_least_squares(wb, y, joint, n)
    weighted = wb / first_pass.sigma[joint][:, None]
    scale = fitmod.base_scales(bp.matrix, fitmod.parameter_scales(phys_prior, n,
                                                                  prior.effort_limits))  # fmt: skip
    held, ratio = fitmod.undetermined(weighted, scale)
    reasons = _reasons(prior, bp, held, ratio, np.linalg.norm(weighted, axis=0), motion,
                       opt.min_speed)  # fmt: skip
    ls = fitmod.weighted_least_squares(wb, y, joint, n, fixed=held, values=beta_prior)
    say(
        f"weighted least squares: condition number {ls.condition:.3g} "
        f"({ls.condition_scaled:.3g} with unit columns), residual std per joint "
        f"{np.round(ls.sigma, 4).tolist()} N·m"
    )
    if held.any():
        notes.append(
            f"the data determine {int((~held).sum())} of the {bp.rank} base parameters: the "
            f"other {int(held.sum())} keep the prior's values (identification.json and "
            "report.md name them and say why; excite every joint: aanexo excite)"
        )
    s = 1.0 / ls.sigma[joint]
    hold = None
    if held.any():
        e_held = bp.matrix[held] / scale[held][:, None]
        hold = (e_held, beta_prior[held] / scale[held])
    say("physically consistent fit (log-Cholesky, least squares) ...")
    pf = fitmod.physical_fit(
        wu * s[:, None],
        y * s,
        phys_prior,
        fitmod.scales(phys_prior, n, prior.effort_limits),
        n,
        regularization,
        hold=hold,
    )
    phi = pf.phi
    # At the bound (or held at a prior's zero): zero, not 1e-40.
    tiny = 1e-9 * fitmod.parameter_scales(phys_prior, n, prior.effort_limits)[10 * n :]
    phi[10 * n :][phi[10 * n :] < tiny] = 0.0
    try:
        model = prior.with_parameters(phi[: 10 * n], phi[10 * n :])
    except ValueError as e:
        raise IdentifyError(f"the identified parameters do not make a model: {e}") from None
    warnings = model.validate()
    if warnings:
        raise IdentifyError(f"the identified model is not physical: {warnings[0]}")
    say(f"done in {time.perf_counter() - t0:.2f} s ({pf.evaluations} evaluations)")
    ident = Identification(
        prior, model, phi, phi_prior, bp, ls, samples, opt, delays, mode, rate,
        regularization, list(recordings), notes, search, phys_prior, held, ratio, scale,
        reasons, motion,
    )  # fmt: skip
    # Refused when it predicts its own data worse than the prior on any joint.
    err_id, err_prior = ident.rms_errors(samples)
    tol = WORSE_TOLERANCE * err_prior + WORSE_TOLERANCE_OF_LIMIT * prior.effort_limits
    worse = np.flatnonzero(err_id > err_prior + tol)
    if len(worse):
        raise WorseThanPrior(ident, worse, err_id, err_prior, tol)
    return ident


def _estimate_delay(recordings, prior, bp, opt, tick, first=None):
    """The delay (s) whose weighted least-squares residual on the base parameters is smallest:
    a grid of quarter ticks, refined by a parabola through the best three."""
    grid = DELAY_GRID_TICKS * tick
    first = preprocess(recordings, opt, 0.0) if first is None else first
    w = basemod.regressor(prior, first.q, first.qd, first.qdd)
    wu, y, joint = _weighted_rows(w, first)
    if len(y) <= bp.rank:
        raise IdentifyError(
            f"{len(y)} usable torque samples for {bp.rank} base parameters: record more (and "
            "faster: samples below the minimum speed are not used)"
        )
    wb = bp.columns(wu)
    # One filtering, the torque shifted by every delay of the grid (and half a tick).
    taus = shifted_torques(recordings, opt, [0.5 * tick, *grid.tolist()])
    use = first.use.ravel()
    # Weights from an ordinary pass at half a tick.
    ls = fitmod.weighted_least_squares(wb, taus[0].ravel()[use], joint, prior.dof, 1)
    s = 1.0 / ls.sigma[joint]
    wbs = wb * s[:, None]
    res = [_residual(wbs, tau.ravel()[use] * s) for tau in taus[1:]]
    res = np.array(res)
    k = int(np.argmin(res))
    best = float(grid[k])
    if 0 < k < len(grid) - 1:
        a, b, c = res[k - 1], res[k], res[k + 1]
        den = a - 2 * b + c
        if den > 0:
            best += 0.5 * (a - c) / den * (grid[1] - grid[0])
    return best, list(zip(grid.tolist(), res.tolist(), strict=True))
