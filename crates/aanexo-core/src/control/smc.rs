//! The sliding-mode law of the paper's Section 3 (SPEC §3).
//!
//! With `e = q − q_d`, `Φ = ė + Λe`, `q̇_r = q̇_d − Λe`, `q̈_r = q̈_d − Λė`:
//! ```text
//! τ = M̂ q̈_r + Ĉ q̇_r + ĥ − K sat(Φ / θ)                       (Eq. 12)
//! K_i = ρ (|M̂ q̈_r|_i + |Ĉ q̇_r|_i + |ĥ|_i) + d_i + η_i          (Eq. 11)
//! ```
//! where the hats are the controller's model (`ĥ = ĝ` plus the joints' friction at the desired
//! `q̇_d`, if the model has any; `M̂` includes the armature), `ρ` the relative model uncertainty, `d` the
//! disturbance bound and `η` the reaching margin. `Λ` is diagonal and given at every call, so an
//! outer layer (the assist-as-needed fuzzy system) can set its entries.

use crate::dynamics::{controller_terms, Data};
use crate::model::Model;

/// The law's constants (the paper: `Λ = 15·I`, `η = 4`, `θ = 0.5`, `ρ = 0.2`, `d₄ = 0.5 N·m`).
#[derive(Clone, Debug, PartialEq)]
pub struct SmcParams {
    pub eta: Vec<f64>,
    /// Boundary-layer width θ of `sat(Φ/θ)`, per joint.
    pub theta: Vec<f64>,
    pub rho: f64,
    pub disturbance_bound: Vec<f64>,
}

impl SmcParams {
    /// The paper's values (Section 5.1, SPEC §3) for its 4-joint exoskeleton: η = 4, θ = 0.5,
    /// ρ = 0.2, a 0.5 N·m disturbance bound on the elbow. (Scenario files carry them as data;
    /// this is for Rust callers, tests and benchmarks.)
    pub fn paper() -> SmcParams {
        SmcParams {
            eta: vec![4.0; 4],
            theta: vec![0.5; 4],
            rho: 0.2,
            disturbance_bound: vec![0.0, 0.0, 0.0, 0.5],
        }
    }

    pub fn validate(&self, n: usize) -> Result<(), String> {
        if self.theta.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
            return Err(format!(
                "controller.theta: must be > 0, got {:?}",
                self.theta
            ));
        }
        for (name, v) in [
            ("eta", &self.eta),
            ("theta", &self.theta),
            ("disturbance_bound", &self.disturbance_bound),
        ] {
            if v.len() != n {
                return Err(format!(
                    "controller.{name}: expected {n} values, got {}",
                    v.len()
                ));
            }
            if v.iter().any(|x| !x.is_finite() || *x < 0.0) {
                return Err(format!(
                    "controller.{name}: must be finite and >= 0, got {v:?}"
                ));
            }
        }
        if !(self.rho.is_finite() && self.rho >= 0.0) {
            return Err(format!("controller.rho: must be >= 0, got {}", self.rho));
        }
        Ok(())
    }
}

/// The controller: its own model of the robot, the constants, and its workspace.
#[derive(Clone, Debug)]
pub struct SlidingMode {
    model: Model,
    data: Data,
    params: SmcParams,
    qr_d: Vec<f64>,
    qr_dd: Vec<f64>,
    /// The last command, before any torque limit.
    pub tau: Vec<f64>,
    /// The last gain `K`.
    pub gain: Vec<f64>,
    /// The last sliding surface `Φ`.
    pub surface: Vec<f64>,
    /// The model's gravity torque `g(q)` at the last command's pose.
    pub gravity: Vec<f64>,
}

