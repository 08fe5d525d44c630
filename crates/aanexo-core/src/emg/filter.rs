//! A streaming cascade of second-order sections, in the transposed direct form II that
//! `scipy.signal.sosfilt` uses, so it gives scipy's numbers sample by sample.
//!
//! The coefficients come from the filter design (`scipy.signal.butter(..., output='sos')`): each
//! section is `[b0, b1, b2, a0, a1, a2]` with `a0 = 1`.
//!
//! Offline, [`SosFilter::zero_phase`] runs the cascade forward and then backward (scipy's
//! `sosfiltfilt`), and [`butterworth_lowpass2`] designs the one filter the engine needs without
//! scipy: the 2nd-order Butterworth low-pass of the chattering index, `H(s) = 1/(s² + √2 s + 1)`
//! at `ωc = 2 fs tan(π fc / fs)` (pre-warped) through the bilinear transform `s = 2 fs (z − 1)/(z + 1)`.

/// A streaming SOS filter: state is kept between calls, one sample in, one out.
#[derive(Clone, Debug)]
pub struct SosFilter {
    sections: Vec<[f64; 5]>,
    state: Vec<[f64; 2]>,
}

impl SosFilter {
    /// From rows `[b0, b1, b2, a0, a1, a2]`; rows with `a0 ≠ 1` are normalised.
    pub fn new(sos: &[[f64; 6]]) -> Result<SosFilter, String> {
        if sos.is_empty() {
            return Err("sos: need at least one second-order section".into());
        }
        let mut sections = Vec::with_capacity(sos.len());
        for (k, s) in sos.iter().enumerate() {
            if s.iter().any(|v| !v.is_finite()) || s[3] == 0.0 {
                return Err(format!("sos: section {k} is not a valid biquad: {s:?}"));
            }
            let a0 = s[3];
            sections.push([s[0] / a0, s[1] / a0, s[2] / a0, s[4] / a0, s[5] / a0]);
        }
        Ok(SosFilter {
            state: vec![[0.0; 2]; sections.len()],
            sections,
        })
    }

    /// Zero the state (the filter at rest).
    pub fn reset(&mut self) {
        for z in &mut self.state {
            *z = [0.0; 2];
        }
    }

    /// Filter one sample.
    #[inline(always)]
    pub fn step(&mut self, x: f64) -> f64 {
        let mut v = x;
        for (c, z) in self.sections.iter().zip(self.state.iter_mut()) {
            let y = c[0] * v + z[0];
            z[0] = c[1] * v - c[3] * y + z[1];
            z[1] = c[2] * v - c[4] * y;
            v = y;
        }
        v
    }

    /// The largest pole radius of the cascade: how slowly its transients (a step, an impulse)
    /// die away, a factor of `r` per sample.
    pub fn slowest_pole(&self) -> f64 {
        self.sections
            .iter()
            .map(|c| {
                // z² + a1 z + a2 = 0
                let (a1, a2) = (c[3], c[4]);
                let disc = a1 * a1 - 4.0 * a2;
                if disc < 0.0 {
                    a2.abs().sqrt()
                } else {
                    let s = disc.sqrt();
                    (0.5 * (-a1 + s)).abs().max((0.5 * (-a1 - s)).abs())
                }
            })
            .fold(0.0, f64::max)
    }

    /// Samples until a transient's envelope has fallen by `decay` (for example 1e-3, 60 dB) at
    /// the slowest pole's rate; `max` when the cascade does not settle within it (a pole on or
    /// outside the unit circle, perhaps cancelled by a zero).
    pub fn settling_samples(&self, decay: f64, max: usize) -> usize {
        let r = self.slowest_pole();
        if r.is_nan() || r >= 1.0 {
            return max;
        }
        if r <= 0.0 {
            return 1;
        }
        let n = (decay.ln() / r.ln()).ceil();
        if n.is_finite() && n < max as f64 {
            (n as usize).max(1)
        } else {
            max
        }
    }

    /// Filter a block in place.
    pub fn process(&mut self, x: &mut [f64]) {
        for v in x.iter_mut() {
            *v = self.step(*v);
        }
    }

