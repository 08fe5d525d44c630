//! The joint-torque regressor: the rigid-body inverse dynamics is linear in the inertial
//! parameters, `τ = Y(q, q̇, q̈) π` (Atkeson, An & Hollerbach 1986; Khalil & Dombre §14).
//!
//! Body `i`'s wrench in its own frame, `F_i = G_i V̇_i − ad_{V_i}ᵀ G_i V_i`, is linear in its
//! spatial inertia `G_i` about the frame's origin, and `G_i` is linear in
//! `π_i = [m, m·cx, m·cy, m·cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]` ([`crate::spatial::Inertia`] is
//! that very form). So the ten columns of `F_i` are the wrenches of the ten unit inertias, and
//! joint `j ≤ i` carries `F_i` back through the chain: `Y[j, 10 i + k] = s_j A_jᵀ X*_{j←i} F_i(e_k)`.
//! The block is upper triangular (`Y[j, block i] = 0` for `i < j`). Friction and armature are
//! separate columns ([`crate::model::JointDynamics::regressor`]).

use super::rnea::forward_pass;
use super::{check_len, Data};
use crate::model::Model;
use crate::spatial::{ad_t, Inertia, V6};

/// The ten unit inertias `G(e_k)`, in the order of [`Inertia::to_parameters`].
const UNIT: [Inertia; 10] = {
    let mut u = [Inertia::ZERO; 10];
    u[0].m = 1.0;
    u[1].h[0] = 1.0;
    u[2].h[1] = 1.0;
    u[3].h[2] = 1.0;
    u[4].i[0][0] = 1.0;
    u[5].i[0][1] = 1.0;
    u[5].i[1][0] = 1.0;
    u[6].i[1][1] = 1.0;
    u[7].i[0][2] = 1.0;
    u[7].i[2][0] = 1.0;
    u[8].i[1][2] = 1.0;
    u[8].i[2][1] = 1.0;
    u[9].i[2][2] = 1.0;
    u
};

/// `Y(q, q̇, q̈)`, row-major `n × 10n`, written to and returned from `data.y`:
/// `Y · model.dynamic_parameters()` is the rigid-body part of [`fn@super::rnea`] (no friction, no
/// armature, no tip wrench). Allocates nothing.
pub fn regressor<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
) -> &'a [f64] {
    check_len(model, data, "q", q);
    check_len(model, data, "qd", qd);
    check_len(model, data, "qdd", qdd);
    let n = model.dof();
    let cols = 10 * n;
    forward_pass(model, data, q, qd, qdd);
    data.y.fill(0.0);
    for i in 0..n {
        let (v, a) = (data.twist[i], data.accel[i]);
        for (k, unit) in UNIT.iter().enumerate() {
            let ga = unit.mul(&a);
            let cor = ad_t(&v, &unit.mul(&v));
            let mut f: V6 = [0.0; 6];
            for r in 0..6 {
                f[r] = ga[r] - cor[r];
            }
            let col = 10 * i + k;
            for j in (0..=i).rev() {
                data.y[j * cols + col] = model.joint_sign[j] * f[2];
                if j > 0 {
                    f = data.rel[j].wrench_to_parent(&f);
                }
            }
        }
    }
    &data.y
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::rnea;
    use crate::dynamics::tests::{seven_dof, seven_dof_with_friction, Rng};
    use crate::model::JointDynamics;
    use crate::PAPER_MODEL_TOML;

    /// `Y π + Y_joint π_joint` against RNEA on random states.
    fn check(model: &Model, seed: u64) {
        let n = model.dof();
        let (pi, pj) = (model.dynamic_parameters(), model.joint_parameters());
        let mut rng = Rng(seed);
        let mut data = Data::new(model);
        for _ in 0..50 {
            let (q, qd, qdd) = (rng.vec(n, 3.0), rng.vec(n, 2.0), rng.vec(n, 5.0));
            let y = regressor(model, &mut data, &q, &qd, &qdd).to_vec();
            let tau = rnea(model, &mut data, &q, &qd, &qdd, None).to_vec();
            for j in 0..n {
                let mut s: f64 = (0..10 * n).map(|c| y[j * 10 * n + c] * pi[c]).sum();
                let row = JointDynamics::regressor(qd[j], qdd[j]);
                s += (0..3).map(|k| row[k] * pj[3 * j + k]).sum::<f64>();
                assert!((s - tau[j]).abs() < 1e-10, "joint {j}: {s} vs {}", tau[j]);
                // Body i < j does not reach joint j.
                assert!(y[j * 10 * n..j * 10 * n + 10 * j].iter().all(|v| *v == 0.0));
            }
        }
    }

    #[test]
    fn regressor_times_parameters_is_rnea() {
        check(
            &Model::from_toml_str(PAPER_MODEL_TOML).unwrap(),
            0x2545F4914F6CDD1D,
        );
        check(&seven_dof(), 0x9E3779B97F4A7C15);
        check(&seven_dof_with_friction(), 0xBF58476D1CE4E5B9);
    }

    #[test]
    fn parameters_round_trip_through_a_model() {
        for model in [
            Model::from_toml_str(PAPER_MODEL_TOML).unwrap(),
            seven_dof_with_friction(),
        ] {
            let (pi, pj) = (model.dynamic_parameters(), model.joint_parameters());
            let back = model.with_parameters(&pi, Some(&pj)).unwrap();
            for (a, b) in back.dynamic_parameters().iter().zip(&pi) {
                assert!((a - b).abs() < 1e-12 * (1.0 + b.abs()), "{a} vs {b}");
            }
            assert_eq!(back.joint_parameters(), pj);
            // A heavier first link: its mass and first moment scale, the rest stays.
            let mut heavier = pi.clone();
            for v in &mut heavier[..10] {
                *v *= 2.0;
            }
            let m2 = model.with_parameters(&heavier, None).unwrap();
            assert!((m2.links[0].mass - 2.0 * model.links[0].mass).abs() < 1e-12);
            for k in 0..3 {
                assert!((m2.links[0].com[k] - model.links[0].com[k]).abs() < 1e-12);
            }
            let mut bad = pi.clone();
            bad[10] = -1.0;
            let e = model.with_parameters(&bad, None).unwrap_err().0;
            assert!(e.contains("links[1]") && e.contains("mass"), "{e}");
        }
    }
}
