//! Muscle effort from one sEMG channel, sample by sample (the paper's Section 4.1, SPEC §5):
//! signal checks ▸ start-level removal ▸ band-pass ▸ sliding RMS `γ` ▸ adaptive maximum `β` ▸
//! `α = γ / β`.
//!
//! `β` is the largest RMS seen so far: during the calibration (the first 10 s, while the robot
//! runs its pre-programmed trajectory with full assistance) and afterwards, whenever a larger RMS
//! appears. Only a clean, full window may raise it. Every sample carries quality bits; a sample
//! with any bit set must not be used to lower assistance, and no flagged stretch raises `β`:
//! after the last flagged sample `β` stays frozen for the band-pass's settling time (its
//! transients down 60 dB) plus a whole RMS window, so that no window that holds a flagged sample,
//! or the filter's ringing from one, can raise it ([`EffortConfig::beta_freeze`]). A clipped
//! sample also takes back what the last window's samples added to `β`: without known rails the
//! clipping is found a little after an overdriven burst begins.

use super::filter::SosFilter;
use super::rms::SlidingRms;

/// Quality bit: the raw sample is NaN or infinite (the last valid value is used in its place).
pub const NONFINITE: u32 = 1;
/// Quality bit: the raw signal has not changed for `flat_samples` (electrode off, stuck ADC).
pub const FLAT: u32 = 2;
/// Quality bit: the raw sample is at or beyond the ADC rails, or pinned at the most extreme
/// value seen so far for `clip_run` samples in a row (an amplifier saturating, rails unknown).
pub const CLIPPED: u32 = 4;
/// Quality bit: the timestamps jump by more than `gap_factor / fs`, or go backwards.
pub const GAP: u32 = 8;
/// Quality bit: a fault ended less than `holdoff` samples ago; the filter and the RMS window
/// still hold it.
pub const SETTLING: u32 = 16;
/// Quality bit: no clean full-window RMS yet, so there is no maximum to divide by (or the
/// maximum is no larger than `NOISE_REFERENCE` times the electrode's stated noise floor).
pub const NO_REFERENCE: u32 = 32;

/// A reference `β` must exceed this many times the stated noise floor to count.
pub const NOISE_REFERENCE: f64 = 3.0;

/// The band-pass has settled after a fault once its slowest transient has fallen by this much
/// (60 dB): a clipped burst rail to rail then rings at well under a percent of a clean RMS.
pub const SETTLE_DECAY: f64 = 1e-3;

/// The settings of the pipeline, in samples where they count samples.
#[derive(Clone, Debug, PartialEq)]
pub struct EffortConfig {
    pub fs: f64,
    /// RMS window, samples (the paper's T; 200 ms by default).
    pub window: usize,
    /// Calibration length, samples (10 s by default).
    pub calibration: usize,
    /// ADC rails `(low, high)`; samples at or beyond them are flagged [`CLIPPED`].
    pub rails: Option<(f64, f64)>,
    /// Samples in a row exactly at the largest (or smallest) value seen so far that count as
    /// clipped without known rails ([`CLIPPED`]).
    pub clip_run: usize,
    /// Unchanged samples (within `flat_tol`) before the signal counts as [`FLAT`].
    pub flat_samples: usize,
    pub flat_tol: f64,
    /// A timestamp step above `gap_factor / fs` is a [`GAP`].
    pub gap_factor: f64,
    /// Samples after a fault that stay flagged [`SETTLING`].
    pub holdoff: usize,
    /// The electrode's expected noise, RMS after the band-pass, in signal units (0: unknown).
    /// An effort measured against a maximum that is mostly noise is no effort at all.
    pub noise_floor: f64,
    /// Samples the band-pass needs to forget a fault (its ringing down by [`SETTLE_DECAY`]).
    /// `None`: from the filter's slowest pole, when the pipeline is built ([`MuscleEffort::new`]).
    pub settle: Option<usize>,
}

impl EffortConfig {
    /// Defaults of SPEC §5 for a sampling rate: 200 ms window, 10 s calibration, flat after
    /// 50 ms, gaps above 1.5 sample periods, hold-off = window + 50 ms.
    pub fn new(fs: f64) -> EffortConfig {
        let window = (0.2 * fs).round().max(1.0) as usize;
        EffortConfig {
            fs,
            window,
            calibration: (10.0 * fs).round() as usize,
            rails: None,
            clip_run: (0.0015 * fs).round().max(3.0) as usize,
            flat_samples: (0.05 * fs).round().max(2.0) as usize,
            flat_tol: 0.0,
            gap_factor: 1.5,
            holdoff: window + (0.05 * fs).round() as usize,
            noise_floor: 0.0,
            settle: None,
        }
    }

