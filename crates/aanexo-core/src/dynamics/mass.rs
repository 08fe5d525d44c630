//! The joint-space mass matrix by the composite-rigid-body algorithm (CRBA).

use super::coriolis::{composite_pass, Outputs};
use super::{check_len, Data};
use crate::model::Model;

/// `M(q)`, symmetric positive-definite, row-major in `data.m`.
pub fn mass_matrix<'a>(model: &Model, data: &'a mut Data, q: &[f64]) -> &'a [f64] {
    check_len(model, data, "q", q);
    composite_pass(model, data, q, None, Outputs::MASS);
    &data.m
}
