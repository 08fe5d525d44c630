//! Recursive Newton–Euler in the twist/wrench form of Lynch & Park — the paper's Algorithm 1.
//!
//! Each link's twist `V_i`, acceleration `V̇_i` and wrench `F_i` are expressed in its own frame;
//! `A_i = (0, 0, ±1, 0, 0, 0)` is joint `i`'s screw axis there (the canonical model turns every
//! joint about its frame's `z`). `F_tip` is the wrench the robot applies to the environment, in
//! the end-effector frame, so `τ` includes `J(q)ᵀ F_tip`.

use super::{check_len, Data};
use crate::model::Model;
use crate::spatial::{ad, ad_t, V6};

/// RNEA's forward pass: each link's pose in its parent's (`data.rel`), twist and acceleration in
/// its own frame (`data.twist`, `data.accel`), gravity entering as the base's acceleration.
pub(crate) fn forward_pass(model: &Model, data: &mut Data, q: &[f64], qd: &[f64], qdd: &[f64]) {
    let n = model.dof();
    let g = model.gravity;
    // V̇_0 = (0, −g): gravity enters as an upward acceleration of the base.
    let mut v_prev: V6 = [0.0; 6];
    let mut a_prev: V6 = [0.0, 0.0, 0.0, -g[0], -g[1], -g[2]];
    for i in 0..n {
        let sign = model.joint_sign[i];
        let (s, c) = (sign * q[i]).sin_cos();
        let t = model.joint_origin[i].then_rot_z(s, c); // T_{i-1,i}
        data.rel[i] = t;
        let axis: V6 = [0.0, 0.0, sign, 0.0, 0.0, 0.0];
        let mut v = t.ad_inv_twist(&v_prev);
        v[2] += sign * qd[i];
        let mut a = t.ad_inv_twist(&a_prev);
        let va = ad(&v, &axis);
        for k in 0..6 {
            a[k] += va[k] * qd[i];
        }
        a[2] += sign * qdd[i];
        data.twist[i] = v;
        data.accel[i] = a;
        v_prev = v;
        a_prev = a;
    }
}

/// Inverse dynamics `τ = M q̈ + C q̇ + g + Jᵀ F_tip`, written to and returned from `data.tau`;
/// `M` includes each joint's armature and `τ` each joint's friction
/// ([`crate::model::JointDynamics`]).
pub fn rnea<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &[f64],
    qd: &[f64],
    qdd: &[f64],
    f_tip: Option<&V6>,
) -> &'a [f64] {
    check_len(model, data, "q", q);
    check_len(model, data, "qd", qd);
    check_len(model, data, "qdd", qdd);
    let n = model.dof();
    forward_pass(model, data, q, qd, qdd);
    let mut f_child: V6 = match f_tip {
        Some(f) => model.tool.wrench_to_parent(f),
        None => [0.0; 6],
    };
    for i in (0..n).rev() {
        let gi = &model.spatial_inertia[i];
        let (v, a) = (&data.twist[i], &data.accel[i]);
        let ga = gi.mul(a);
        let gv = gi.mul(v);
        let cor = ad_t(v, &gv);
        let mut f = [0.0; 6];
        for k in 0..6 {
            f[k] = ga[k] - cor[k] + f_child[k];
        }
        let jd = &model.joint_dynamics[i];
        data.tau[i] = model.joint_sign[i] * f[2] + jd.armature * qdd[i] + jd.friction(qd[i]);
        f_child = data.rel[i].wrench_to_parent(&f);
    }
    &data.tau
}

/// `h(q) = g(q) + J(q)ᵀ F_tip`: RNEA with `q̇ = q̈ = 0`, written to and returned from `data.tau`.
pub fn gravity<'a>(model: &Model, data: &'a mut Data, q: &[f64], f_tip: Option<&V6>) -> &'a [f64] {
    const ZERO: [f64; crate::model::MAX_DOF] = [0.0; crate::model::MAX_DOF];
    let zero = &ZERO[..model.dof()];
    rnea(model, data, q, zero, zero, f_tip)
}