    /// Samples after a flagged one during which `β` may not rise: the filter's settling plus a
    /// whole RMS window, so the first window that may raise `β` starts after the ringing.
    pub fn beta_freeze(&self) -> usize {
        self.window + self.settle.unwrap_or(0)
    }

    pub fn validate(&self) -> Result<(), String> {
        if !(self.fs.is_finite() && self.fs > 0.0) {
            return Err(format!(
                "fs: must be a positive rate in Hz, got {}",
                self.fs
            ));
        }
        if self.window == 0 {
            return Err("window: must be at least one sample".into());
        }
        if let Some((lo, hi)) = self.rails {
            if lo.is_nan() || hi.is_nan() || lo >= hi {
                return Err(format!("rails: need low < high, got ({lo}, {hi})"));
            }
        }
        if !(self.noise_floor.is_finite() && self.noise_floor >= 0.0) {
            return Err(format!(
                "noise_floor: must be >= 0, got {}",
                self.noise_floor
            ));
        }
        if self.clip_run < 2 {
            return Err("clip_run: must be at least 2".into());
        }
        if self.flat_samples < 2 {
            return Err("flat_samples: must be at least 2".into());
        }
        if self.flat_tol.is_nan()
            || self.flat_tol < 0.0
            || self.gap_factor.is_nan()
            || self.gap_factor <= 1.0
        {
            return Err("flat_tol must be >= 0 and gap_factor > 1".into());
        }
        Ok(())
    }
}

/// Per-sample checks of the raw signal; returns the value to filter and the quality bits.
#[derive(Clone, Debug)]
pub struct QualityMonitor {
    cfg: EffortConfig,
    last_valid: Option<f64>,
    last_raw: f64,
    flat_run: usize,
    last_t: Option<f64>,
    hi: f64,
    lo: f64,
    at_hi: usize,
    at_lo: usize,
}

impl QualityMonitor {
    pub fn new(cfg: &EffortConfig) -> QualityMonitor {
        QualityMonitor {
            cfg: cfg.clone(),
            last_valid: None,
            last_raw: f64::NAN,
            flat_run: 0,
            last_t: None,
            hi: f64::NEG_INFINITY,
            lo: f64::INFINITY,
            at_hi: 0,
            at_lo: 0,
        }
    }

    #[inline]
    pub fn step(&mut self, x: f64, t: Option<f64>) -> (f64, u32) {
        let mut q = 0;
        if let Some(t) = t {
            if let Some(prev) = self.last_t {
                let dt = t - prev;
                if !(dt > 0.0 && dt <= self.cfg.gap_factor / self.cfg.fs) {
                    q |= GAP;
                }
            }
            self.last_t = Some(t);
        }
        let clean = if x.is_finite() {
            if let Some((lo, hi)) = self.cfg.rails {
                if x <= lo || x >= hi {
                    q |= CLIPPED;
                }
            }
            // Pinned at the extreme: the way a saturating amplifier repeats its last code.
            if x >= self.hi {
                self.at_hi = if x == self.hi { self.at_hi + 1 } else { 1 };
                self.hi = x;
            } else {
                self.at_hi = 0;
            }
            if x <= self.lo {
                self.at_lo = if x == self.lo { self.at_lo + 1 } else { 1 };
                self.lo = x;
            } else {
                self.at_lo = 0;
            }
            if self.at_hi >= self.cfg.clip_run || self.at_lo >= self.cfg.clip_run {
                q |= CLIPPED;
            }
            if (x - self.last_raw).abs() <= self.cfg.flat_tol {
                self.flat_run += 1;
            } else {
                self.flat_run = 0;
            }
            if self.flat_run + 1 >= self.cfg.flat_samples {
                q |= FLAT;
            }
            self.last_raw = x;
            self.last_valid = Some(x);
            x
        } else {
            q |= NONFINITE;
            self.flat_run = 0;
            self.last_raw = f64::NAN;
            self.last_valid.unwrap_or(0.0)
        };
        (clean, q)
    }
}

/// One sample of the pipeline's output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EffortSample {
    pub filtered: f64,
    /// `γ`, the RMS over the window.
    pub rms: f64,
    /// `β`, the adaptive maximum.
    pub beta: f64,
    /// `α = γ / β` in [0, 1].
    pub alpha: f64,
    pub calibrating: bool,
    pub quality: u32,
}

