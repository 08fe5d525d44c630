"""Synthetic biceps sEMG for the paper's four subjects (SPEC §5, ``data/subjects.toml``).

The signal is band-limited Gaussian noise whose amplitude follows a muscle activation tied to the
elbow's motion, plus a noise floor, mains hum, motion artefacts at the start of each move and a DC
offset. The activation blends four levels by the motion (flexing, extending, still and flexed,
still and extended), includes the subject's strongest contraction once during the calibration,
optional brief bursts later, and slow random variability. Deterministic for a seed.
"""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np

from aanexo.emg.recording import Recording
from aanexo.trajectory import Trajectory


def subject_profiles() -> dict[int, dict]:
    """The bundled subject profiles, defaults filled in."""
    raw = tomllib.loads(resources.files("aanexo.data").joinpath("subjects.toml").read_text("utf-8"))
    base = raw["defaults"]
    return {int(k): {**base, **v} for k, v in raw["subjects"].items()}


def _lowpass(x: np.ndarray, fc: float, fs: float) -> np.ndarray:
    from scipy import signal as sps  # loaded only when needed

    return sps.sosfiltfilt(sps.butter(2, fc, "lowpass", fs=fs, output="sos"), x)


def activation(
    subject: int,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    seed: int = 0,
    fs: float | None = None,
) -> np.ndarray:
    """The activation (fraction of the session's strongest contraction) at times ``t`` for elbow
    angle ``q`` and velocity ``qd``."""
    prof = _profile(subject)
    fs = fs or 1.0 / float(t[1] - t[0])
    rng = np.random.default_rng([seed, subject, 1])
    speed = np.max(np.abs(qd)) or 1.0
    flex = np.clip(qd / speed, 0, 1)
    ext = np.clip(-qd / speed, 0, 1)
    still = 1.0 - flex - ext
    span = np.ptp(q) or 1.0
    up = np.clip((q - q.min()) / span, 0, 1)
    level = (
        prof["flexion"] * flex
        + prof["extension"] * ext
        + still * (prof["hold"] * up + prof["rest"] * (1 - up))
    )
    level = _lowpass(level, prof["envelope_hz"], fs)
    # Slow variability: low-passed noise, scaled to the profile's RMS; generated with 5 s more
    # on each side so that the filter's edges stay out of the recording.
    pad = int(5 * fs)
    slow = _lowpass(rng.standard_normal(len(t) + 2 * pad), 0.5, fs)[pad : pad + len(t)]
    slow *= prof["variability"] / (slow.std() or 1.0)
    a = level * (1.0 + slow)
    # The strongest contraction of the session, inside the calibration.
    a = np.maximum(
        a, np.exp(-0.5 * ((t - prof["calibration_peak_s"]) / prof["calibration_peak_width_s"]) ** 2)
    )
    # Brief strong contractions after the calibration, one in each period, at a random moment.
    centres = []
    if prof["bursts_per_min"] > 0:
        period = 60.0 / prof["bursts_per_min"]
        start = 10.0
        while start + period <= t[-1] + 1e-9:
            centres.append(start + period * rng.uniform(0.2, 0.8))
            start += period
    for c in centres:
        bump = prof["burst_level"] * np.exp(-0.5 * ((t - c) / prof["burst_width_s"]) ** 2)
        a = np.maximum(a, bump)
    return np.clip(a, 0.0, 1.0)


def _profile(subject: int) -> dict:
    profiles = subject_profiles()
    if subject not in profiles:
        raise ValueError(f"subject: expected one of {sorted(profiles)}, got {subject}")
    return profiles[subject]


def muscle_table() -> dict[str, dict]:
    """The bundled muscles (``data/subjects.toml`` ``[muscles]``): joint (1-based) and role."""
    raw = tomllib.loads(resources.files("aanexo.data").joinpath("subjects.toml").read_text("utf-8"))
    return dict(raw.get("muscles", {}))


def muscle_activation(
    subject: int, name: str, t: np.ndarray, q: np.ndarray, qd: np.ndarray, seed: int, fs: float
) -> np.ndarray:
    """One muscle's activation for its joint's angle ``q`` and velocity ``qd``.

    A flexor follows the subject's profile (:func:`activation`). An extensor is the mirror
    image: the profile with the motion reversed (its concentric work while the joint extends),
    scaled by the subject's ``extensor_level``, plus ``cocontraction`` times the flexor's
    activation (the antagonists stiffen the joint together)."""
    prof = _profile(subject)
    role = muscle_table()[name]["role"]
    flexor = activation(subject, t, q, qd, seed, fs)
    if role == "flexor":
        return flexor
    mirrored = activation(subject, t, q.max() + q.min() - q, -qd, seed + 1, fs)
    return np.clip(prof["extensor_level"] * mirrored + prof["cocontraction"] * flexor, 0.0, 1.0)


