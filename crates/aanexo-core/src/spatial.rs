//! Spatial vector algebra: 3-vectors, rotations, rigid transforms, twists and wrenches.
//!
//! Conventions follow Lynch & Park, *Modern Robotics* (the paper's ref. 31): a twist is
//! `V = (ω, v)` and a wrench is `F = (m, f)`, angular part first. A [`Pose`] `T_ab = (R, p)` maps
//! coordinates in frame `b` to frame `a`: `x_a = R x_b + p`. Everything here is `Copy` and lives on
//! the stack, so nothing allocates.

pub type V3 = [f64; 3];
pub type M3 = [[f64; 3]; 3];
pub type V6 = [f64; 6];
pub type M6 = [[f64; 6]; 6];

#[inline(always)]
pub fn add3(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline(always)]
pub fn sub3(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
pub fn scale3(s: f64, a: V3) -> V3 {
    [s * a[0], s * a[1], s * a[2]]
}

#[inline(always)]
pub fn dot3(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
pub fn mat_vec(m: &M3, v: V3) -> V3 {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// `mᵀ v`.
#[inline(always)]
pub fn mat_t_vec(m: &M3, v: V3) -> V3 {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

#[inline(always)]
pub fn mat_mul(a: &M3, b: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    r
}

#[inline(always)]
pub fn transpose(a: &M3) -> M3 {
    [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ]
}

/// `R I Rᵀ` for a symmetric `I`: a second-order tensor (an inertia) in the rotated frame.
#[inline(always)]
pub fn rotate_tensor(r: &M3, i: &M3) -> M3 {
    // (R I) Rᵀ, computing the upper triangle only: the result is symmetric when I is.
    let a = mat_mul(r, i);
    let mut out = [[0.0; 3]; 3];
    for row in 0..3 {
        for col in row..3 {
            let v = a[row][0] * r[col][0] + a[row][1] * r[col][1] + a[row][2] * r[col][2];
            out[row][col] = v;
            out[col][row] = v;
        }
    }
    out
}

/// `[a]`, the skew-symmetric matrix with `[a] b = a × b`.
#[inline(always)]
pub fn skew(a: V3) -> M3 {
    [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
}

pub const IDENTITY3: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Rotation about x by `t`.
pub fn rot_x(t: f64) -> M3 {
    let (s, c) = t.sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}

/// Rotation about y by `t`.
pub fn rot_y(t: f64) -> M3 {
    let (s, c) = t.sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

/// Rotation about z by `t`.
pub fn rot_z(t: f64) -> M3 {
    let (s, c) = t.sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

/// URDF's fixed-axis roll–pitch–yaw: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn rpy_to_matrix(rpy: V3) -> M3 {
    mat_mul(&rot_z(rpy[2]), &mat_mul(&rot_y(rpy[1]), &rot_x(rpy[0])))
}

/// The inverse of [`rpy_to_matrix`]; at the pitch singularity (|pitch| = π/2) roll is set to 0.
pub fn matrix_to_rpy(r: &M3) -> V3 {
    let pitch = (-r[2][0]).clamp(-1.0, 1.0).asin();
    if r[2][0].abs() < 1.0 - 1e-12 {
        let roll = r[2][1].atan2(r[2][2]);
        let yaw = r[1][0].atan2(r[0][0]);
        [roll, pitch, yaw]
    } else {
        // Gimbal lock: only yaw − roll (or yaw + roll) is defined; put it all in yaw.
        let yaw = (-r[0][1]).atan2(r[1][1]);
        [0.0, pitch, yaw]
    }
}

/// A rigid transform `T_ab = (R, p)`: `x_a = R x_b + p`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub r: M3,
    pub p: V3,
}

impl Default for Pose {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Pose {
    pub const IDENTITY: Pose = Pose {
        r: IDENTITY3,
        p: [0.0; 3],
    };

    pub fn new(r: M3, p: V3) -> Self {
        Pose { r, p }
    }

    pub fn from_xyz_rpy(xyz: V3, rpy: V3) -> Self {
        Pose {
            r: rpy_to_matrix(rpy),
            p: xyz,
        }
    }

    /// `self · other`.
    #[inline(always)]
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            r: mat_mul(&self.r, &other.r),
            p: add3(mat_vec(&self.r, other.p), self.p),
        }
    }

    /// `self · Rz(θ)` given `(sin θ, cos θ)`: only the first two columns change.
    #[inline(always)]
    pub fn then_rot_z(&self, s: f64, c: f64) -> Pose {
        let r = &self.r;
        let mut out = *r;
        for row in 0..3 {
            out[row][0] = r[row][0] * c + r[row][1] * s;
            out[row][1] = -r[row][0] * s + r[row][1] * c;
        }
        Pose { r: out, p: self.p }
    }

    #[inline(always)]
    pub fn inverse(&self) -> Pose {
        let rt = transpose(&self.r);
        Pose {
            r: rt,
            p: scale3(-1.0, mat_vec(&rt, self.p)),
        }
    }

    #[inline(always)]
    pub fn apply(&self, x: V3) -> V3 {
        add3(mat_vec(&self.r, x), self.p)
    }

    /// `[Ad_T] V`: a twist in frame `b` expressed in frame `a`.
    #[inline(always)]
    pub fn ad_twist(&self, v: &V6) -> V6 {
        let w = mat_vec(&self.r, [v[0], v[1], v[2]]);
        let lin = add3(cross(self.p, w), mat_vec(&self.r, [v[3], v[4], v[5]]));
        [w[0], w[1], w[2], lin[0], lin[1], lin[2]]
    }

    /// `[Ad_{T⁻¹}] V`: a twist in frame `a` expressed in frame `b`.
    #[inline(always)]
    pub fn ad_inv_twist(&self, v: &V6) -> V6 {
        let w = [v[0], v[1], v[2]];
        let lin = sub3([v[3], v[4], v[5]], cross(self.p, w));
        let w = mat_t_vec(&self.r, w);
        let lin = mat_t_vec(&self.r, lin);
        [w[0], w[1], w[2], lin[0], lin[1], lin[2]]
    }

    /// A wrench in frame `b` expressed in frame `a` (`[Ad_{T⁻¹}]ᵀ F`): `m_a = R m + p × R f`.
    #[inline(always)]
    pub fn wrench_to_parent(&self, f: &V6) -> V6 {
        let fl = mat_vec(&self.r, [f[3], f[4], f[5]]);
        let m = add3(mat_vec(&self.r, [f[0], f[1], f[2]]), cross(self.p, fl));
        [m[0], m[1], m[2], fl[0], fl[1], fl[2]]
    }
}

/// `ad_V W`, the Lie bracket of twists: `(ω × ω₂, v × ω₂ + ω × v₂)` — Featherstone's `V ×`.
#[inline(always)]
pub fn ad(v: &V6, w: &V6) -> V6 {
    let (om, lin) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
    let (om2, lin2) = ([w[0], w[1], w[2]], [w[3], w[4], w[5]]);
    let a = cross(om, om2);
    let b = add3(cross(lin, om2), cross(om, lin2));
    [a[0], a[1], a[2], b[0], b[1], b[2]]
}

/// `ad_Vᵀ F = (−ω × m − v × f, −ω × f)`; note `−ad_Vᵀ` is Featherstone's `V ×*`.
#[inline(always)]
pub fn ad_t(v: &V6, f: &V6) -> V6 {
    let (om, lin) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
    let (m, fl) = ([f[0], f[1], f[2]], [f[3], f[4], f[5]]);
    let a = add3(cross(om, m), cross(lin, fl));
    let b = cross(om, fl);
    [-a[0], -a[1], -a[2], -b[0], -b[1], -b[2]]
}

#[inline(always)]
pub fn dot6(a: &V6, b: &V6) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]
}

#[inline(always)]
pub fn mul6(m: &M6, v: &V6) -> V6 {
    let mut r = [0.0; 6];
    for (ri, row) in r.iter_mut().zip(m.iter()) {
        *ri = dot6(row, v);
    }
    r
}

/// A rigid body's inertia in compact form: mass, centre of mass `c` and the rotational inertia
/// `I_c` about the centre of mass, both in the frame the body is expressed in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyInertia {
    pub mass: f64,
    pub com: V3,
    pub inertia_com: M3,
}

impl BodyInertia {
    /// The same body expressed in frame `a`, given `T_ab` with the body stated in `b`.
    #[inline(always)]
    pub fn transformed(&self, t: &Pose) -> BodyInertia {
        BodyInertia {
            mass: self.mass,
            com: t.apply(self.com),
            inertia_com: rotate_tensor(&t.r, &self.inertia_com),
        }
    }

    /// The body of a spatial inertia about a frame's origin (mass > 0): `c = h/m`,
    /// `I_c = Ī + m[c]²`. The inverse of [`BodyInertia::about_origin`].
    pub fn from_inertia(g: &Inertia) -> BodyInertia {
        let com = scale3(1.0 / g.m, g.h);
        let pa = parallel_axis(g.m, com);
        let mut inertia_com = g.i;
        for k in 0..3 {
            for l in 0..3 {
                inertia_com[k][l] -= pa[k][l];
            }
        }
        BodyInertia {
            mass: g.m,
            com,
            inertia_com,
        }
    }

    /// The spatial inertia about the frame origin, `G = [[I_c − m[c]², m[c]], [m[c]ᵀ, m·1]]`, so
    /// that `(L, p) = G (ω, v)`. With `c = 0` it is the paper's `diag(I_b, m·1)`.
    #[inline(always)]
    pub fn about_origin(&self) -> Inertia {
        let pa = parallel_axis(self.mass, self.com);
        let mut i = self.inertia_com;
        for k in 0..3 {
            for l in 0..3 {
                i[k][l] += pa[k][l];
            }
        }
        Inertia {
            m: self.mass,
            h: scale3(self.mass, self.com),
            i,
        }
    }

    /// The time derivative of [`BodyInertia::about_origin`] when the body moves with twist `t`
    /// (in the same frame, whose origin is fixed): mass 0, `ḣ = m ċ` with `ċ = v + ω × c`, and
    /// `d/dt Ī = [ω] I_c − I_c [ω] + m (2 (c·ċ) 1 − ċ cᵀ − c ċᵀ)`. As a matrix this is
    /// `İ = (V ×*) G − G (V ×)`.
    #[inline(always)]
    pub fn rate_about_origin(&self, t: &V6) -> Inertia {
        let (w, v) = ([t[0], t[1], t[2]], [t[3], t[4], t[5]]);
        let m = self.mass;
        let c = self.com;
        let cdot = add3(v, cross(w, c));
        // W = [ω] I_c column by column; [ω] I_c − I_c [ω] = W + Wᵀ as I_c is symmetric.
        let ic = &self.inertia_com;
        let mut wm = [[0.0; 3]; 3];
        for col in 0..3 {
            let x = cross(w, [ic[0][col], ic[1][col], ic[2][col]]);
            for row in 0..3 {
                wm[row][col] = x[row];
            }
        }
        let ccd = dot3(c, cdot);
        let mut i = [[0.0; 3]; 3];
        for k in 0..3 {
            for l in 0..3 {
                i[k][l] = wm[k][l] + wm[l][k] - m * (cdot[k] * c[l] + c[k] * cdot[l]);
            }
            i[k][k] += 2.0 * m * ccd;
        }
        Inertia {
            m: 0.0,
            h: scale3(m, cdot),
            i,
        }
    }

    /// The sum of two bodies expressed in the same frame (parallel-axis theorem).
    pub fn combine(&self, other: &BodyInertia) -> BodyInertia {
        let m = self.mass + other.mass;
        if m <= 0.0 {
            return BodyInertia {
                mass: 0.0,
                com: [0.0; 3],
                inertia_com: [[0.0; 3]; 3],
            };
        }
        let com = scale3(
            1.0 / m,
            add3(scale3(self.mass, self.com), scale3(other.mass, other.com)),
        );
        let shift = |b: &BodyInertia| -> M3 {
            let d = sub3(b.com, com);
            let s = skew(d);
            let s2 = mat_mul(&s, &s);
            let mut r = b.inertia_com;
            for i in 0..3 {
                for j in 0..3 {
                    r[i][j] -= b.mass * s2[i][j];
                }
            }
            r
        };
        let (a, b) = (shift(self), shift(other));
        let mut ic = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                ic[i][j] = a[i][j] + b[i][j];
            }
        }
        BodyInertia {
            mass: m,
            com,
            inertia_com: ic,
        }
    }
}