/// RMS, adaptive maximum and effort from the filtered signal and the raw quality bits.
#[derive(Clone, Debug)]
pub struct EffortEstimator {
    cfg: EffortConfig,
    rms: SlidingRms,
    beta: f64,
    n: usize,
    since_fault: usize,
    freeze: usize,
    /// `β` after each of the last `window` samples (a ring; the oldest at `hpos`).
    history: Vec<f64>,
    hpos: usize,
}

impl EffortEstimator {
    pub fn new(cfg: &EffortConfig) -> EffortEstimator {
        EffortEstimator {
            cfg: cfg.clone(),
            rms: SlidingRms::new(cfg.window),
            beta: 0.0,
            n: 0,
            since_fault: usize::MAX,
            freeze: cfg.beta_freeze(),
            history: vec![0.0; cfg.window.max(1)],
            hpos: 0,
        }
    }

    #[inline]
    pub fn step(&mut self, filtered: f64, raw_quality: u32) -> EffortSample {
        let gamma = self.rms.step(filtered);
        self.n += 1;
        let mut q = raw_quality;
        if q != 0 {
            self.since_fault = 0;
        } else {
            self.since_fault = self.since_fault.saturating_add(1);
            if self.since_fault <= self.cfg.holdoff {
                q |= SETTLING;
            }
        }
        // A clipped sample is found late when the rails are not known (the run pinned at the
        // extreme comes after the overdriven burst began): the windows of the last `window`
        // samples may already hold its start, so what they added to β is taken back.
        if raw_quality & CLIPPED != 0 {
            self.beta = self.beta.min(self.history[self.hpos]);
        }
        // `since_fault` is how far back the last flagged sample is: the window, and the filter's
        // memory before it, must both be past it.
        if q == 0
            && self.n >= self.cfg.window
            && self.since_fault >= self.freeze
            && gamma > self.beta
        {
            self.beta = gamma;
        }
        self.history[self.hpos] = self.beta;
        self.hpos += 1;
        if self.hpos == self.history.len() {
            self.hpos = 0;
        }
        let alpha = if self.beta > 0.0 && self.beta > NOISE_REFERENCE * self.cfg.noise_floor {
            (gamma / self.beta).min(1.0)
        } else {
            q |= NO_REFERENCE;
            0.0
        };
        EffortSample {
            filtered,
            rms: gamma,
            beta: self.beta,
            alpha,
            calibrating: self.n <= self.cfg.calibration,
            quality: q,
        }
    }
}

/// The whole causal pipeline for one channel.
#[derive(Clone, Debug)]
pub struct MuscleEffort {
    cfg: EffortConfig,
    monitor: QualityMonitor,
    filter: SosFilter,
    estimator: EffortEstimator,
    start_level: Option<f64>,
}

impl MuscleEffort {
    /// The settling time not stated (`cfg.settle` None) is the filter's: its slowest pole's
    /// envelope down by [`SETTLE_DECAY`], at most one second.
    pub fn new(mut cfg: EffortConfig, sos: &[[f64; 6]]) -> Result<MuscleEffort, String> {
        cfg.validate()?;
        let filter = SosFilter::new(sos)?;
        if cfg.settle.is_none() {
            let most = cfg.fs.round().max(1.0) as usize;
            cfg.settle = Some(filter.settling_samples(SETTLE_DECAY, most));
        }
        Ok(MuscleEffort {
            monitor: QualityMonitor::new(&cfg),
            filter,
            estimator: EffortEstimator::new(&cfg),
            start_level: None,
            cfg,
        })
    }

    pub fn config(&self) -> &EffortConfig {
        &self.cfg
    }

    /// Back to the state before the first sample (β forgotten too).
    pub fn reset(&mut self) {
        self.monitor = QualityMonitor::new(&self.cfg);
        self.filter.reset();
        self.estimator = EffortEstimator::new(&self.cfg);
        self.start_level = None;
    }