    /// The samples each end of a zero-phase pass is extended by: three times the cascade's
    /// length in taps, `2·sections + 1` less the sections whose last taps are all zero (scipy's
    /// `sosfiltfilt` default).
    pub fn zero_phase_pad(&self) -> usize {
        let zero_b = self.sections.iter().filter(|c| c[2] == 0.0).count();
        let zero_a = self.sections.iter().filter(|c| c[4] == 0.0).count();
        3 * (2 * self.sections.len() + 1 - zero_b.min(zero_a))
    }

    /// Put the state where a constant input `x` would have left it (each section at its DC
    /// gain times what reaches it), so a pass starts without a transient.
    fn settle_at(&mut self, x: f64) {
        let mut v = x;
        for (c, z) in self.sections.iter().zip(self.state.iter_mut()) {
            let [b0, b1, b2, a1, a2] = *c;
            let y = v * (b0 + b1 + b2) / (1.0 + a1 + a2);
            z[1] = b2 * v - a2 * y;
            z[0] = b1 * v - a1 * y + z[1];
            v = y;
        }
    }

    /// Zero-phase filtering of a whole signal: forward, then backward over the result, so the
    /// gain is the filter's squared and the phase nothing. As `scipy.signal.sosfiltfilt` with
    /// its defaults: `x` is extended at each end by [`SosFilter::zero_phase_pad`] samples of its
    /// odd reflection (`2 x₀ − x_k`), and each pass starts at the steady state of its first
    /// sample. The filter's own state is left reset. An error if `x` is not longer than the pad.
    pub fn zero_phase(&mut self, x: &[f64], out: &mut Vec<f64>) -> Result<(), String> {
        let pad = self.zero_phase_pad();
        let n = x.len();
        if n <= pad {
            return Err(format!(
                "zero-phase filter: {n} samples, need more than the {pad} it pads each end with"
            ));
        }
        out.clear();
        out.reserve(n + 2 * pad);
        let (first, last) = (x[0], x[n - 1]);
        out.extend((1..=pad).rev().map(|k| 2.0 * first - x[k]));
        out.extend_from_slice(x);
        out.extend((1..=pad).map(|k| 2.0 * last - x[n - 1 - k]));
        self.settle_at(out[0]);
        self.process(out);
        out.reverse();
        self.settle_at(out[0]);
        self.process(out);
        out.reverse();
        out.truncate(n + pad);
        out.drain(..pad);
        self.reset();
        Ok(())
    }
}

