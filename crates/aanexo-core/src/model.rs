//! The robot model: a constant description of a serial chain of revolute joints.
//!
//! A model is data. It is read from TOML (DH rows or URDF-style joint origins) or from URDF, and
//! written back to both. What the user stated is kept as stated ([`Link`]); what the algorithms
//! need is compiled once into a canonical chain in which every joint turns about the `z` axis of
//! its own frame and each link's inertia is expressed in that frame (URDF's link frame).
//!
//! # TOML format
//! ```toml
//! [model]
//! name = "paper"
//! convention = "dh"              # or "urdf"
//! gravity = [0.0, 0.0, -9.81]    # optional, this is the default
//!
//! [[links]]
//! name = "link1"
//! joint = "joint1"
//! dh = { a = 0.0, alpha = 1.5707963267948966, d = -0.275, theta_offset = 1.5707963267948966, sign = -1 }
//! mass = 1.398
//! com = [0.0, 0.0, 0.0]          # in DH frame i ("dh") or the link frame ("urdf")
//! inertia = { ixx = 0.076, iyy = 0.165, izz = 0.089, ixy = 0.0002, ixz = -0.078, iyz = 0.0000882 }
//! limits = { lower = -3.14, upper = 3.14, velocity = 6.0, effort = 9.0 }
//! ```
//! With `convention = "dh"`, joint `i` follows standard DH, `T_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)`
//! with `θ_i = theta_offset + sign·q_i`, and the end-effector frame is DH frame `n`. With
//! `convention = "urdf"`, each link has `origin = { xyz, rpy }` (the joint frame in the parent
//! link's frame) and `axis = [x, y, z]`, and `[model] tool = { xyz, rpy }` places the end effector
//! in the last link's frame. The inertia is always about the centre of mass.

use crate::spatial::{
    dot3, matrix_to_rpy, rot_x, rot_z, BodyInertia, Inertia, Pose, IDENTITY3, M3, V3,
};
use std::fmt;

/// A model that cannot be built: the message names the link and field.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelError(pub String);

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ModelError {}

pub(crate) fn err<T>(msg: impl Into<String>) -> Result<T, ModelError> {
    Err(ModelError(msg.into()))
}

/// Joint limits: position (rad), velocity (rad/s), torque (N·m). The controller's output is
/// clipped to `±effort`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub lower: f64,
    pub upper: f64,
    pub velocity: f64,
    pub effort: f64,
}

/// The joint's own dynamics besides the rigid bodies: viscous friction `fv·q̇` (N·m·s/rad),
/// Coulomb friction `fc·tanh(q̇/ε)` (N·m, smoothed over [`COULOMB_EPSILON`]) and the armature
/// `Ia·q̈` (kg·m², the rotor's inertia seen through the gear, added to `M`'s diagonal).
/// All zero by default (the paper's model); all non-negative.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointDynamics {
    pub viscous: f64,
    pub coulomb: f64,
    pub armature: f64,
}

/// The velocity (rad/s) over which Coulomb friction turns from `−fc` to `+fc` (`tanh(q̇/ε)`).
pub const COULOMB_EPSILON: f64 = 0.01;

impl JointDynamics {
    /// The friction torque at joint velocity `qd`: `fv·q̇ + fc·tanh(q̇/ε)`.
    #[inline]
    pub fn friction(&self, qd: f64) -> f64 {
        if self.coulomb == 0.0 {
            // No Coulomb term: skip the tanh (about 15 ns, up to 24 calls a simulated tick).
            return self.viscous * qd;
        }
        self.viscous * qd + self.coulomb * (qd / COULOMB_EPSILON).tanh()
    }

    /// `[q̇, tanh(q̇/ε), q̈]`: the regressor row of `[fv, fc, Ia]`.
    #[inline]
    pub fn regressor(qd: f64, qdd: f64) -> [f64; 3] {
        [qd, (qd / COULOMB_EPSILON).tanh(), qdd]
    }

    pub fn is_zero(&self) -> bool {
        self.viscous == 0.0 && self.coulomb == 0.0 && self.armature == 0.0
    }
}