    /// One raw sample (and its timestamp, if the source has them).
    ///
    /// The first valid sample's level is subtracted before the band-pass: a band-pass has no
    /// gain at DC, so this is the filter started in its steady state, and a DC offset at start-up
    /// cannot ring through into `β`.
    #[inline]
    pub fn push(&mut self, x: f64, t: Option<f64>) -> EffortSample {
        let (clean, q) = self.monitor.step(x, t);
        if self.start_level.is_none() && q & NONFINITE == 0 {
            self.start_level = Some(clean);
        }
        let f = self.filter.step(clean - self.start_level.unwrap_or(0.0));
        self.estimator.step(f, q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2nd-order high-pass-ish section good enough to exercise the pipeline.
    const SOS: [[f64; 6]; 1] = [[0.9, -1.8, 0.9, 1.0, -1.79, 0.81]];

    fn cfg() -> EffortConfig {
        let mut c = EffortConfig::new(1000.0);
        c.calibration = 2000;
        c
    }

    fn noise(k: usize) -> f64 {
        // Deterministic zero-mean pseudo-noise.
        let v = (k as u64)
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((v >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }

    #[test]
    fn beta_is_the_running_maximum_of_clean_full_windows() {
        let mut p = MuscleEffort::new(cfg(), &SOS).unwrap();
        let mut beta_prev = 0.0;
        let mut seen_max: f64 = 0.0;
        for k in 0..6000 {
            // Loud during 1000..1500 (calibration), louder at 4000..4300 (after it).
            let amp = match k {
                1000..=1499 => 1.0,
                4000..=4299 => 2.0,
                _ => 0.2,
            };
            let s = p.push(amp * noise(k), None);
            assert!(s.beta >= beta_prev, "β never falls");
            assert!((0.0..=1.0).contains(&s.alpha));
            if s.quality == 0 {
                seen_max = seen_max.max(s.rms);
                assert!((s.beta - seen_max).abs() < 1e-15);
            }
            assert_eq!(s.calibrating, k < 2000);
            beta_prev = s.beta;
        }
        assert!(
            beta_prev > 0.5,
            "raised by the louder burst after calibration: {beta_prev}"
        );
    }

    #[test]
    fn faults_are_flagged_and_never_raise_beta() {
        let mut c = cfg();
        c.rails = Some((-5.0, 5.0));
        let mut p = MuscleEffort::new(c.clone(), &SOS).unwrap();
        let mut out = Vec::new();
        for k in 0..5000 {
            let x = match k {
                2500 => f64::NAN,
                3000..=3099 => 7.0, // clipped and flat
                _ => 0.2 * noise(k),
            };
            out.push(p.push(
                x,
                Some(k as f64 / 1000.0 + if k >= 4000 { 0.5 } else { 0.0 }),
            ));
        }
        assert!(out[2500].quality & NONFINITE != 0);
        assert!(out[3000].quality & CLIPPED != 0);
        assert!(out[3060].quality & FLAT != 0, "flat after 50 ms");
        assert!(out[4000].quality & GAP != 0 && out[4001].quality & GAP == 0);
        for k in [2501, 2700, 3100, 3300, 4001, 4200] {
            assert!(out[k].quality & SETTLING != 0, "{k}");
        }
        assert_eq!(out[2999].quality, 0);
        // The clipped burst is huge, but β stayed at the clean level.
        let clean_beta = out[2499].beta;
        assert!(
            out[4999].beta < 2.0 * clean_beta,
            "{} vs {clean_beta}",
            out[4999].beta
        );
        assert!(out[3050].rms > 3.0 * clean_beta, "the burst is loud");
    }

    /// The default band-pass at 2 kHz: `scipy.signal.butter(5, [20, 150], 'bandpass', fs=2000,
    /// output='sos')`.
    const BUTTER_2K: [[f64; 6]; 5] = [
        [
            0.0001955724710574047,
            0.0003911449421148094,
            0.0001955724710574047,
            1.0,
            -1.4397314093353615,
            0.5683720243984693,
        ],
        [1.0, 2.0, 1.0, 1.0, -1.614635597893644, 0.8057068744864406],
        [1.0, 0.0, -1.0, 1.0, -1.6320628962127062, 0.6568772224012795],
        [1.0, -2.0, 1.0, 1.0, -1.8986803038887068, 0.9037416729929362],
        [1.0, -2.0, 1.0, 1.0, -1.965795751909269, 0.969806065936891],
    ];

    #[test]
    fn beta_stays_frozen_until_the_filter_has_forgotten_a_clipped_burst() {
        // 2 kHz, a DC level of 0.5, rails ±1; at 10 s a 1 s burst overdriven into the low rail
        // (a motion artefact): the band-pass rings from the step back to the level for longer
        // than the hold-off, and that ringing must not raise β.
        let fs = 2000.0;
        let mut c = EffortConfig::new(fs);
        c.calibration = 4000;
        c.rails = Some((-1.0, 1.0));
        let clean = |k: usize| 0.5 + 0.1 * noise(k);
        let (a, b) = (20_000, 22_000);
        let burst = |k: usize| {
            if (a..b).contains(&k) {
                (-1.5 + 2.0 * noise(k)).clamp(-1.0, 1.0)
            } else {
                clean(k)
            }
        };
        let mut p = MuscleEffort::new(c.clone(), &BUTTER_2K).unwrap();
        let mut q = MuscleEffort::new(c, &BUTTER_2K).unwrap();
        let settle = p.config().settle.unwrap();
        assert!((300..600).contains(&settle), "{settle} samples");
        assert_eq!(p.config().beta_freeze(), 400 + settle);
        let n = 40_000;
        let (out, reference): (Vec<_>, Vec<_>) = (0..n)
            .map(|k| (p.push(burst(k), None), q.push(clean(k), None)))
            .unzip();
        let flagged = out[a..b].iter().filter(|s| s.quality != 0).count();
        assert!(flagged as f64 > 0.99 * (b - a) as f64, "{flagged}");
        let before = out[a - 1].beta;
        assert!(
            out[n - 1].beta < 1.02 * before,
            "β after the burst {} vs {before} before it",
            out[n - 1].beta
        );
        let last = (a..b)
            .rev()
            .find(|&k| out[k].quality & CLIPPED != 0)
            .unwrap();
        for (k, s) in out.iter().enumerate().skip(a) {
            if k < last + p.config().beta_freeze() {
                assert_eq!(s.beta, before, "β frozen at {k}");
            }
        }
        // And so the effort reads as it would have without the burst.
        let (mut got, mut want) = (0.0, 0.0);
        for k in b + 4000..n {
            got += out[k].alpha;
            want += reference[k].alpha;
        }
        assert!(got > 0.98 * want, "α after the burst: {got} vs {want}");
    }

    #[test]
    fn clipping_found_late_takes_back_what_the_bursts_onset_added_to_beta() {
        // No rails stated: an overdriven burst, clipped at ±0.6 (beyond every sample before
        // it), is found only once a run of samples sits at the extreme — tens of ms in, after
        // its first windows have raised β.
        let mut c = EffortConfig::new(2000.0);
        c.calibration = 4000;
        let (a, b) = (20_000, 22_000);
        let x = |k: usize| {
            // splitmix64: consecutive samples independent (runs at the extreme happen).
            let mut z = (k as u64).wrapping_add(1).wrapping_mul(0x9E3779B97F4A7C15);
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
            z ^= z >> 31;
            let v = 0.1 * ((z >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
            if (a..b).contains(&k) {
                (16.0 * v).clamp(-0.6, 0.6)
            } else {
                v
            }
        };
        let mut p = MuscleEffort::new(c, &BUTTER_2K).unwrap();
        let out: Vec<_> = (0..30_000).map(|k| p.push(x(k), None)).collect();
        let first = (a..b).find(|&k| out[k].quality & CLIPPED != 0).unwrap();
        let before = out[a - 1].beta;
        assert!(first > a + 40, "found late: {} samples in", first - a);
        assert!(
            out[a..first].iter().any(|s| s.beta > 1.5 * before),
            "the onset raised β: {} samples, {:?} vs {before}",
            first - a,
            out[a..first].iter().map(|s| s.beta).fold(0.0, f64::max)
        );
        assert_eq!(out[first].beta, before, "and the clipping took it back");
        assert!(out[29_999].beta < 1.02 * before, "{}", out[29_999].beta);
    }

    #[test]
    fn beta_rises_again_after_the_freeze() {
        let mut p = MuscleEffort::new(cfg(), &SOS).unwrap();
        let freeze = p.config().beta_freeze();
        let mut out = Vec::new();
        for k in 0..6000 {
            let x = match k {
                3000 => f64::NAN,
                k if (3000 + freeze..3000 + freeze + 300).contains(&k) => 2.0 * noise(k),
                _ => 0.2 * noise(k),
            };
            out.push(p.push(x, None));
        }
        assert_eq!(out[3000 + freeze - 1].beta, out[2999].beta);
        assert!(
            out[5999].beta > 3.0 * out[2999].beta,
            "a louder clean burst raises β"
        );
    }

    #[test]
    fn dc_offset_at_start_does_not_ring_into_beta() {
        let mut p = MuscleEffort::new(cfg(), &SOS).unwrap();
        let mut q = MuscleEffort::new(cfg(), &SOS).unwrap();
        for k in 0..3000 {
            let a = p.push(1500.0 + 0.2 * noise(k), None);
            let b = q.push(0.2 * noise(k), None);
            assert!((a.filtered - b.filtered).abs() < 1e-9, "{k}");
        }
    }

    #[test]
    fn no_reference_until_a_clean_window() {
        let mut p = MuscleEffort::new(cfg(), &SOS).unwrap();
        let s = p.push(0.1, None);
        assert!(s.quality & NO_REFERENCE != 0 && s.alpha == 0.0);
    }
}
