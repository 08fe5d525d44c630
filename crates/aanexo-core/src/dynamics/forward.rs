//! Forward dynamics `q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − h(q))` by a Cholesky solve of the CRBA mass
//! matrix, with the bias from a base-frame RNEA at `q̈ = 0`, both in one pass that shares the
//! kinematics and the link inertias.

use super::coriolis::{composite_pass, Outputs};
use super::{check_len, Data};
use crate::model::{Model, MAX_DOF};
use crate::spatial::V6;

/// Joint accelerations for torques `tau` (and an optional end-effector wrench), into `data.qdd`.
pub fn forward_dynamics<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &[f64],
    qd: &[f64],
    tau: &[f64],
    f_tip: Option<&V6>,
) -> &'a [f64] {
    check_len(model, data, "q", q);
    check_len(model, data, "qd", qd);
    check_len(model, data, "tau", tau);
    let n = model.dof();
    let out = Outputs {
        bias: true,
        f_tip,
        ..Outputs::MASS
    };
    composite_pass(model, data, q, Some(qd), out);
    for i in 0..n {
        data.qdd[i] = tau[i] - data.tau[i];
    }
    cholesky_solve(n, &data.m, &mut data.chol, &mut data.qdd);
    &data.qdd
}

/// Solve `A x = b` in place for symmetric positive-definite `A` (row-major, `n × n`), using `l`
/// as scratch for the factor. Each diagonal's reciprocal is taken once (divisions are the slow
/// part of a small solve).
pub(crate) fn cholesky_solve(n: usize, a: &[f64], l: &mut [f64], b: &mut [f64]) {
    let mut inv = [0.0; MAX_DOF];
    for i in 0..n {
        for j in 0..=i {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                let d = s.sqrt();
                l[i * n + i] = d;
                inv[i] = 1.0 / d;
            } else {
                l[i * n + j] = s * inv[j];
            }
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s * inv[i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s * inv[i];
    }
}