impl SlidingMode {
    pub fn new(model: Model, params: SmcParams) -> Result<SlidingMode, String> {
        let n = model.dof();
        params.validate(n)?;
        let data = Data::new(&model);
        Ok(SlidingMode {
            model,
            data,
            params,
            qr_d: vec![0.0; n],
            qr_dd: vec![0.0; n],
            tau: vec![0.0; n],
            gain: vec![0.0; n],
            surface: vec![0.0; n],
            gravity: vec![0.0; n],
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn params(&self) -> &SmcParams {
        &self.params
    }

    /// `M̂`, `Ĉ` (row-major) and the friction torque at the measured `q̇`, from the last
    /// [`SlidingMode::torque`] call: what the momentum observer needs, computed once a tick.
    pub fn terms(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.data.m, &self.data.c, &self.data.friction)
    }

    /// The command `τ` (Eq. 12) for the measured `q, q̇`, the desired `q_d, q̇_d, q̈_d` and the
    /// diagonal of `Λ`.
    #[allow(clippy::too_many_arguments)]
    pub fn torque(
        &mut self,
        q: &[f64],
        qd: &[f64],
        q_des: &[f64],
        qd_des: &[f64],
        qdd_des: &[f64],
        lambda: &[f64],
    ) -> &[f64] {
        let n = self.model.dof();
        for i in 0..n {
            let e = q[i] - q_des[i];
            let ed = qd[i] - qd_des[i];
            self.surface[i] = ed + lambda[i] * e;
            self.qr_d[i] = qd_des[i] - lambda[i] * e;
            self.qr_dd[i] = qdd_des[i] - lambda[i] * ed;
        }
        let (m, c, g) = controller_terms(&self.model, &mut self.data, q, qd);
        self.gravity.copy_from_slice(g);
        let p = &self.params;
        for i in 0..n {
            let (mut a, mut b) = (0.0, 0.0);
            for j in 0..n {
                a += m[i * n + j] * self.qr_dd[j];
                b += c[i * n + j] * self.qr_d[j];
            }
            // ĥ = g + the joint's friction at the desired velocity (zero without friction): a
            // feed-forward, so the Coulomb term does not switch with the error's noise.
            let h = g[i] + self.model.joint_dynamics(i).friction(qd_des[i]);
            let k = p.rho * (a.abs() + b.abs() + h.abs()) + p.disturbance_bound[i] + p.eta[i];
            let sat = (self.surface[i] / p.theta[i]).clamp(-1.0, 1.0);
            self.gain[i] = k;
            self.tau[i] = a + b + h - k * sat;
        }
        &self.tau
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PAPER_MODEL_TOML;

    fn smc() -> SlidingMode {
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        SlidingMode::new(model, SmcParams::paper()).unwrap()
    }

    #[test]
    fn on_the_trajectory_it_is_the_model_torque() {
        let mut s = smc();
        let q = [0.1, -0.2, 0.3, 1.0];
        let qd = [0.2, 0.1, -0.3, 0.24];
        let qdd = [0.0, 0.5, 0.0, -1.0];
        let tau = s.torque(&q, &qd, &q, &qd, &qdd, &[15.0; 4]).to_vec();
        let model = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let mut d = Data::new(&model);
        let want = crate::dynamics::rnea(&model, &mut d, &q, &qd, &qdd, None).to_vec();
        for i in 0..4 {
            assert!((tau[i] - want[i]).abs() < 1e-12, "{tau:?} vs {want:?}");
        }
        assert!(s.surface.iter().all(|p| *p == 0.0));
    }

    #[test]
    fn the_switching_term_opposes_the_surface_and_saturates() {
        let mut s = smc();
        let (q_d, z) = ([0.0, 0.0, 0.0, 1.0], [0.0; 4]);
        // Joint 4 ahead of its target by 0.1 rad: Φ₄ = 1.5 > θ, the full gain pulls it back.
        let q = [0.0, 0.0, 0.0, 1.1];
        let tau = s.torque(&q, &z, &q_d, &z, &z, &[15.0; 4]).to_vec();
        let model = s.model().clone();
        let mut d = Data::new(&model);
        let lam = 15.0;
        let qr_d = [0.0, 0.0, 0.0, -lam * 0.1];
        let (m, c, g) = controller_terms(&model, &mut d, &q, &z);
        let mut b = [0.0; 4];
        for i in 0..4 {
            for j in 0..4 {
                b[i] += c[i * 4 + j] * qr_d[j];
            }
        }
        let _ = m;
        let k4 = 0.2 * (b[3].abs() + g[3].abs()) + 0.5 + 4.0;
        assert!((s.gain[3] - k4).abs() < 1e-12);
        assert!(
            (tau[3] - (b[3] + g[3] - k4)).abs() < 1e-12,
            "full saturation"
        );
        // Inside the boundary layer the term is proportional: half the layer, half the gain.
        let q = [0.0, 0.0, 0.0, 1.0 + 0.25 / lam];
        s.torque(&q, &z, &q_d, &z, &z, &[15.0; 4]);
        assert!((s.surface[3] - 0.25).abs() < 1e-12);
        assert!(SlidingMode::new(
            model.clone(),
            SmcParams {
                eta: vec![4.0; 3],
                ..s.params().clone()
            }
        )
        .is_err());
    }
}