/// A spatial inertia about a frame's origin in compact form: mass `m`, first moment `h = m c`
/// and the rotational inertia about the origin `Ī = I_c − m[c]²`. As a 6×6 matrix it is
/// `[[Ī, [h]], [[h]ᵀ, m·1]]`; sums of inertias (composite bodies) and their time derivatives stay
/// in this form, and products with twists cost a third of the dense 6×6 product.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    pub m: f64,
    pub h: V3,
    pub i: M3,
}

impl Inertia {
    pub const ZERO: Inertia = Inertia {
        m: 0.0,
        h: [0.0; 3],
        i: [[0.0; 3]; 3],
    };

    #[inline(always)]
    pub fn add_assign(&mut self, o: &Inertia) {
        self.m += o.m;
        for k in 0..3 {
            self.h[k] += o.h[k];
            for l in 0..3 {
                self.i[k][l] += o.i[k][l];
            }
        }
    }

    /// `G V = (Ī ω + h × v, m v − h × ω)`: the momentum of a twist, or the force of an acceleration.
    #[inline(always)]
    pub fn mul(&self, t: &V6) -> V6 {
        let (w, v) = ([t[0], t[1], t[2]], [t[3], t[4], t[5]]);
        let a = add3(mat_vec(&self.i, w), cross(self.h, v));
        let hw = cross(self.h, w);
        [
            a[0],
            a[1],
            a[2],
            self.m * v[0] - hw[0],
            self.m * v[1] - hw[1],
            self.m * v[2] - hw[2],
        ]
    }

