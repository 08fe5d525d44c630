//! The slew limit: in every state the torque of a joint changes by at most its rate (N·m/s,
//! `rated_torque / torque_slew_s`) times the time since the last command, so no control law,
//! no stop and no switch between them can step the torque.

#[derive(Clone, Debug)]
pub struct SlewLimit {
    /// N·m/s per joint.
    rate: Vec<f64>,
    last: Vec<f64>,
    bits: u32,
}

impl SlewLimit {
    pub fn new(rate: Vec<f64>) -> Result<SlewLimit, String> {
        if rate.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err("supervisor: slew rates must be > 0".into());
        }
        let n = rate.len();
        Ok(SlewLimit {
            rate,
            last: vec![0.0; n],
            bits: 0,
        })
    }

    /// Bound `out` (the torque wanted, per joint) to the last torque plus or minus the rate
    /// times `dt`; the joints it held back are [`SlewLimit::bits`].
    pub fn apply(&mut self, out: &mut [f64], dt: f64) {
        self.bits = 0;
        for (j, v) in out.iter_mut().enumerate() {
            let step = self.rate[j] * dt;
            let want = *v;
            *v = self.last[j] + (want - self.last[j]).clamp(-step, step);
            if (want - *v).abs() > 1e-12 {
                self.bits |= 1 << j;
            }
        }
    }

    /// The torque went out as `out` (after the limit, or zero when the motors are off).
    pub fn sent(&mut self, out: &[f64]) {
        self.last.copy_from_slice(out);
    }

    /// The joints held back at the last [`SlewLimit::apply`] (bit `j`).
    pub fn bits(&self) -> u32 {
        self.bits
    }

    pub fn clear_bits(&mut self) {
        self.bits = 0;
    }
}
