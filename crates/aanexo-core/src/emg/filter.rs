//! A streaming cascade of second-order sections, in the transposed direct form II that
//! `scipy.signal.sosfilt` uses, so it gives scipy's numbers sample by sample.
//!
//! The coefficients come from the filter design (`scipy.signal.butter(..., output='sos')`): each
//! section is `[b0, b1, b2, a0, a1, a2]` with `a0 = 1`.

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
}