    /// `[m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]` (Pinocchio's dynamic parameters).
    #[inline(always)]
    pub fn to_parameters(&self) -> [f64; 10] {
        let (h, i) = (self.h, &self.i);
        [
            self.m, h[0], h[1], h[2], i[0][0], i[0][1], i[1][1], i[0][2], i[1][2], i[2][2],
        ]
    }

    /// The inverse of [`Inertia::to_parameters`].
    #[inline(always)]
    pub fn from_parameters(p: &[f64; 10]) -> Inertia {
        Inertia {
            m: p[0],
            h: [p[1], p[2], p[3]],
            i: [[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]],
        }
    }

    /// The dense 6×6 matrix (for tests and exports).
    pub fn to_matrix(&self) -> M6 {
        let sh = skew(self.h);
        let mut g = [[0.0; 6]; 6];
        for r in 0..3 {
            for c in 0..3 {
                g[r][c] = self.i[r][c];
                g[r][c + 3] = sh[r][c];
                g[r + 3][c] = sh[c][r];
            }
            g[r + 3][r + 3] = self.m;
        }
        g
    }
}

/// `m ((c·c) 1 − c cᵀ)`, i.e. `−m [c]²`: the parallel-axis term.
#[inline(always)]
fn parallel_axis(m: f64, c: V3) -> M3 {
    let cc = dot3(c, c);
    let mut r = [[0.0; 3]; 3];
    for k in 0..3 {
        for l in 0..3 {
            r[k][l] = -m * c[k] * c[l];
        }
        r[k][k] += m * cc;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn inertia_rate_matches_dense_formula() {
        // İ = (V×*) G − G (V×), with (V×*) = −(V×)ᵀ, against the compact derivative.
        let b = BodyInertia {
            mass: 1.7,
            com: [0.1, -0.2, 0.3],
            inertia_com: [
                [0.05, 0.002, -0.01],
                [0.002, 0.04, 0.003],
                [-0.01, 0.003, 0.03],
            ],
        };
        let t = [0.3, -0.7, 0.5, 0.2, 0.4, -0.9];
        let g = b.about_origin().to_matrix();
        let mut crm = [[0.0; 6]; 6];
        for j in 0..6 {
            let mut e = [0.0; 6];
            e[j] = 1.0;
            let col = ad(&t, &e);
            for i in 0..6 {
                crm[i][j] = col[i];
            }
        }
        let rate = b.rate_about_origin(&t).to_matrix();
        for i in 0..6 {
            for j in 0..6 {
                let mut dense = 0.0;
                for k in 0..6 {
                    dense += -crm[k][i] * g[k][j] - g[i][k] * crm[k][j];
                }
                assert!(
                    (dense - rate[i][j]).abs() < 1e-14,
                    "({i},{j}) {dense} vs {}",
                    rate[i][j]
                );
            }
        }
    }

    #[test]
    fn rpy_round_trip() {
        for &rpy in &[[0.1, -0.4, 2.0], [-2.5, 1.2, -0.3], [0.0, 0.0, 0.0]] {
            let r = rpy_to_matrix(rpy);
            let back = matrix_to_rpy(&r);
            assert!(close(&back, &rpy, 1e-12), "{back:?} vs {rpy:?}");
        }
        // At the singularity the matrix, not the angles, must round-trip.
        let r = rpy_to_matrix([0.3, std::f64::consts::FRAC_PI_2, 0.2]);
        let r2 = rpy_to_matrix(matrix_to_rpy(&r));
        for i in 0..3 {
            assert!(close(&r[i], &r2[i], 1e-9));
        }
    }

    #[test]
    fn pose_inverse_and_adjoint() {
        let t = Pose::from_xyz_rpy([0.3, -0.2, 0.5], [0.4, -1.1, 0.7]);
        let id = t.compose(&t.inverse());
        for i in 0..3 {
            assert!(close(&id.r[i], &IDENTITY3[i], 1e-14));
        }
        assert!(close(&id.p, &[0.0; 3], 1e-14));
        let v = [0.1, 0.2, -0.3, 0.4, -0.5, 0.6];
        assert!(close(&t.ad_inv_twist(&t.ad_twist(&v)), &v, 1e-14));
        // Power is frame-independent: F_a · V_a = F_b · V_b.
        let f = [1.0, -2.0, 0.5, 0.3, 0.7, -1.1];
        let p_a = dot6(&t.wrench_to_parent(&f), &t.ad_twist(&v));
        assert!((p_a - dot6(&f, &v)).abs() < 1e-14);
    }

    #[test]
    fn ad_transpose_is_adjoint_of_ad() {
        let v = [0.3, -0.1, 0.8, 1.0, 0.2, -0.4];
        let w = [-0.5, 0.9, 0.1, 0.3, -0.7, 0.2];
        let f = [0.2, 0.4, -0.6, 1.5, -0.3, 0.8];
        assert!((dot6(&f, &ad(&v, &w)) - dot6(&ad_t(&v, &f), &w)).abs() < 1e-14);
    }

    #[test]
    fn spatial_inertia_of_offset_point_mass() {
        let b = BodyInertia {
            mass: 2.0,
            com: [0.0, 0.0, 0.5],
            inertia_com: [[0.0; 3]; 3],
        };
        let g = b.about_origin();
        // Rotation about x through the origin: I_xx = m d² = 0.5; momentum p = m ω × c.
        assert!((g.i[0][0] - 0.5).abs() < 1e-15);
        let mom = g.mul(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!(close(
            &mom,
            &mul6(&g.to_matrix(), &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
            1e-15
        ));
        assert!(close(&mom[3..], &[0.0, -1.0, 0.0], 1e-15));
        let both = b.combine(&b);
        assert!((both.mass - 4.0).abs() < 1e-15 && close(&both.com, &[0.0, 0.0, 0.5], 1e-15));
    }
}
