"""SPARC and LDLJ against their published definitions and known values.

- The authors' reference implementation (Balasubramanian et al., github.com/siva82kb/SPARC,
  ``scripts/smoothness.py``) documents a Gaussian speed bump: SPARC −1.41403, dimensionless jerk
  −335.74684, LDLJ −5.81636.
- A minimum-jerk movement (Flash & Hogan 1985), ``x(τ) = A (10τ³ − 15τ⁴ + 6τ⁵)``, has
  ``∫ jerk² dt = 720 A²/T⁵`` and a peak speed ``15A/(8T)``: its dimensionless jerk is 720 with
  Hogan & Sternad's amplitude scaling and ``720·64/225 = 204.8`` with the peak speed's, whatever
  its duration and amplitude; SPARC is the same for every duration too, and matches the arc
  length of its spectrum computed from the Fourier integral itself (not an FFT).
- Noise within the movement's band, and a movement made of two submovements, make both
  measures worse; broadband noise ruins LDLJ (a second derivative) but not SPARC.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from aanexo.progress.smoothness import dimensionless_jerk, ldlj, lowpass, sparc


def min_jerk_speed(duration: float, amplitude: float, fs: float) -> np.ndarray:
    tau = np.arange(0.0, duration + 0.5 / fs, 1.0 / fs) / duration
    return amplitude / duration * 30.0 * tau**2 * (1.0 - tau) ** 2


def test_the_reference_implementations_published_examples():
    t = np.arange(-1, 1, 0.01)
    move = np.exp(-5 * t**2)
    assert sparc(move, fs=100.0) == pytest.approx(-1.41403, abs=5e-6)
    assert dimensionless_jerk(move, fs=100.0) == pytest.approx(-335.74684, abs=5e-6)
    assert ldlj(move, fs=100.0) == pytest.approx(-5.81636, abs=5e-6)


@pytest.mark.parametrize("duration, amplitude", [(0.5, 0.1), (1.0, 1.0), (2.0, 2.1), (9.0, 0.7)])
def test_ldlj_of_a_minimum_jerk_movement_is_known(duration, amplitude):
    v = min_jerk_speed(duration, amplitude, fs=1000.0)
    # Peak-speed scaling (Balasubramanian et al. 2015): −ln(204.8).
    assert ldlj(v, 1000.0) == pytest.approx(-math.log(720 * 64 / 225), abs=0.01)
    # Amplitude scaling (Hogan & Sternad 2009): −ln(720).
    assert ldlj(v, 1000.0, normalize="amplitude") == pytest.approx(-math.log(720), abs=2e-3)


def _sparc_from_the_fourier_integral(duration: float) -> float:
    """SPARC of the minimum-jerk speed from its continuous Fourier transform, by quadrature
    on a fine frequency grid: an independent route to the same definition."""

    def v(t):
        tau = t / duration
        return 30.0 * tau**2 * (1.0 - tau) ** 2 / duration

    def magnitude(x: float) -> float:
        re = quad(lambda t: v(t) * math.cos(2 * math.pi * x * t), 0, duration, limit=200)[0]
        im = quad(lambda t: v(t) * math.sin(2 * math.pi * x * t), 0, duration, limit=200)[0]
        return math.hypot(re, im)

    f = np.linspace(0.0, 10.0, 4001)
    mag = np.array([magnitude(x) for x in f])
    mag /= mag[0]
    last = np.flatnonzero(mag >= 0.05)[-1]
    f, mag = f[: last + 1], mag[: last + 1]
    return float(-np.sum(np.hypot(np.diff(f) / (f[-1] - f[0]), np.diff(mag))))


def test_sparc_of_a_minimum_jerk_movement_is_its_spectrums_arc_length():
    exact = _sparc_from_the_fourier_integral(1.0)
    assert -1.45 < exact < -1.35  # a single smooth bump scores about −1.4
    for duration in (0.5, 1.0, 2.0, 9.0):
        got = sparc(min_jerk_speed(duration, 1.0, fs=250.0), 250.0)
        # The FFT's bins put the cut-off within one bin of the exact one: 1 %.
        assert got == pytest.approx(exact, rel=0.01), duration
    # And an amplitude changes nothing (the spectrum is normalised).
    assert sparc(min_jerk_speed(1.0, 5.0, 250.0), 250.0) == pytest.approx(
        sparc(min_jerk_speed(1.0, 0.2, 250.0), 250.0), abs=1e-12
    )


def test_noise_within_the_movements_band_makes_both_worse():
    fs = 250.0
    clean = min_jerk_speed(2.0, 1.0, fs)
    # Noise the arm could make: white noise low-passed at 8 Hz (tremor, corrections).
    band = lowpass(np.random.default_rng(7).standard_normal(len(clean)), fs, 8.0)
    band /= band.std()
    scores = []
    for level in (0.0, 0.03, 0.1, 0.2):  # of the peak speed
        v = np.clip(clean + level * clean.max() * band, 0.0, None)
        scores.append((sparc(v, fs), ldlj(v, fs)))
    s, j = np.array(scores).T
    assert np.all(np.diff(s) < 0), s  # each more noise, a lower SPARC
    assert np.all(np.diff(j) < 0), j  # and a lower LDLJ
    assert s[-1] < s[0] - 0.5 and j[-1] < j[0] - 5.0


def test_broadband_noise_ruins_ldlj_not_sparc():
    """SPARC's adaptive cut-off ignores noise above the movement's band (Balasubramanian et al.
    2015, its point); jerk, a second derivative, does not: hence the report's low-pass."""
    fs = 250.0
    clean = min_jerk_speed(2.0, 1.0, fs)
    white = np.random.default_rng(7).standard_normal(len(clean))
    noisy = np.clip(clean + 0.01 * clean.max() * white, 0.0, None)  # 1 % of the peak speed
    assert sparc(noisy, fs) == pytest.approx(sparc(clean, fs), abs=0.01)
    assert ldlj(noisy, fs) < ldlj(clean, fs) - 10.0
    filtered = np.clip(lowpass(noisy, fs, 10.0), 0.0, None)
    assert ldlj(noisy, fs) < ldlj(filtered, fs) < ldlj(clean, fs)
    assert ldlj(filtered, fs) > ldlj(clean, fs) - 2.0