def carrier_sos(prof: dict, fs: float) -> np.ndarray:
    """The band-pass that shapes the sEMG's noise carrier (the profile's ``band_hz``, fourth
    order) as second-order sections at ``fs``, for a causal generator (the simulated person)."""
    from scipy import signal as sps  # loaded only when needed

    hi = min(prof["band_hz"][1], 0.45 * fs)
    return sps.butter(4, [prof["band_hz"][0], hi], "bandpass", fs=fs, output="sos")


def _signal(prof: dict, a: np.ndarray, t: np.ndarray, qd: np.ndarray, rng, fs: float):
    """sEMG (mV) for activation ``a``: band-limited noise, noise floor, mains, motion artefacts
    where ``qd`` starts to move, DC offset."""
    from scipy import signal as sps  # loaded only when needed

    n = len(t)
    carrier = sps.sosfiltfilt(carrier_sos(prof, fs), rng.standard_normal(n))
    carrier /= carrier.std()
    emg = prof["amplitude_mv"] * a * carrier
    emg += 1e-3 * prof["noise_floor_uv"] * rng.standard_normal(n)
    phase = rng.uniform(0, 2 * np.pi)
    emg += 1e-3 * prof["mains_uv"] * np.sqrt(2) * np.sin(2 * np.pi * prof["mains_hz"] * t + phase)
    # Motion artefact: a low-frequency wobble at each start of motion.
    starts = np.flatnonzero((np.abs(qd[1:]) > 1e-9) & (np.abs(qd[:-1]) <= 1e-9)) + 1
    art = np.zeros(n)
    for s in starts:
        k = np.arange(s, min(n, s + int(0.5 * fs)))
        tau = (k - s) / fs
        art[k] += np.sin(2 * np.pi * 4.0 * tau) * np.exp(-tau / 0.12)
    return emg + (prof["artefact_mv"] * art + prof["dc_offset_mv"])


def synthetic(
    subject: int,
    duration_s: float = 90.0,
    fs: float = 2000.0,
    seed: int = 0,
    trajectory: Trajectory | None = None,
    muscles: list[str] | None = None,
) -> Recording:
    """sEMG (mV) of subject 1–4 for ``duration_s`` at ``fs``: by default the biceps, its
    activation tied to the flexion phases of ``trajectory``'s last joint (the elbow; default:
    the paper's exercise); with ``muscles`` (names in ``data/subjects.toml`` ``[muscles]``), one
    channel per muscle, each tied to its own joint's motion (:func:`muscle_activation`)."""
    prof = _profile(subject)
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise ValueError(f"duration_s: must be > 0, got {duration_s}")
    if not (np.isfinite(fs) and fs > 2 * prof["band_hz"][1]):
        raise ValueError(f"fs: must exceed {2 * prof['band_hz'][1]:g} Hz, got {fs}")
    n = int(round(duration_s * fs))
    t = np.arange(n) / fs
    tr = trajectory or Trajectory.paper()
    q, qd, _ = tr.sample(t)
    notes = [f"subject {subject}: {prof['description']}", f"seed {seed}"]
    if not muscles:
        a = activation(subject, t, q[:, -1], qd[:, -1], seed, fs)
        emg = _signal(prof, a, t, qd[:, -1], np.random.default_rng([seed, subject, 2]), fs)
        labels = [f"synthetic subject {subject} biceps"]
        return Recording(
            emg[:, None], float(fs), labels, ["mV"], None, f"synthetic:{subject}", notes
        )
    table = muscle_table()
    cols = []
    for k, name in enumerate(muscles):
        if name not in table:
            raise ValueError(f"muscles: unknown muscle '{name}' (known: {', '.join(table)})")
        j = int(table[name]["joint"]) - 1
        if not 0 <= j < q.shape[1]:
            raise ValueError(
                f"muscles: {name} moves joint {j + 1}, the trajectory has {q.shape[1]}"
            )
        mseed = seed + 7919 * (k + 1)
        a = muscle_activation(subject, name, t, q[:, j], qd[:, j], mseed, fs)
        cols.append(_signal(prof, a, t, qd[:, j], np.random.default_rng([seed, subject, 2, k]), fs))
    return Recording(
        np.column_stack(cols),
        float(fs),
        list(muscles),
        ["mV"] * len(muscles),
        None,
        f"synthetic:{subject}",
        notes,
    )
