"""Movement smoothness from a movement's speed profile: SPARC and LDLJ, as published.

- **SPARC**, the spectral arc length (Balasubramanian, Melendez-Calderon & Burdet, *IEEE TBME*
  59(8), 2012; the modified, adaptive-cut-off form of Balasubramanian, Melendez-Calderon,
  Roby-Brami & Burdet, *J NeuroEng Rehabil* 12:112, 2015): the length of the curve of the speed
  profile's normalised Fourier magnitude spectrum, from 0 Hz to a cut-off chosen by the
  spectrum itself, with the frequency axis normalised by that cut-off; negated, so that a
  smoother movement scores closer to 0 (a single smooth bump scores about −1.4; submovements,
  tremor and arrests add arcs to the spectrum and make it more negative).
- **LDLJ**, the log dimensionless jerk (Hogan & Sternad, *J Mot Behav* 41(6), 2009, who made the
  integrated squared jerk dimensionless; Balasubramanian et al. 2015, who take its log and
  recommend scaling by the peak speed): ``DJ = −(T³ / v_peak²) ∫ (d²v/dt²)² dt``,
  ``LDLJ = −ln |DJ|``; more negative is less smooth. With ``normalize="amplitude"`` the scaling
  is Hogan & Sternad's ``T⁵ / A²``, ``A`` the movement's amplitude (the integral of its speed).

Both take one movement, already segmented: its speed (a magnitude, ≥ 0) sampled at ``fs``.
They follow the authors' reference implementation (github.com/siva82kb/SPARC,
``scripts/smoothness.py``) in its discretisation, so its published examples reproduce here
(``tests/test_progress.py``): a duration of ``len(speed) / fs``, jerk by second differences,
the integral by a sum. Neither filters: jerk is a second derivative of the speed and grows with
its noise, so a caller low-passes measured speeds first (:func:`lowpass`); SPARC's cut-off
keeps it robust to noise above ``fc``.
"""

from __future__ import annotations

import math

import numpy as np

#: SPARC's defaults (Balasubramanian et al. 2015, and their reference code): the largest
#: cut-off (Hz), the amplitude threshold of the normalised spectrum, and the zero padding (the
#: FFT is ``2 ** (ceil(log2(n)) + padlevel)`` long).
SPARC_FC_HZ = 10.0
SPARC_AMP_TH = 0.05
SPARC_PADLEVEL = 4


def _speed(speed, fs: float) -> np.ndarray:
    v = np.asarray(speed, dtype=float)
    if v.ndim != 1:
        raise ValueError(f"speed: expected one movement's speed profile (1-D), got shape {v.shape}")
    if len(v) < 3:
        raise ValueError(f"speed: at least 3 samples, got {len(v)}")
    if not (np.isfinite(fs) and fs > 0):
        raise ValueError(f"fs: must be > 0 Hz, got {fs}")
    if not np.all(np.isfinite(v)):
        raise ValueError("speed: not finite (NaN or infinite samples)")
    if not np.any(v != 0):
        raise ValueError("speed: all zero (no movement)")
    return v