/// How a joint is placed relative to its parent, as the user stated it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Placement {
    /// Standard DH row of this link: `θ = theta_offset + sign·q`.
    Dh {
        a: f64,
        alpha: f64,
        d: f64,
        theta_offset: f64,
        sign: f64,
    },
    /// URDF joint: origin in the parent link's frame, rotation axis in the joint frame.
    Origin { xyz: V3, rpy: V3, axis: V3 },
}

/// The two ways a TOML model states its kinematics.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Convention {
    Dh,
    Urdf,
}

impl Convention {
    pub fn as_str(&self) -> &'static str {
        match self {
            Convention::Dh => "dh",
            Convention::Urdf => "urdf",
        }
    }
}

/// One link and the joint that moves it, as stated (COM and inertia in the stated frame: DH frame
/// `i` for [`Placement::Dh`], the link frame for [`Placement::Origin`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    pub name: String,
    pub joint: String,
    pub placement: Placement,
    pub mass: f64,
    pub com: V3,
    /// Rotational inertia about the centre of mass; validated symmetric positive-definite.
    pub inertia: M3,
    pub limits: Limits,
    /// Friction and armature of the joint that moves this link.
    pub joint_dynamics: JointDynamics,
}

impl Link {
    /// The link's inertia as stated (COM and tensor in its stated frame).
    pub fn body(&self) -> BodyInertia {
        BodyInertia {
            mass: self.mass,
            com: self.com,
            inertia_com: self.inertia,
        }
    }

    pub(crate) fn set_body(&mut self, b: &BodyInertia) {
        self.mass = b.mass;
        self.com = b.com;
        self.inertia = b.inertia_com;
    }
}

/// A serial chain of revolute joints, as stated and compiled.
#[derive(Clone, Debug)]
pub struct Model {
    pub name: String,
    pub convention: Convention,
    pub gravity: V3,
    pub links: Vec<Link>,
    /// End-effector frame in the last link's frame (for `Convention::Urdf`; DH computes it).
    pub tool_origin: Option<(V3, V3)>,
    // Compiled canonical chain.
    pub(crate) joint_origin: Vec<Pose>,
    pub(crate) joint_sign: Vec<f64>,
    pub(crate) body: Vec<BodyInertia>,
    /// Link inertia about the link frame's origin (RNEA's `G_i`).
    pub(crate) spatial_inertia: Vec<Inertia>,
    /// Friction and armature per joint (copied from the links, for the algorithms).
    pub(crate) joint_dynamics: Vec<JointDynamics>,
    /// Link `i`'s canonical frame from its stated frame.
    pub(crate) body_frame: Vec<Pose>,
    pub(crate) tool: Pose,
    warnings: Vec<String>,
}

/// Largest chain the fixed-size solvers support.
pub const MAX_DOF: usize = 32;

impl Model {
    /// Build and validate a model from its stated parts.
    pub fn new(
        name: impl Into<String>,
        convention: Convention,
        gravity: V3,
        links: Vec<Link>,
        tool_origin: Option<(V3, V3)>,
    ) -> Result<Model, ModelError> {
        let mut warnings = Vec::new();
        if links.is_empty() {
            return err("links: a model needs at least one link");
        }
        if links.len() > MAX_DOF {
            return err(format!(
                "links: {} links given, at most {MAX_DOF} are supported",
                links.len()
            ));
        }
        if gravity.iter().any(|g| !g.is_finite()) {
            return err("model.gravity: must be three finite numbers");
        }
        for (i, l) in links.iter().enumerate() {
            validate_link(i, l, convention, &mut warnings)?;
        }
        for (i, l) in links.iter().enumerate() {
            if links[..i].iter().any(|o| o.name == l.name) {
                return err(format!("links[{i}].name: duplicate link name '{}'", l.name));
            }
            if links[..i].iter().any(|o| o.joint == l.joint) {
                return err(format!(
                    "links[{i}].joint: duplicate joint name '{}'",
                    l.joint
                ));
            }
        }
        if let Some((xyz, rpy)) = tool_origin {
            if xyz.iter().chain(rpy.iter()).any(|v| !v.is_finite()) {
                return err("model.tool: xyz and rpy must be finite");
            }
        }
        let (joint_origin, joint_sign, body, tool, body_frame) = compile(&links, tool_origin);
        let joint_dynamics = links.iter().map(|l| l.joint_dynamics).collect();
        let spatial_inertia = body.iter().map(|b| b.about_origin()).collect();
        Ok(Model {
            name: name.into(),
            convention,
            gravity,
            links,
            tool_origin,
            joint_origin,
            joint_sign,
            body,
            spatial_inertia,
            joint_dynamics,
            body_frame,
            tool,
            warnings,
        })
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.links.len()
    }

