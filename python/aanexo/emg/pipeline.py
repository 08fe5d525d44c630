"""Muscle effort from sEMG (the paper's Section 4.1, SPEC §5), streaming or for a whole recording.

Per channel: signal checks ▸ start-level removal ▸ 5th-order Butterworth band-pass 20–150 Hz
(designed here with scipy, run in Rust as second-order sections) ▸ RMS over a sliding 200 ms
window ``γ`` ▸ adaptive maximum ``β`` (the largest clean RMS so far: the first 10 s calibrate it,
a larger RMS later raises it) ▸ effort ``α = γ / β`` in [0, 1].

Every sample carries quality bits (``QUALITY_BITS``); a sample with any bit set, or inside the
calibration, must never lower assistance, and no flagged stretch raises ``β``: after a flagged
sample ``β`` stays frozen until the band-pass has settled and a whole RMS window has passed
(``MuscleEffort.beta_freeze_s``), so neither the fault nor the filter's ringing from it is learnt;
and a clipped sample takes back what the window before it added to ``β`` (without known rails,
clipping is found a little after an overdriven burst begins).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aanexo import _core

NONFINITE = _core.EMG_NONFINITE
FLAT = _core.EMG_FLAT
CLIPPED = _core.EMG_CLIPPED
GAP = _core.EMG_GAP
SETTLING = _core.EMG_SETTLING
NO_REFERENCE = _core.EMG_NO_REFERENCE

QUALITY_BITS = {
    NONFINITE: "NaN or infinite sample",
    FLAT: "flat line (electrode off?)",
    CLIPPED: "clipped (at the stated rails, or pinned at the most extreme value)",
    GAP: "gap in the timestamps",
    SETTLING: "settling after a fault",
    NO_REFERENCE: "no clean RMS yet to normalise by",
}


def describe_quality(word: int) -> list[str]:
    """The quality bits of ``word`` in words."""
    return [text for bit, text in QUALITY_BITS.items() if int(word) & bit]


@dataclass
class EffortTrace:
    """The pipeline's output, one row per sample (and one column per channel if several).

    ``alpha`` is the effort in [0, 1] (the paper shows it as 0–100 %), ``rms`` is ``γ``, ``beta``
    the adaptive maximum ``β``. ``usable`` is where ``alpha`` may drive assistance down: clean
    and past calibration.
    """

    fs: float
    raw: np.ndarray
    filtered: np.ndarray
    rms: np.ndarray
    beta: np.ndarray
    alpha: np.ndarray
    calibrating: np.ndarray
    quality: np.ndarray

    @property
    def t(self) -> np.ndarray:
        return np.arange(len(self.alpha)) / self.fs

    @property
    def usable(self) -> np.ndarray:
        return (self.quality == 0) & ~self.calibrating

    @property
    def channels(self) -> int:
        return 1 if self.alpha.ndim == 1 else self.alpha.shape[1]

    def combined(self) -> tuple[np.ndarray, np.ndarray]:
        """One effort for several channels: the mean of the channels' ``alpha``, with the OR of
        their quality bits (any bad electrode keeps full assistance)."""
        if self.alpha.ndim == 1:
            return self.alpha, self.quality
        return self.alpha.mean(axis=1), np.bitwise_or.reduce(self.quality, axis=1)


class MuscleEffort:
    """The effort estimator for one or more channels at sampling rate ``fs`` (Hz).

    Parameters
    ----------
    fs : sampling rate, Hz (any rate with ``band[1] < fs / 2``).
    band, order : the Butterworth band-pass (SPEC §5: 20–150 Hz, 5th order).
    window_s : RMS window ``T`` (Eq. 13), s.
    calibration_s : calibration length, s.
    rails : ADC rails ``(low, high)`` in signal units; samples at or beyond are flagged.
    noise_floor : the electrode's expected noise, RMS after the band-pass, in signal units: a
        maximum β no larger than three times it is no reference (``NO_REFERENCE``, full
        assistance). 0 (the default): unknown.
    flat_s, flat_tol : a raw signal unchanged (within ``flat_tol``) for ``flat_s`` is flagged.
    gap_factor : a timestamp step above ``gap_factor / fs`` is flagged.
    holdoff_s : how long after a fault samples stay flagged (default: window + 50 ms).

    ``beta_freeze_s`` is how long after a flagged sample β may not rise: the band-pass's settling
    time (its slowest transient down 60 dB; 0.23 s for the default filter at 2 kHz) plus one RMS
    window.

    >>> import numpy as np
    >>> est = MuscleEffort(fs=2000)
    >>> rng = np.random.default_rng(0)
    >>> trace = est.process(rng.normal(0, 0.1, 40000))  # 20 s
    >>> bool(trace.calibrating[:20000].all()), bool(trace.calibrating[20000:].any())
    (True, False)
    >>> bool(0.0 <= trace.alpha.min() and trace.alpha.max() <= 1.0)
    True
    """

    def __init__(
        self,
        fs: float,
        band: tuple[float, float] = (20.0, 150.0),
        order: int = 5,
        window_s: float = 0.2,
        calibration_s: float = 10.0,
        *,
        rails: tuple[float, float] | None = None,
        flat_s: float = 0.05,
        flat_tol: float = 0.0,
        gap_factor: float = 1.5,
        holdoff_s: float | None = None,
        noise_floor: float = 0.0,
    ) -> None:
        from scipy import signal as sps  # the filter design; scipy is loaded only when needed

        fs = float(fs)
        if not (np.isfinite(fs) and fs > 0):
            raise ValueError(f"fs: must be a positive rate in Hz, got {fs}")
        lo, hi = (float(b) for b in band)
        if not 0 < lo < hi < fs / 2:
            raise ValueError(
                f"band: need 0 < low < high < fs/2 = {fs / 2:g} Hz, got ({lo:g}, {hi:g})"
            )
        if int(order) < 1:
            raise ValueError(f"order: must be at least 1, got {order}")
        for name, v in (
            ("window_s", window_s),
            ("calibration_s", calibration_s),
            ("flat_s", flat_s),
        ):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be >= 0 s, got {v}")
        self.fs = fs
        self.band = (lo, hi)
        self.order = int(order)
        self.window_s = float(window_s)
        self.calibration_s = float(calibration_s)
        self.sos = sps.butter(self.order, [lo, hi], "bandpass", fs=fs, output="sos")
        window = max(1, round(window_s * fs))
        # The Rust pipeline's settings by name (EffortConfig's fields, in samples).
        self._settings = {
            "fs": fs,
            "sos": self.sos,
            "window": window,
            "calibration": round(calibration_s * fs),
            "rails": None if rails is None else (float(rails[0]), float(rails[1])),
            "flat_samples": max(2, round(flat_s * fs)),
            "flat_tol": float(flat_tol),
            "gap_factor": float(gap_factor),
            "holdoff": window + round(0.05 * fs) if holdoff_s is None else round(holdoff_s * fs),
            "noise_floor": float(noise_floor),
        }
        # Validated now, not at the first sample.
        self.beta_freeze_s = _core.EffortPipeline(**self._settings).beta_freeze / fs
        self._stream: list | None = None

    def pipeline(self) -> _core.EffortPipeline:
        """A fresh Rust pipeline of one channel with these settings (what the closed loop and
        the real-time runtime run)."""
        return _core.EffortPipeline(**self._settings)

    def _pipes(self, channels: int) -> list:
        return [self.pipeline() for _ in range(channels)]

    @staticmethod
    def _prepare(signal, timestamps):
        x = np.asarray(signal, dtype=float)
        if x.ndim not in (1, 2) or x.shape[0] == 0:
            raise ValueError(f"signal: expected shape (n,) or (n, channels), got {x.shape}")
        t = None
        if timestamps is not None:
            t = np.ascontiguousarray(np.asarray(timestamps, dtype=float))
            if t.shape != (x.shape[0],):
                raise ValueError(f"timestamps: expected shape ({x.shape[0]},), got {t.shape}")
        return x, t

    def _run(self, pipes, x, t) -> EffortTrace:
        if x.ndim == 1:
            return EffortTrace(self.fs, x, *pipes[0].push(np.ascontiguousarray(x), t))
        outs = [p.push(np.ascontiguousarray(x[:, k]), t) for k, p in enumerate(pipes)]
        return self._trace(x, outs)

    def _trace(self, x, outs) -> EffortTrace:
        if x.ndim == 1:
            return EffortTrace(self.fs, x, *outs[0])
        f, r, b, a, c, q = (np.column_stack([o[i] for o in outs]) for i in range(6))
        return EffortTrace(self.fs, x, f, r, b, a, c, q)

    def process(self, signal, timestamps=None, *, zero_phase: bool = False) -> EffortTrace:
        """A whole recording, from a fresh state (the streaming state is not touched).

        Causal by default, and then identical to pushing the same samples one by one. With
        ``zero_phase=True`` (offline only), the mean of the clean signal is removed and the
        band-pass runs forwards and backwards (``scipy.signal.sosfiltfilt``), as in the paper.
        """
        x, t = self._prepare(signal, timestamps)
        pipes = self._pipes(1 if x.ndim == 1 else x.shape[1])
        if not zero_phase:
            return self._run(pipes, x, t)
        cols = x[:, None] if x.ndim == 1 else x
        outs = []
        for k, p in enumerate(pipes):
            clean, q = p.check(np.ascontiguousarray(cols[:, k]), t)
            good = (q & NONFINITE) == 0
            level = clean[good].mean() if good.any() else 0.0
            from scipy import signal as sps

            xf = np.ascontiguousarray(sps.sosfiltfilt(self.sos, clean - level))
            outs.append(p.estimate(xf, q.tolist()))
        return self._trace(x, outs)

    def push(self, samples, timestamps=None) -> np.ndarray:
        """Stream samples (shape ``(n,)`` or ``(n, channels)``); returns ``alpha`` for them."""
        if timestamps is None and self._stream is not None and len(self._stream) == 1:
            x = np.ascontiguousarray(samples, dtype=float)
            if x.ndim == 1 and x.size:
                return self._stream[0].push(x, None)[3]
        return self.push_trace(samples, timestamps).alpha

    def push_trace(self, samples, timestamps=None) -> EffortTrace:
        """Stream samples; returns the full trace of this block."""
        x, t = self._prepare(samples, timestamps)
        channels = 1 if x.ndim == 1 else x.shape[1]
        if self._stream is None:
            self._stream = self._pipes(channels)
        elif len(self._stream) != channels:
            raise ValueError(
                f"samples: the stream has {len(self._stream)} channels, got {channels}"
            )
        return self._run(self._stream, x, t)

    def reset(self) -> None:
        """Forget the stream (its filter state, RMS window and β)."""
        self._stream = None