def sparc(
    speed,
    fs: float,
    fc: float = SPARC_FC_HZ,
    amp_th: float = SPARC_AMP_TH,
    padlevel: int = SPARC_PADLEVEL,
) -> float:
    """The spectral arc length of one movement's speed profile (dimensionless, < 0; closer to 0
    is smoother).

    The speed's Fourier magnitude ``|V(f)|`` (zero-padded), normalised by its largest value, is
    kept from 0 Hz up to the last frequency below ``fc`` where it is still at least ``amp_th``;
    over that band ``[f0, fc']`` the arc length of the curve ``(f / (fc' − f0), |V̂(f)|)`` is
    summed and negated.

    >>> t = np.arange(-1, 1, 0.01)  # the reference code's example: a Gaussian bump
    >>> round(sparc(np.exp(-5 * t**2), fs=100.0), 5)
    -1.41403
    """
    v = _speed(speed, fs)
    nfft = int(2 ** (np.ceil(np.log2(len(v))) + padlevel))
    f = np.arange(nfft // 2 + 1) * (fs / nfft)
    mag = np.abs(np.fft.rfft(v, nfft))
    mag = mag / mag.max()
    keep = f <= fc
    f, mag = f[keep], mag[keep]
    above = np.flatnonzero(mag >= amp_th)
    f, mag = f[above[0] : above[-1] + 1], mag[above[0] : above[-1] + 1]
    if len(f) < 2:
        return 0.0  # one frequency bin: no arc (a movement far shorter than 1 / fs·nfft)
    df = np.diff(f) / (f[-1] - f[0])
    return float(-np.sum(np.sqrt(df**2 + np.diff(mag) ** 2)))


def dimensionless_jerk(speed, fs: float, normalize: str = "peak_speed") -> float:
    """The dimensionless jerk of one movement's speed profile (negative): ``−(T³/v_peak²) ∫
    (d²v/dt²)² dt`` (``normalize="peak_speed"``, Balasubramanian et al. 2015), or ``−(T⁵/A²) ∫
    (d²v/dt²)² dt`` with the amplitude ``A = ∫ v dt`` (``"amplitude"``, Hogan & Sternad 2009).

    >>> t = np.arange(-1, 1, 0.01)
    >>> round(dimensionless_jerk(np.exp(-5 * t**2), fs=100.0), 5)
    -335.74684
    """
    v = _speed(speed, fs)
    dt = 1.0 / fs
    duration = len(v) * dt
    jerk = np.diff(v, 2) / dt**2
    cost = float(np.sum(jerk**2) * dt)
    if normalize == "peak_speed":
        scale = duration**3 / float(np.max(np.abs(v))) ** 2
    elif normalize == "amplitude":
        amplitude = float(np.sum(np.abs(v)) * dt)
        scale = duration**5 / amplitude**2
    else:
        raise ValueError(f"normalize: expected peak_speed or amplitude, got {normalize!r}")
    return -scale * cost


def ldlj(speed, fs: float, normalize: str = "peak_speed") -> float:
    """The log dimensionless jerk ``−ln |DJ|`` of one movement's speed profile (more negative is
    less smooth); ``normalize`` as :func:`dimensionless_jerk`.

    >>> t = np.arange(-1, 1, 0.01)
    >>> round(ldlj(np.exp(-5 * t**2), fs=100.0), 5)
    -5.81636
    """
    return float(-np.log(abs(dimensionless_jerk(speed, fs, normalize))))


def lowpass(x, fs: float, cutoff_hz: float, order: int = 2) -> np.ndarray:
    """``x`` through a zero-phase Butterworth low-pass (``scipy.signal``'s ``butter`` and
    ``sosfiltfilt``: no delay, twice the order's roll-off); unchanged when ``cutoff_hz`` is at
    or above the Nyquist frequency, or ``x`` is too short to filter."""
    from scipy.signal import butter, sosfiltfilt

    x = np.asarray(x, dtype=float)
    if cutoff_hz >= fs / 2:
        return x.copy()
    sos = butter(order, cutoff_hz, fs=fs, output="sos")
    pad = 3 * (2 * len(sos) + 1)
    if len(x) <= pad:
        return x.copy()
    return sosfiltfilt(sos, x)


#: A joint whose reference moves less than this over the run is not reported (held joints).
MIN_MOVEMENT_DEG = 5.0

#: The shortest movement measured (s).
MIN_MOVEMENT_S = 0.3


def movements(qd_d: np.ndarray, q_d: np.ndarray, qd: np.ndarray, fs: float) -> list[slice]:
    """The movements of one joint: each a stroke of the reference (one sign of ``qd_d``,
    moving at least :data:`MIN_MOVEMENT_DEG`), from where the measured velocity ``qd`` took the
    stroke's sign to where it left it; slices into the arrays, in order."""
    n = len(qd_d)
    if n < 3:
        return []
    peak = float(np.max(np.abs(qd_d)))
    if peak <= 0:
        return []
    sign = np.where(np.abs(qd_d) > 0.01 * peak, np.sign(qd_d), 0.0)
    edges = np.flatnonzero(np.diff(sign) != 0) + 1
    bounds = np.concatenate(([0], edges, [n]))
    strokes = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        s = sign[a]
        if s == 0 or b - a < 2:
            continue
        if abs(math.degrees(q_d[b - 1] - q_d[a])) < MIN_MOVEMENT_DEG:
            continue
        strokes.append((int(a), int(b), s))
    out = []
    for k, (a, b, s) in enumerate(strokes):
        lo = strokes[k - 1][0] + 1 if k else 0  # within the strokes on either side
        hi = strokes[k + 1][1] - 1 if k + 1 < len(strokes) else n
        # From where the arm's measured velocity turned this way to where it turned back: back
        # (or on, if the arm lags the reference) to the start, on (or back) to the end.
        start = a
        while start > lo and s * qd[start - 1] > 0:
            start -= 1
        while start < b - 1 and s * qd[start] <= 0:
            start += 1
        end = b
        while end < hi and s * qd[end] > 0:
            end += 1
        while end > start + 1 and s * qd[end - 1] <= 0:
            end -= 1
        if (end - start) / fs >= MIN_MOVEMENT_S:
            out.append(slice(start, end))
    return out


def smoothness(q_d: np.ndarray, qd_d: np.ndarray, qd: np.ndarray, fs: float) -> tuple[float, float]:
    """One joint's SPARC and LDLJ, each the median over its movements (:func:`movements`) of
    the speed low-passed at SPARC's cut-off; NaN without a movement."""
    vel = lowpass(qd, fs, SPARC_FC_HZ)
    sp, lj = [], []
    for s in movements(qd_d, q_d, vel, fs):
        direction = 1 if q_d[s.stop - 1] >= q_d[s.start] else -1
        speed = np.clip(direction * vel[s], 0.0, None)
        if speed.max() > 0:
            sp.append(sparc(speed, fs))
            lj.append(ldlj(speed, fs))
    return (float(np.median(sp)) if sp else math.nan, float(np.median(lj)) if lj else math.nan)
