//! Classical fourth-order Runge–Kutta for `q̈ = f(t, q, q̇)`, the control held over the step.

use super::plant::Plant;

#[derive(Clone, Debug)]
pub struct Rk4 {
    k: [Vec<f64>; 8],
    q: Vec<f64>,
    qd: Vec<f64>,
}

impl Rk4 {
    pub fn new(n: usize) -> Rk4 {
        Rk4 {
            k: std::array::from_fn(|_| vec![0.0; n]),
            q: vec![0.0; n],
            qd: vec![0.0; n],
        }
    }

    /// Advance `(q, q̇)` from `t` by `h` under the motor torque `tau` and efforts `alpha` (one per human torque).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        plant: &mut Plant,
        t: f64,
        h: f64,
        q: &mut [f64],
        qd: &mut [f64],
        tau: &[f64],
        alpha: &[f64],
    ) {
        let n = q.len();
        let [k1q, k1v, k2q, k2v, k3q, k3v, k4q, k4v] = &mut self.k;
        // Stage 1.
        k1q.copy_from_slice(qd);
        k1v.copy_from_slice(plant.accel(t, q, qd, tau, alpha));
        // Stage 2.
        for i in 0..n {
            self.q[i] = q[i] + 0.5 * h * k1q[i];
            self.qd[i] = qd[i] + 0.5 * h * k1v[i];
        }
        k2q.copy_from_slice(&self.qd);
        k2v.copy_from_slice(plant.accel(t + 0.5 * h, &self.q, &self.qd, tau, alpha));
        // Stage 3.
        for i in 0..n {
            self.q[i] = q[i] + 0.5 * h * k2q[i];
            self.qd[i] = qd[i] + 0.5 * h * k2v[i];
        }
        k3q.copy_from_slice(&self.qd);
        k3v.copy_from_slice(plant.accel(t + 0.5 * h, &self.q, &self.qd, tau, alpha));
        // Stage 4.
        for i in 0..n {
            self.q[i] = q[i] + h * k3q[i];
            self.qd[i] = qd[i] + h * k3v[i];
        }
        k4q.copy_from_slice(&self.qd);
        k4v.copy_from_slice(plant.accel(t + h, &self.q, &self.qd, tau, alpha));
        for i in 0..n {
            q[i] += h / 6.0 * (k1q[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + k4q[i]);
            qd[i] += h / 6.0 * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i]);
        }
    }
}