    /// The warnings found while validating (e.g. principal moments that break the triangle
    /// inequality). Errors never get this far: they stop [`Model::new`].
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Torque limit of each joint, N·m.
    pub fn effort_limits(&self) -> Vec<f64> {
        self.links.iter().map(|l| l.limits.effort).collect()
    }

    /// Pose of the end-effector frame in its last link's frame.
    pub fn tool_pose(&self) -> Pose {
        self.tool
    }

    /// The canonical joint frame of joint `i` in its parent's frame at `q = 0` (joint turns
    /// about its `z` axis, times the sign of [`Model::joint_sign`]).
    pub fn joint_origin(&self, i: usize) -> Pose {
        self.joint_origin[i]
    }

    pub fn joint_sign(&self, i: usize) -> f64 {
        self.joint_sign[i]
    }

    /// Link `i`'s inertia in the canonical link frame.
    pub fn body_inertia(&self, i: usize) -> BodyInertia {
        self.body[i]
    }

    /// Friction and armature of joint `i`.
    pub fn joint_dynamics(&self, i: usize) -> JointDynamics {
        self.joint_dynamics[i]
    }

    /// Whether any joint has friction or armature.
    pub fn has_joint_dynamics(&self) -> bool {
        self.joint_dynamics.iter().any(|j| !j.is_zero())
    }

    /// The inertial parameters `π`, ten per body in joint order, `[m, m·cx, m·cy, m·cz, Ixx,
    /// Ixy, Iyy, Ixz, Iyz, Izz]` with the inertia about the canonical link frame's origin, in
    /// that frame (Pinocchio's `Inertia::toDynamicParameters`): `τ_rigid = Y(q, q̇, q̈) π`
    /// ([`fn@crate::dynamics::regressor`]).
    pub fn dynamic_parameters(&self) -> Vec<f64> {
        self.spatial_inertia
            .iter()
            .flat_map(|g| g.to_parameters())
            .collect()
    }

    /// The joint parameters, three per joint in joint order: `[fv, fc, Ia]`
    /// ([`JointDynamics`]; their regressor row is [`JointDynamics::regressor`]).
    pub fn joint_parameters(&self) -> Vec<f64> {
        self.joint_dynamics
            .iter()
            .flat_map(|j| [j.viscous, j.coulomb, j.armature])
            .collect()
    }

    /// The same model with other inertial parameters (`10n`, as [`Model::dynamic_parameters`])
    /// and, if given, other joint parameters (`3n`, as [`Model::joint_parameters`]). Each body is
    /// stated back in its link's own frame; the result is validated as any model is (mass > 0,
    /// inertia positive-definite, friction ≥ 0).
    pub fn with_parameters(&self, pi: &[f64], joint: Option<&[f64]>) -> Result<Model, ModelError> {
        let n = self.dof();
        if pi.len() != 10 * n {
            return err(format!(
                "dynamic parameters: expected {} (10 per body), got {}",
                10 * n,
                pi.len()
            ));
        }
        if let Some(j) = joint {
            if j.len() != 3 * n {
                return err(format!(
                    "joint parameters: expected {} (3 per joint), got {}",
                    3 * n,
                    j.len()
                ));
            }
        }
        if pi
            .iter()
            .chain(joint.unwrap_or(&[]))
            .any(|v| !v.is_finite())
        {
            return err("parameters: must be finite numbers");
        }
        let mut links = self.links.clone();
        for (i, l) in links.iter_mut().enumerate() {
            let p: &[f64; 10] = pi[10 * i..10 * i + 10].try_into().expect("ten");
            let at = format!("links[{i}] ({})", l.name);
            let g = Inertia::from_parameters(p);
            if g.m.is_nan() || g.m <= 0.0 {
                return err(format!("{at}.mass: must be > 0 kg, got {}", g.m));
            }
            let body = BodyInertia::from_inertia(&g);
            l.set_body(&body.transformed(&self.body_frame[i].inverse()));
            if let Some(j) = joint {
                l.joint_dynamics = JointDynamics {
                    viscous: j[3 * i],
                    coulomb: j[3 * i + 1],
                    armature: j[3 * i + 2],
                };
            }
        }
        self.with_links(links)
    }