/// The 2nd-order Butterworth low-pass at `fc` Hz for a sampling rate `fs` Hz, as one section
/// `[b0, b1, b2, 1, a1, a2]`: with `K = tan(π fc / fs)` and `D = 1 + √2 K + K²`,
/// `b = K² (1, 2, 1) / D` and `a = (1, 2 (K² − 1) / D, (1 − √2 K + K²) / D)`. An error unless
/// `0 < fc < fs / 2`.
pub fn butterworth_lowpass2(fc: f64, fs: f64) -> Result<[f64; 6], String> {
    if !(fc > 0.0 && fs.is_finite() && fc < 0.5 * fs) {
        return Err(format!(
            "low-pass: the cutoff must lie between 0 and half the rate, got {fc} Hz at {fs} Hz"
        ));
    }
    let k = (std::f64::consts::PI * fc / fs).tan();
    let (k2, r2k) = (k * k, std::f64::consts::SQRT_2 * k);
    let d = 1.0 + r2k + k2;
    let b0 = k2 / d;
    Ok([
        b0,
        2.0 * b0,
        b0,
        1.0,
        2.0 * (k2 - 1.0) / d,
        (1.0 - r2k + k2) / d,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_section_is_a_difference_equation() {
        // y[n] = 0.5 x[n] + 0.25 x[n-1] + 0.3 y[n-1]
        let mut f = SosFilter::new(&[[0.5, 0.25, 0.0, 1.0, -0.3, 0.0]]).unwrap();
        let x = [1.0, 0.0, 2.0, -1.0];
        let mut y_prev = 0.0;
        let mut x_prev = 0.0;
        for &xi in &x {
            let want = 0.5 * xi + 0.25 * x_prev + 0.3 * y_prev;
            let got = f.step(xi);
            assert!((got - want).abs() < 1e-15);
            y_prev = want;
            x_prev = xi;
        }
        assert!(SosFilter::new(&[]).is_err());
        assert!(SosFilter::new(&[[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]).is_err());
    }

    #[test]
    fn settling_follows_the_slowest_pole() {
        // Poles 0.5 and 0.9 (real), and a complex pair of radius 0.95.
        let f = SosFilter::new(&[
            [1.0, 0.0, 0.0, 1.0, -1.4, 0.45],
            [1.0, 0.0, 0.0, 1.0, -1.6, 0.9025],
        ])
        .unwrap();
        assert!((f.slowest_pole() - 0.95).abs() < 1e-12);
        let n = f.settling_samples(1e-3, 10_000);
        assert!(0.95f64.powi(n as i32) <= 1e-3 && 0.95f64.powi(n as i32 - 1) > 1e-3);
        // An impulse has died down by then (to within the section gains).
        let mut g = f.clone();
        let h: Vec<f64> = (0..n + 200)
            .map(|k| g.step(if k == 0 { 1.0 } else { 0.0 }))
            .collect();
        let peak = h.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(h[n..].iter().all(|v| v.abs() < 0.05 * peak));
        // A pole on the unit circle never settles: the cap.
        let i = SosFilter::new(&[[1.0, -2.0, 1.0, 1.0, -1.9, 0.9]]).unwrap();
        assert_eq!(i.settling_samples(1e-3, 777), 777);
    }

    #[test]
    fn the_butterworth_low_pass_is_half_power_at_its_cutoff_and_one_at_dc() {
        let (fc, fs) = (10.0, 1000.0);
        let c = butterworth_lowpass2(fc, fs).unwrap();
        let gain = |f: f64| {
            // |B(e^jw)| / |A(e^jw)|
            let w = 2.0 * std::f64::consts::PI * f / fs;
            let (re_b, im_b) = (
                c[0] + c[1] * w.cos() + c[2] * (2.0 * w).cos(),
                -(c[1] * w.sin() + c[2] * (2.0 * w).sin()),
            );
            let (re_a, im_a) = (
                1.0 + c[4] * w.cos() + c[5] * (2.0 * w).cos(),
                -(c[4] * w.sin() + c[5] * (2.0 * w).sin()),
            );
            ((re_b * re_b + im_b * im_b) / (re_a * re_a + im_a * im_a)).sqrt()
        };
        assert!((gain(0.0) - 1.0).abs() < 1e-12);
        assert!((gain(fc) - 0.5f64.sqrt()).abs() < 1e-12);
        assert!(gain(10.0 * fc) < 0.011); // -40 dB a decade
        for bad in [
            (0.0, fs),
            (500.0, fs),
            (-1.0, fs),
            (f64::NAN, fs),
            (10.0, f64::INFINITY),
        ] {
            assert!(butterworth_lowpass2(bad.0, bad.1).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn zero_phase_keeps_a_slow_wave_in_place_and_a_constant_exact() {
        let fs = 1000.0;
        let mut f = SosFilter::new(&[butterworth_lowpass2(10.0, fs).unwrap()]).unwrap();
        assert_eq!(f.zero_phase_pad(), 9);
        let mut out = Vec::new();
        f.zero_phase(&[2.5; 50], &mut out).unwrap();
        assert!(out.iter().all(|v| (v - 2.5).abs() < 1e-12));
        // A 1 Hz sine: gain |H|² ≈ 1 and no delay, away from the ends.
        let x: Vec<f64> = (0..4000)
            .map(|k| (2.0 * std::f64::consts::PI * k as f64 / fs).sin())
            .collect();
        f.zero_phase(&x, &mut out).unwrap();
        assert_eq!(out.len(), x.len());
        let worst = (500..3500)
            .map(|k| (out[k] - x[k]).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "{worst}");
        // The state is left at rest, and a signal no longer than the pad is refused.
        assert_eq!(f.step(0.0), 0.0);
        assert!(f.zero_phase(&x[..9], &mut out).is_err());
    }
}
