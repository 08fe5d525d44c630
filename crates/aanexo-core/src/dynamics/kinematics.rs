//! The forward pass shared by the world-frame algorithms: link poses, joint motion subspaces
//! `S_i`, and with `q̇` the link twists `v_i` and `Ṡ_i = v_i × S_i`, all in the base frame.

use super::Data;
use crate::model::Model;
use crate::spatial::{ad, cross, Pose, V6};

pub(crate) fn world_pass(model: &Model, data: &mut Data, q: &[f64], qd: Option<&[f64]>) {
    let mut t = Pose::IDENTITY;
    let mut v: V6 = [0.0; 6];
    for i in 0..model.dof() {
        let sign = model.joint_sign[i];
        let (s, c) = (sign * q[i]).sin_cos();
        t = t.compose(&model.joint_origin[i]).then_rot_z(s, c);
        let z = [sign * t.r[0][2], sign * t.r[1][2], sign * t.r[2][2]];
        let lin = cross(t.p, z);
        let si = [z[0], z[1], z[2], lin[0], lin[1], lin[2]];
        data.world[i] = t;
        data.s[i] = si;
        if let Some(qd) = qd {
            for k in 0..6 {
                v[k] += si[k] * qd[i];
            }
            data.v[i] = v;
            data.sdot[i] = ad(&v, &si);
        }
    }
}

/// Pose of the end-effector frame in the base frame at `q` (forward kinematics).
pub fn tool_pose(model: &Model, q: &[f64]) -> Pose {
    assert_eq!(q.len(), model.dof(), "q: expected {} values", model.dof());
    let mut t = Pose::IDENTITY;
    for i in 0..model.dof() {
        let (s, c) = (model.joint_sign[i] * q[i]).sin_cos();
        t = t.compose(&model.joint_origin[i]).then_rot_z(s, c);
    }
    t.compose(&model.tool)
}
