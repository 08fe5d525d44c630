"""How a session metric changed over a subject's sessions, against the session-to-session noise.

For one metric's values ``y`` at the sessions' dates ``d`` (days since the first):

- the **trend** is the least-squares line ``y = a + b·d``; its slope is given per week (per
  session when the sessions share one date) with its 95 % confidence interval (Student's t
  with ``n − 2`` degrees of freedom), and it is *beyond the noise* when that interval excludes
  zero;
- the **session-to-session noise** ``σ`` is the residuals' standard deviation around that line
  (``n − 2`` degrees of freedom): how far sessions scatter about the trend. It needs three
  sessions; with two there is no noise to compare against, and the report says so;
- a **change between two sessions** (the first and the latest, the previous and the latest) is
  given in units of ``σ``; it is beyond the noise when it exceeds ``2·√2·σ``, the 95 % band of the
  difference of two sessions whose values each scatter by ``σ``.

None of this is a clinical score. With many metrics, about one in twenty trends comes out
"beyond the noise" by chance alone (each test is at 5 %): read a trend with the others beside it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

#: A change between two sessions is beyond the noise above this many σ (2·√2: the 95 % band of
#: the difference of two values each with noise σ).
PAIR_THRESHOLD = 2.0 * math.sqrt(2.0)
CONFIDENCE = 0.95


@dataclass
class Trend:
    """One metric over the sessions (values in the metric's unit)."""

    n: int
    first: float
    previous: float
    latest: float
    change_since_first: float
    change_since_previous: float
    #: The trend's slope per ``per`` ("week"; "session" when the sessions share one date).
    slope: float | None = None
    per: str = "week"
    slope_ci: tuple[float, float] | None = None
    noise: float | None = None
    trend_beyond_noise: bool | None = None
    first_beyond_noise: bool | None = None
    previous_beyond_noise: bool | None = None

    def in_noise(self, change: float) -> float | None:
        """``change`` in units of the session-to-session noise (None without one)."""
        if self.noise is None or not math.isfinite(change):
            return None
        if self.noise == 0:
            return math.inf if change else 0.0
        return abs(change) / self.noise

    def as_dict(self) -> dict:
        d = asdict(self)
        d["slope_ci"] = list(self.slope_ci) if self.slope_ci is not None else None
        return d


def trend(days, values) -> Trend | None:
    """The trend of ``values`` (NaN: the session has none) over ``days``; None with fewer than
    two sessions that have a value. Sessions on one date are ordered, and the slope is per
    session, when the dates do not spread."""
    from scipy import stats

    d = np.asarray(days, dtype=float)
    y = np.asarray(values, dtype=float)
    ok = np.isfinite(y) & np.isfinite(d)
    d, y = d[ok], y[ok]
    n = len(y)
    if n < 2:
        return None
    out = Trend(
        n=n,
        first=float(y[0]),
        previous=float(y[-2]),
        latest=float(y[-1]),
        change_since_first=float(y[-1] - y[0]),
        change_since_previous=float(y[-1] - y[-2]),
    )
    if n < 3:
        return out
    per = 7.0
    if np.ptp(d) <= 0:
        d, per, out.per = np.arange(n, dtype=float), 1.0, "session"  # one date
    if np.ptp(y) == 0:  # the same value every session: no change, no noise
        out.slope, out.slope_ci, out.noise = 0.0, (0.0, 0.0), 0.0
        out.trend_beyond_noise = out.first_beyond_noise = out.previous_beyond_noise = False
        return out
    fit = stats.linregress(d, y)
    resid = y - (fit.intercept + fit.slope * d)
    dof = n - 2
    noise = float(np.sqrt(np.sum(resid**2) / dof))
    tcrit = float(stats.t.ppf(0.5 + CONFIDENCE / 2, dof))
    se = float(fit.stderr)
    lo, hi = (fit.slope - tcrit * se) * per, (fit.slope + tcrit * se) * per
    out.slope = float(fit.slope * per)
    out.slope_ci = (float(lo), float(hi))
    out.noise = noise
    out.trend_beyond_noise = bool(lo > 0 or hi < 0)
    out.first_beyond_noise = bool(abs(out.change_since_first) > PAIR_THRESHOLD * noise)
    out.previous_beyond_noise = bool(abs(out.change_since_previous) > PAIR_THRESHOLD * noise)
    return out
