//! The Coriolis matrix by the algorithm of Echeandia & Wensing (2021, J. Comput. Nonlinear Dyn.
//! 16, 091004; arXiv 2010.01033), Algorithm 1, for a serial chain in base-frame coordinates.
//!
//! With composite inertias `I^C_j = Σ_{k ⪰ j} I_k` and `B^C_j = Σ_{k ⪰ j} B(I_k, v_k)`, where
//! `B(I, v) = ½[(v×*) I − I (v×) + (I v)×̄*]` satisfies `B v = v ×* I v` and `B + Bᵀ = İ`,
//! the entries for `i ⪯ j` are
//! ```text
//! C_ij = S_iᵀ (I^C_j Ṡ_j + B^C_j S_j),    C_ji = Ṡ_iᵀ I^C_j S_j + S_iᵀ B^C_jᵀ S_j,
//! ```
//! which makes `Ṁ − 2C` skew-symmetric and `C q̇` the RNEA velocity terms. Since `(h)×̄*` is
//! linear in `h`, `B^C_j = ½[İ^C_j + (h^C_j)×̄*]` with `h^C_j = Σ_{k ⪰ j} I_k v_k`: only the
//! composite inertia and its rate are accumulated, both in the compact form of
//! [`crate::spatial::Inertia`]. The same backward pass yields `M` (CRBA:
//! `M_ij = S_iᵀ I^C_j S_j`, plus each joint's armature on the diagonal) and, optionally, `g_j = S_jᵀ I^C_j a_g` with `a_g = (0, −g)`.

use super::kinematics::world_pass;
use super::{check_len, Data};
use crate::model::Model;
use crate::spatial::{ad_t, dot6, Inertia, V6};

/// The Coriolis matrix `C(q, q̇)` (row-major in `data.c`); also fills `data.m` as a by-product.
pub fn coriolis_matrix<'a>(model: &Model, data: &'a mut Data, q: &[f64], qd: &[f64]) -> &'a [f64] {
    check_len(model, data, "q", q);
    check_len(model, data, "qd", qd);
    composite_pass(model, data, q, Some(qd), Outputs::CORIOLIS);
    &data.c
}

/// What [`composite_pass`] computes besides `M`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Outputs<'a> {
    /// `C(q, q̇)` into `data.c` (needs `q̇`).
    pub coriolis: bool,
    /// `g(q)` into `data.g`, and each joint's friction torque into `data.friction`.
    pub gravity: bool,
    /// The bias `C q̇ + g + Jᵀ F_tip` plus friction into `data.tau`, by a base-frame RNEA at `q̈ = 0`.
    pub bias: bool,
    pub f_tip: Option<&'a V6>,
}

impl Outputs<'_> {
    pub const MASS: Outputs<'static> = Outputs {
        coriolis: false,
        gravity: false,
        bias: false,
        f_tip: None,
    };
    pub const CORIOLIS: Outputs<'static> = Outputs {
        coriolis: true,
        ..Outputs::MASS
    };
    pub const TERMS: Outputs<'static> = Outputs {
        coriolis: true,
        gravity: true,
        ..Outputs::MASS
    };
}

/// The shared backward recursion: `M` always, and what `out` asks for. `C` and the bias need
/// `qd`; without it the bias is `g + Jᵀ F_tip`.
pub(crate) fn composite_pass(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    qd: Option<&[f64]>,
    out: Outputs,
) {
    let n = model.dof();
    world_pass(model, data, q, qd);
    let g = model.gravity;
    let a_g: V6 = [0.0, 0.0, 0.0, -g[0], -g[1], -g[2]];
    if out.bias {
        // Base-frame link accelerations at q̈ = 0: a_i = a_{i-1} + Ṡ_i q̇_i, a_0 = (0, −g).
        let mut a = a_g;
        for i in 0..n {
            if let Some(qd) = qd {
                for k in 0..6 {
                    a[k] += data.sdot[i][k] * qd[i];
                }
            }
            data.accel[i] = a;
        }
    }
    // The wrench the chain carries at each joint (bias), starting with the tip's.
    let mut force: V6 = match (out.bias, out.f_tip) {
        (true, Some(f)) => data.world[n - 1].compose(&model.tool).wrench_to_parent(f),
        _ => [0.0; 6],
    };
    let mut ic = Inertia::ZERO;
    let mut idc = Inertia::ZERO;
    let mut hc: V6 = [0.0; 6];
    for j in (0..n).rev() {
        let body = model.body[j].transformed(&data.world[j]);
        let inertia = body.about_origin();
        ic.add_assign(&inertia);
        let sj = data.s[j];
        let f2 = ic.mul(&sj);
        if out.bias {
            // f_j = I_j a_j + v_j ×* (I_j v_j), with v ×* h = −ad_vᵀ h.
            let fa = inertia.mul(&data.accel[j]);
            let cor = if qd.is_some() {
                ad_t(&data.v[j], &inertia.mul(&data.v[j]))
            } else {
                [0.0; 6]
            };
            for k in 0..6 {
                force[k] += fa[k] - cor[k];
            }
            let friction = qd.map_or(0.0, |qd| model.joint_dynamics[j].friction(qd[j]));
            data.tau[j] = dot6(&sj, &force) + friction;
        }
        if out.coriolis && qd.is_some() {
            let vj = data.v[j];
            idc.add_assign(&body.rate_about_origin(&vj));
            let h = inertia.mul(&vj);
            for k in 0..6 {
                hc[k] += h[k];
            }
            // B^C S = ½(İ^C S + S ×* h^C), B^Cᵀ S = ½(İ^C S − S ×* h^C); S ×* h = −ad_Sᵀ h.
            let ids = idc.mul(&sj);
            let sh = ad_t(&sj, &hc);
            let isd = ic.mul(&data.sdot[j]);
            let mut f1 = [0.0; 6];
            let mut f3 = [0.0; 6];
            for k in 0..6 {
                f1[k] = isd[k] + 0.5 * (ids[k] - sh[k]);
                f3[k] = 0.5 * (ids[k] + sh[k]);
            }
            for i in 0..=j {
                let si = &data.s[i];
                data.c[i * n + j] = dot6(si, &f1);
                if i < j {
                    data.c[j * n + i] = dot6(&data.sdot[i], &f2) + dot6(si, &f3);
                }
            }
        }
        for i in 0..j {
            let mij = dot6(&data.s[i], &f2);
            data.m[i * n + j] = mij;
            data.m[j * n + i] = mij;
        }
        data.m[j * n + j] = dot6(&sj, &f2) + model.joint_dynamics[j].armature;
        if out.gravity {
            data.g[j] = dot6(&sj, &ic.mul(&a_g));
            data.friction[j] = qd.map_or(0.0, |qd| model.joint_dynamics[j].friction(qd[j]));
        }
    }
}