def test_two_submovements_are_less_smooth_than_one():
    fs = 250.0
    one = min_jerk_speed(1.0, 1.0, fs)
    previous = (sparc(one, fs), ldlj(one, fs))
    for gap in (0.3, 0.6, 0.9):  # the second bump starts `gap` s after the first
        v = np.zeros(int(round((1.0 + gap) * fs)) + 1)
        v[: len(one)] += one
        k = int(round(gap * fs))
        v[k : k + len(one)] += one
        now = (sparc(v, fs), ldlj(v, fs))
        assert now[0] < previous[0] and now[1] < previous[1], (gap, now, previous)
        previous = now


@pytest.mark.parametrize(
    "speed, message",
    [
        (np.ones((4, 2)), "1-D"),
        (np.ones(2), "at least 3 samples"),
        (np.zeros(10), "all zero"),
        (np.array([0.0, 1.0, np.nan, 0.0]), "not finite"),
    ],
)
def test_bad_input_is_one_clear_error(speed, message):
    with pytest.raises(ValueError, match=message):
        sparc(speed, 100.0)
    with pytest.raises(ValueError, match=message):
        ldlj(speed, 100.0)


def test_a_bad_rate_or_normalisation_is_refused():
    with pytest.raises(ValueError, match="fs: must be > 0"):
        sparc(np.ones(5), 0.0)
    with pytest.raises(ValueError, match="normalize"):
        ldlj(np.ones(5), 100.0, normalize="duration")


def test_the_lowpass_has_no_delay():
    fs = 250.0
    v = min_jerk_speed(2.0, 1.0, fs)
    out = lowpass(v, fs, 10.0)
    assert np.argmax(out) == np.argmax(v)  # zero phase: the peak stays where it was
    assert np.max(np.abs(out - v)) < 1e-3 * v.max()  # a smooth movement passes unchanged