    /// A copy with link `i`'s mass multiplied by `mass[i]` and its rotational inertia by
    /// `inertia[i]` (the uncertain plants of SPEC §4: all `1/1.2`, or random draws).
    pub fn scaled(&self, mass: &[f64], inertia: &[f64]) -> Result<Model, ModelError> {
        let n = self.dof();
        if mass.len() != n || inertia.len() != n {
            return err(format!(
                "scale factors: expected {n} for masses and {n} for inertias"
            ));
        }
        if mass
            .iter()
            .chain(inertia)
            .any(|f| !(f.is_finite() && *f > 0.0))
        {
            return err("scale factors: must be positive numbers");
        }
        let links = self
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let mut l = l.clone();
                l.mass *= mass[i];
                for row in l.inertia.iter_mut() {
                    for v in row.iter_mut() {
                        *v *= inertia[i];
                    }
                }
                l
            })
            .collect();
        self.with_links(links)
    }

    /// A copy with a point mass `mass` (kg) added to link `link` at `com` (m, in the frame the
    /// link is stated in) — a human limb segment carried by the exoskeleton (SPEC §7).
    pub fn with_point_mass(&self, link: usize, mass: f64, com: V3) -> Result<Model, ModelError> {
        if link >= self.dof() {
            return err(format!("link: must be 0..{}, got {link}", self.dof() - 1));
        }
        if !(mass.is_finite() && mass > 0.0) || com.iter().any(|c| !c.is_finite()) {
            return err(format!(
                "point mass: need mass > 0 and a finite position, got {mass} at {com:?}"
            ));
        }
        let mut links = self.links.clone();
        let point = BodyInertia {
            mass,
            com,
            inertia_com: [[0.0; 3]; 3],
        };
        let body = links[link].body().combine(&point);
        links[link].set_body(&body);
        self.with_links(links)
    }

    /// The same model (name, convention, gravity, tool) with other links, validated anew.
    fn with_links(&self, links: Vec<Link>) -> Result<Model, ModelError> {
        Model::new(
            self.name.clone(),
            self.convention,
            self.gravity,
            links,
            self.tool_origin,
        )
    }
}

/// DH's constant part of link `i`: `Tz(d) Tx(a) Rx(α)`.
fn dh_fixed(a: f64, alpha: f64, d: f64) -> Pose {
    Pose::new(rot_x(alpha), [a, 0.0, d])
}

/// A rotation taking `z` to the unit vector `k` (any one will do: the canonical frame's other
/// axes are free).
fn rotation_z_to(k: V3) -> M3 {
    // Rodrigues' rotation of z onto k about z × k.
    let c = k[2];
    if c > 1.0 - 1e-15 {
        return IDENTITY3;
    }
    if c < -1.0 + 1e-15 {
        return rot_x(std::f64::consts::PI);
    }
    let axis = [-k[1], k[0], 0.0];
    let s = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt();
    let u = [axis[0] / s, axis[1] / s, 0.0];
    let t = 1.0 - c;
    [
        [t * u[0] * u[0] + c, t * u[0] * u[1], s * u[1]],
        [t * u[0] * u[1], t * u[1] * u[1] + c, -s * u[0]],
        [-s * u[1], s * u[0], c],
    ]
}

/// Joint origins, signs, canonical bodies, the tool, and each link's canonical-from-stated
/// transform (the frame change its COM and inertia went through).
type Compiled = (Vec<Pose>, Vec<f64>, Vec<BodyInertia>, Pose, Vec<Pose>);

