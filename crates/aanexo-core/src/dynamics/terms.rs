//! Everything a model-based controller needs at one tick, in one pass.

use super::coriolis::{composite_pass, Outputs};
use super::{check_len, Data};
use crate::model::Model;

/// `M(q)`, `C(q, q̇)` and `g(q)` together (into `data.m`, `data.c`, `data.g`), sharing the forward
/// kinematics and the composite inertias between them.
pub fn controller_terms<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &[f64],
    qd: &[f64],
) -> (&'a [f64], &'a [f64], &'a [f64]) {
    check_len(model, data, "q", q);
    check_len(model, data, "qd", qd);
    composite_pass(model, data, q, Some(qd), Outputs::TERMS);
    (&data.m, &data.c, &data.g)
}
