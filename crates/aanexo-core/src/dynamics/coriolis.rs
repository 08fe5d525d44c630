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
//! linear in `h`, `B^C_j = ½[İ^C_j + (h^C_j)×̄*]` with `h^C_j = Σ_{k ⪰ j} I_k v_k`, so only the
//! symmetric `İ^C` is kept as a matrix. The same backward pass yields `M` (CRBA:
//! `M_ij = S_iᵀ I^C_j S_j`) and, optionally, `g_j = S_jᵀ I^C_j a_g` with `a_g = (0, −g)`.

use super::kinematics::world_pass;
use super::{check_len, Data};
use crate::model::Model;
use crate::spatial::{ad_t, add6_assign, cross, dot6, mul6, M6, V6};

/// The Coriolis matrix `C(q, q̇)` (row-major in `data.c`); also fills `data.m` as a by-product.
pub fn coriolis_matrix<'a>(model: &Model, data: &'a mut Data, q: &[f64], qd: &[f64]) -> &'a [f64] {
    check_len(model, data, "q", q);
    check_len(model, data, "qd", qd);
    composite_pass(model, data, q, Some(qd), false);
    &data.c
}

/// `İ = (v×*) I − I (v×)` for a spatial inertia `I` about the base origin moving with twist `v`.
#[inline(always)]
fn inertia_rate(i6: &M6, v: &V6) -> M6 {
    // X = I (v×), with (v×) = [[ [ω], 0 ], [ [v], [ω] ]]; then İ = −(X + Xᵀ) as (v×*) = −(v×)ᵀ.
    let (w, l) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
    let mut x = [[0.0; 6]; 6];
    for r in 0..6 {
        let row = &i6[r];
        let (a, b) = ([row[0], row[1], row[2]], [row[3], row[4], row[5]]);
        // Row r of X, with row r of I = (a, b): [ aᵀ[ω] + bᵀ[v], bᵀ[ω] ], and uᵀ[s] = (u × s)ᵀ.
        let aw = cross(a, w);
        let bv = cross(b, l);
        let bw = cross(b, w);
        x[r] = [
            aw[0] + bv[0],
            aw[1] + bv[1],
            aw[2] + bv[2],
            bw[0],
            bw[1],
            bw[2],
        ];
    }
    let mut out = [[0.0; 6]; 6];
    for r in 0..6 {
        for c in 0..6 {
            out[r][c] = -(x[r][c] + x[c][r]);
        }
    }
    out
}

/// The shared backward recursion: `M` always, `C` if `qd` is given, `g` if `with_gravity`.
pub(crate) fn composite_pass(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    qd: Option<&[f64]>,
    with_gravity: bool,
) {
    let n = model.dof();
    world_pass(model, data, q, qd);
    let g = model.gravity;
    let a_g: V6 = [0.0, 0.0, 0.0, -g[0], -g[1], -g[2]];
    let mut ic: M6 = [[0.0; 6]; 6];
    let mut idc: M6 = [[0.0; 6]; 6];
    let mut hc: V6 = [0.0; 6];
    for j in (0..n).rev() {
        let body = model.body[j].transformed(&data.world[j]).spatial();
        add6_assign(&mut ic, &body);
        let sj = data.s[j];
        let f2 = mul6(&ic, &sj);
        if let Some(_qd) = qd {
            let vj = data.v[j];
            add6_assign(&mut idc, &inertia_rate(&body, &vj));
            let h = mul6(&body, &vj);
            for k in 0..6 {
                hc[k] += h[k];
            }
            // B^C S = ½(İ^C S + S ×* h^C), B^Cᵀ S = ½(İ^C S − S ×* h^C); S ×* h = −ad_Sᵀ h.
            let ids = mul6(&idc, &sj);
            let sh = ad_t(&sj, &hc);
            let isd = mul6(&ic, &data.sdot[j]);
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
        for i in 0..=j {
            let mij = dot6(&data.s[i], &f2);
            data.m[i * n + j] = mij;
            data.m[j * n + i] = mij;
        }
        if with_gravity {
            data.g[j] = dot6(&sj, &mul6(&ic, &a_g));
        }
    }
}