/// Turn the stated chain into the canonical one (every joint about its frame's z).
fn compile(links: &[Link], tool_origin: Option<(V3, V3)>) -> Compiled {
    let n = links.len();
    let mut origins = Vec::with_capacity(n);
    let mut signs = Vec::with_capacity(n);
    let mut bodies = Vec::with_capacity(n);
    let mut frames = Vec::with_capacity(n);
    // Transform from the previous canonical link frame to the frame the next placement is
    // stated in: DH's fixed part of the previous row, or the inverse of an axis-alignment.
    let mut carry = Pose::IDENTITY;
    for l in links {
        let stated = l.body();
        match l.placement {
            Placement::Dh {
                a,
                alpha,
                d,
                theta_offset,
                sign,
            } => {
                origins.push(carry.compose(&Pose::new(rot_z(theta_offset), [0.0; 3])));
                signs.push(sign);
                let fixed = dh_fixed(a, alpha, d);
                bodies.push(stated.transformed(&fixed));
                frames.push(fixed);
                carry = fixed;
            }
            Placement::Origin { xyz, rpy, axis } => {
                let k = normalized(axis);
                let (align, sign) = if k[2] > 1.0 - 1e-15 {
                    (IDENTITY3, 1.0)
                } else if k[2] < -1.0 + 1e-15 {
                    (IDENTITY3, -1.0)
                } else {
                    (rotation_z_to(k), 1.0)
                };
                let align = Pose::new(align, [0.0; 3]);
                origins.push(carry.compose(&Pose::from_xyz_rpy(xyz, rpy)).compose(&align));
                signs.push(sign);
                let back = align.inverse();
                bodies.push(stated.transformed(&back));
                frames.push(back);
                carry = back;
            }
        }
    }
    let tool = match tool_origin {
        Some((xyz, rpy)) => carry.compose(&Pose::from_xyz_rpy(xyz, rpy)),
        None => carry,
    };
    (origins, signs, bodies, tool, frames)
}

fn normalized(v: V3) -> V3 {
    let n = dot3(v, v).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

fn validate_link(
    i: usize,
    l: &Link,
    convention: Convention,
    warnings: &mut Vec<String>,
) -> Result<(), ModelError> {
    let at = format!("links[{i}] ({})", l.name);
    let finite = |field: &str, vals: &[f64]| -> Result<(), ModelError> {
        if vals.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            err(format!("{at}.{field}: must be finite, got {vals:?}"))
        }
    };
    match (l.placement, convention) {
        (
            Placement::Dh {
                a,
                alpha,
                d,
                theta_offset,
                sign,
            },
            Convention::Dh,
        ) => {
            finite("dh", &[a, alpha, d, theta_offset, sign])?;
            if sign != 1.0 && sign != -1.0 {
                return err(format!("{at}.dh.sign: must be 1 or -1, got {sign}"));
            }
        }
        (Placement::Origin { xyz, rpy, axis }, Convention::Urdf) => {
            finite("origin.xyz", &xyz)?;
            finite("origin.rpy", &rpy)?;
            finite("axis", &axis)?;
            if dot3(axis, axis).sqrt() < 1e-9 {
                return err(format!(
                    "{at}.axis: must be a non-zero vector, got {axis:?}"
                ));
            }
        }
        (_, c) => {
            return err(format!(
                "{at}: placement does not match convention '{}'",
                c.as_str()
            ))
        }
    }
    if !l.mass.is_finite() || l.mass <= 0.0 {
        return err(format!("{at}.mass: must be > 0 kg, got {}", l.mass));
    }
    finite("com", &l.com)?;
    let flat: Vec<f64> = l.inertia.iter().flatten().copied().collect();
    finite("inertia", &flat)?;
    let m = &l.inertia;
    for (r, c) in [(0, 1), (0, 2), (1, 2)] {
        let (x, y) = (m[r][c], m[c][r]);
        if (x - y).abs() > 1e-12 * (1.0 + x.abs().max(y.abs())) {
            return err(format!(
                "{at}.inertia: must be symmetric, but [{r}][{c}] = {x} and [{c}][{r}] = {y}"
            ));
        }
    }
    let eig = symmetric_eigenvalues(m);
    if eig[0] <= 0.0 {
        return err(format!(
            "{at}.inertia: must be positive-definite, principal moments are {eig:?}"
        ));
    }
    let tol = 1e-12 * eig[2];
    if eig[0] + eig[1] < eig[2] - tol {
        warnings.push(format!(
            "{at}.inertia: principal moments {:.6}, {:.6}, {:.6} kg·m² break the triangle \
             inequality ({:.6} + {:.6} < {:.6}); no real body has this inertia",
            eig[0], eig[1], eig[2], eig[0], eig[1], eig[2]
        ));
    }
    let lim = &l.limits;
    if lim.lower.is_nan() || lim.upper.is_nan() || lim.lower > lim.upper {
        return err(format!(
            "{at}.limits: need lower <= upper, got lower = {}, upper = {}",
            lim.lower, lim.upper
        ));
    }
    for (field, v) in [("velocity", lim.velocity), ("effort", lim.effort)] {
        if v.is_nan() || v <= 0.0 {
            return err(format!("{at}.limits.{field}: must be > 0, got {v}"));
        }
    }
    let jd = &l.joint_dynamics;
    for (field, v) in [
        ("friction.viscous", jd.viscous),
        ("friction.coulomb", jd.coulomb),
        ("armature", jd.armature),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return err(format!(
                "{at}.{field}: must be a finite number >= 0, got {v}"
            ));
        }
    }
    Ok(())
}

