//! Rigid-body dynamics of a serial revolute chain, `M(q) q̈ + C(q, q̇) q̇ + h(q) = τ` with
//! `h = g(q) + J(q)ᵀ F_tip` (the paper's Eq. 2).
//!
//! One algorithm a file, as in Pinocchio: [`mod@rnea`] (the paper's Algorithm 1), [`mass`] (CRBA),
//! [`coriolis`] (Echeandia & Wensing 2021), [`forward`] (Cholesky solve of `M`), and [`terms`]
//! (`M`, `C` and `g` in one pass, for a controller tick), [`mod@regressor`] (`τ = Y π`, linear in
//! the inertial parameters, for identification). Each joint's friction and armature
//! ([`crate::model::JointDynamics`]) are part of `M` and of the inverse and forward dynamics. Every call writes into a [`Data`]
//! workspace made once per model, and allocates nothing.
//!
//! Matrices in `Data` are row-major `n × n` slices: `m[i * n + j]` is `M_ij`.

pub mod coriolis;
pub mod forward;
mod kinematics;
pub mod mass;
pub mod regressor;
pub mod rnea;
pub mod terms;
#[cfg(test)]
pub(crate) mod tests;

pub use coriolis::coriolis_matrix;
pub use forward::forward_dynamics;
pub use kinematics::tool_pose;
pub use mass::mass_matrix;
pub use regressor::regressor;
pub use rnea::{gravity, rnea};
pub use terms::controller_terms;

use crate::model::Model;
use crate::spatial::{Pose, V6};

/// The reusable workspace of the dynamics algorithms for one model (Pinocchio's `Data`).
#[derive(Clone, Debug)]
pub struct Data {
    n: usize,
    // Body-frame quantities (RNEA).
    pub(crate) rel: Vec<Pose>,
    pub(crate) twist: Vec<V6>,
    pub(crate) accel: Vec<V6>,
    // World-frame quantities (CRBA, Coriolis).
    pub(crate) world: Vec<Pose>,
    pub(crate) s: Vec<V6>,
    pub(crate) sdot: Vec<V6>,
    pub(crate) v: Vec<V6>,
    /// Joint torques from [`fn@rnea`] / [`gravity`].
    pub tau: Vec<f64>,
    /// Mass matrix, row-major.
    pub m: Vec<f64>,
    /// Coriolis matrix, row-major.
    pub c: Vec<f64>,
    /// Gravity torques from [`controller_terms`].
    pub g: Vec<f64>,
    /// Each joint's friction torque at `q̇`, from [`controller_terms`].
    pub friction: Vec<f64>,
    /// The regressor `Y`, row-major `n × 10n`, from [`fn@regressor`].
    pub y: Vec<f64>,
    /// Joint accelerations from [`forward_dynamics`].
    pub qdd: Vec<f64>,
    pub(crate) chol: Vec<f64>,
}

impl Data {
    pub fn new(model: &Model) -> Data {
        let n = model.dof();
        Data {
            n,
            rel: vec![Pose::IDENTITY; n + 1],
            twist: vec![[0.0; 6]; n],
            accel: vec![[0.0; 6]; n],
            world: vec![Pose::IDENTITY; n],
            s: vec![[0.0; 6]; n],
            sdot: vec![[0.0; 6]; n],
            v: vec![[0.0; 6]; n],
            tau: vec![0.0; n],
            m: vec![0.0; n * n],
            c: vec![0.0; n * n],
            g: vec![0.0; n],
            friction: vec![0.0; n],
            y: vec![0.0; n * 10 * n],
            qdd: vec![0.0; n],
            chol: vec![0.0; n * n],
        }
    }

    pub fn dof(&self) -> usize {
        self.n
    }
}

#[inline]
pub(crate) fn check_len(model: &Model, data: &Data, name: &str, v: &[f64]) {
    assert_eq!(
        data.n,
        model.dof(),
        "Data was made for a model with {} joints, this one has {}",
        data.n,
        model.dof()
    );
    assert_eq!(
        v.len(),
        model.dof(),
        "{name}: expected {} values, got {}",
        model.dof(),
        v.len()
    );
}
