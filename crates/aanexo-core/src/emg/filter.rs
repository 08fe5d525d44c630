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
}