/// Eigenvalues of a symmetric 3×3 matrix, ascending (closed form, Smith 1961).
pub fn symmetric_eigenvalues(a: &M3) -> [f64; 3] {
    let p1 = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
    let q = (a[0][0] + a[1][1] + a[2][2]) / 3.0;
    if p1 == 0.0 {
        let mut e = [a[0][0], a[1][1], a[2][2]];
        e.sort_by(|x, y| x.total_cmp(y));
        return e;
    }
    let p2 = (a[0][0] - q).powi(2) + (a[1][1] - q).powi(2) + (a[2][2] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    let mut b = *a;
    for (i, row) in b.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (*v - if i == j { q } else { 0.0 }) / p;
        }
    }
    let det = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1])
        - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
        + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
    let r = (det / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let e_max = q + 2.0 * p * phi.cos();
    let e_min = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
    let e_mid = 3.0 * q - e_max - e_min;
    [e_min, e_mid, e_max]
}

/// How link `i` appears in a URDF: joint origin (xyz, rpy) in the parent link frame, axis, and the
/// link's COM and inertia about it in the link frame.
pub(crate) struct UrdfLink {
    pub xyz: V3,
    pub rpy: V3,
    pub axis: V3,
    pub com: V3,
    pub inertia: M3,
}

impl Model {
    /// The URDF view of link `i`: as stated for URDF-convention models, canonical otherwise.
    pub(crate) fn urdf_link(&self, i: usize) -> UrdfLink {
        let l = &self.links[i];
        match l.placement {
            Placement::Origin { xyz, rpy, axis } => UrdfLink {
                xyz,
                rpy,
                axis,
                com: l.com,
                inertia: l.inertia,
            },
            Placement::Dh { .. } => {
                let o = &self.joint_origin[i];
                let b = &self.body[i];
                UrdfLink {
                    xyz: o.p,
                    rpy: matrix_to_rpy(&o.r),
                    axis: [0.0, 0.0, self.joint_sign[i]],
                    com: b.com,
                    inertia: b.inertia_com,
                }
            }
        }
    }

    /// The URDF view of the tool frame: (xyz, rpy) in the last link's frame.
    pub(crate) fn urdf_tool(&self) -> (V3, V3) {
        match self.tool_origin {
            Some(t) => t,
            None => (self.tool.p, matrix_to_rpy(&self.tool.r)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spatial::mat_vec;

    #[test]
    fn eigenvalues_of_known_matrix() {
        let a = [[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 5.0]];
        let e = symmetric_eigenvalues(&a);
        for (x, y) in e.iter().zip([1.0, 3.0, 5.0]) {
            assert!((x - y).abs() < 1e-12, "{e:?}");
        }
    }

    #[test]
    fn axis_alignment_maps_z_to_axis() {
        for k in [
            [1.0, 0.0, 0.0],
            [0.0, 0.6, 0.8],
            [0.0, 0.0, -1.0],
            [0.3, -0.4, 0.866],
        ] {
            let k = normalized(k);
            let r = rotation_z_to(k);
            let z = mat_vec(&r, [0.0, 0.0, 1.0]);
            for j in 0..3 {
                assert!((z[j] - k[j]).abs() < 1e-12, "{k:?} -> {z:?}");
            }
        }
    }
}
