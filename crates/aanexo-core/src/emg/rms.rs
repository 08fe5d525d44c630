//! Root mean square over a sliding window (the paper's Eq. 13), updated every sample in O(1).
//!
//! The running sum of squares is kept exactly enough for hours of streaming: besides adding the
//! new square and subtracting the oldest, the sum is recomputed from the window every `len`
//! samples, which bounds the rounding drift to one window's worth and costs one extra addition
//! per sample on average.

#[derive(Clone, Debug)]
pub struct SlidingRms {
    squares: Vec<f64>,
    pos: usize,
    count: usize,
    sum: f64,
    since_refresh: usize,
}

impl SlidingRms {
    /// A window of `len ≥ 1` samples.
    pub fn new(len: usize) -> SlidingRms {
        let len = len.max(1);
        SlidingRms {
            squares: vec![0.0; len],
            pos: 0,
            count: 0,
            sum: 0.0,
            since_refresh: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.squares.len()
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    pub fn reset(&mut self) {
        self.squares.fill(0.0);
        self.pos = 0;
        self.count = 0;
        self.sum = 0.0;
        self.since_refresh = 0;
    }

    /// Add a sample; returns the RMS of the last `len` samples (of all so far, before `len`).
    #[inline(always)]
    pub fn step(&mut self, x: f64) -> f64 {
        let sq = x * x;
        let n = self.squares.len();
        self.sum += sq - self.squares[self.pos];
        self.squares[self.pos] = sq;
        self.pos += 1;
        if self.pos == n {
            self.pos = 0;
        }
        if self.count < n {
            self.count += 1;
        }
        self.since_refresh += 1;
        if self.since_refresh == n {
            self.since_refresh = 0;
            self.sum = self.squares.iter().sum();
        }
        (self.sum.max(0.0) / self.count as f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_direct_computation_and_does_not_drift() {
        let mut r = SlidingRms::new(7);
        let xs: Vec<f64> = (0..5000_i32)
            .map(|k| ((k * 37 % 101) as f64 - 50.0) * 1e3_f64.powi(k % 3 - 1))
            .collect();
        for (k, &x) in xs.iter().enumerate() {
            let got = r.step(x);
            let lo = (k + 1).saturating_sub(7);
            let w = &xs[lo..=k];
            let want = (w.iter().map(|v| v * v).sum::<f64>() / w.len() as f64).sqrt();
            assert!(
                (got - want).abs() <= 1e-12 * want.max(1.0),
                "{k}: {got} vs {want}"
            );
        }
        // After a loud stretch, silence reads as silence once the sum is refreshed (within two
        // windows): no leftover from cancellation.
        for _ in 0..14 {
            r.step(0.0);
        }
        assert_eq!(r.step(0.0), 0.0);
    }
}
