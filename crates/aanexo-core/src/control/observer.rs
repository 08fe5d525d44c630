//! The generalised-momentum observer of De Luca & Mattone (2003): the external joint torque —
//! the person's, and whatever else the model does not explain — from the torque applied and the
//! measured state, with no acceleration and no inverse of `M`.
//!
//! With `p = M(q) q̇` and `Ṁ = C + Cᵀ`, the dynamics `M q̈ + C q̇ + g + f(q̇) = τ + τ_ext` give
//! `ṗ = τ + Cᵀ q̇ − g − f + τ_ext`. The residual
//! ```text
//! r(t) = K_O [ p(t) − p(0) − ∫₀ᵗ (τ + Cᵀ q̇ − g − f + r) ds ]
//! ```
//! obeys `ṙ = K_O (τ_ext − r)`: each joint's `r` is `τ_ext` through a first-order low-pass of
//! bandwidth `K_O` (1/s). Discretely, at every tick: `τ` held over the interval (zero-order
//! hold, as the motors apply it), `Cᵀ q̇ − g − f` by the trapezoid, `r` implicit (stable at any
//! `K_O · dt`).

/// The observer's state for `n` joints; allocation free after [`MomentumObserver::new`].
#[derive(Clone, Debug)]
pub struct MomentumObserver {
    gain: Vec<f64>,
    p0: Vec<f64>,
    integral: Vec<f64>,
    beta: Vec<f64>,
    t: f64,
    started: bool,
    /// The estimate `r ≈ τ_ext`, N·m per joint.
    pub tau_ext: Vec<f64>,
}

impl MomentumObserver {
    /// `gain`: `K_O` per joint, 1/s, each finite and > 0.
    pub fn new(gain: Vec<f64>) -> Result<MomentumObserver, String> {
        if gain.iter().any(|k| !(k.is_finite() && *k > 0.0)) {
            return Err(format!("observer.gain: must be > 0 (1/s), got {gain:?}"));
        }
        let n = gain.len();
        Ok(MomentumObserver {
            gain,
            p0: vec![0.0; n],
            integral: vec![0.0; n],
            beta: vec![0.0; n],
            t: 0.0,
            started: false,
            tau_ext: vec![0.0; n],
        })
    }

    pub fn gain(&self) -> &[f64] {
        &self.gain
    }

    /// Start again at the next update (`r = 0` there).
    pub fn reset(&mut self) {
        self.started = false;
        self.tau_ext.fill(0.0);
    }

    /// One step at time `t` (s) with the measured `q̇`, the model's `M` and `C` (row-major) and
    /// `g`, `f` at the measured state, and `tau`, the torque applied since the previous step.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        t: f64,
        qd: &[f64],
        m: &[f64],
        c: &[f64],
        g: &[f64],
        friction: &[f64],
        tau: &[f64],
    ) -> &[f64] {
        let n = self.gain.len();
        let dt = t - self.t;
        self.t = t;
        for i in 0..n {
            let mut p = 0.0;
            let mut ctq = 0.0;
            for j in 0..n {
                p += m[i * n + j] * qd[j];
                ctq += c[j * n + i] * qd[j];
            }
            let beta = ctq - g[i] - friction[i];
            if !self.started || dt.is_nan() || dt <= 0.0 {
                // The first step, or a clock that did not advance: hold the estimate.
                if !self.started {
                    self.p0[i] = p;
                    self.integral[i] = 0.0;
                    self.tau_ext[i] = 0.0;
                }
                self.beta[i] = beta;
                continue;
            }
            let k = self.gain[i];
            let known = dt * (tau[i] + 0.5 * (beta + self.beta[i]));
            let r = k * (p - self.p0[i] - self.integral[i] - known) / (1.0 + k * dt);
            self.integral[i] += known + dt * r;
            self.tau_ext[i] = r;
            self.beta[i] = beta;
        }
        self.started = true;
        &self.tau_ext
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{controller_terms, Data};
    use crate::sim::integrate::Rk4;
    use crate::sim::plant::{Disturbance, Plant};
    use crate::{Model, PAPER_MODEL_TOML};

    /// The paper's arm under a PD law and known external torques: the observer follows them
    /// within the lag of its first-order filter (`ω / K_O` = 3 % here).
    #[test]
    fn it_follows_an_external_torque() {
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let n = model.dof();
        let dist = |joint, amplitude, period| Disturbance {
            joint,
            amplitude,
            period,
            phase: 0.3,
        };
        let disturbances = vec![dist(1, 0.3, 3.0), dist(2, 0.5, 5.0), dist(3, 1.0, 2.1)];
        let mut plant = Plant::new(model.clone(), disturbances.clone(), vec![]).unwrap();
        let mut data = Data::new(&model);
        let mut obs = MomentumObserver::new(vec![100.0; n]).unwrap();
        let (mut q, mut qd) = (vec![0.2, -0.1, 0.3, 0.8], vec![0.0; n]);
        let (dt, substeps) = (0.004, 4);
        let mut rk = Rk4::new(n);
        let (mut err2, mut ref2) = (0.0, 0.0);
        let mut tau = vec![0.0; n];
        for k in 0..2500 {
            let t = k as f64 * dt;
            let (m, c, g) = controller_terms(&model, &mut data, &q, &qd);
            let (m, c, g) = (m.to_vec(), c.to_vec(), g.to_vec());
            let fr = data.friction.clone();
            let r = obs.update(t, &qd, &m, &c, &g, &fr, &tau).to_vec();
            if t > 1.0 {
                let mut ext = [0.0; 4];
                for d in &disturbances {
                    ext[d.joint] += d.at(t);
                }
                for i in 0..n {
                    err2 += (r[i] - ext[i]).powi(2);
                    ref2 += ext[i].powi(2);
                }
            }
            for i in 0..n {
                tau[i] = g[i] - 20.0 * (q[i] - 0.5) - 4.0 * qd[i];
            }
            let h = dt / substeps as f64;
            for s in 0..substeps {
                rk.step(&mut plant, t + s as f64 * h, h, &mut q, &mut qd, &tau, &[]);
            }
        }
        let rel = (err2 / ref2).sqrt();
        assert!(rel < 0.05, "relative RMS error {rel}");
    }

    #[test]
    fn bad_gain_is_refused() {
        let e = MomentumObserver::new(vec![20.0, 0.0]).unwrap_err();
        assert!(e.contains("observer.gain"), "{e}");
    }
}
