//! URDF import and export of serial revolute chains, so the same robot loads in Pinocchio, MuJoCo
//! or ROS tools.
//!
//! Export writes the base link `base`, one revolute joint and link per model link, and a fixed
//! joint to a massless end-effector link `tool`. Import accepts any serial chain of `revolute`
//! and `continuous` joints; `fixed` joints are folded in (a fixed child's inertia is merged into
//! its parent, the chain after the last moving joint becomes the tool frame; a fixed subtree that
//! branches off the chain — a sensor, a marker, a DH frame — is merged into the link it hangs
//! from), and the base link's inertia is ignored (the base is fixed). `<dynamics damping
//! friction>` are the joint's viscous and Coulomb friction; URDF has no armature, and no gravity:
//! imports use `(0, 0, −9.81)`.

use crate::model::{err, Convention, JointDynamics, Limits, Link, Model, ModelError, Placement};
use crate::model_toml::num;
use crate::spatial::{matrix_to_rpy, rpy_to_matrix, BodyInertia, Pose, M3, V3};
use std::fmt::Write;

fn vec_attr(v: &V3) -> String {
    format!("{} {} {}", num(v[0]), num(v[1]), num(v[2]))
}

impl Model {
    /// The model as URDF text.
    pub fn to_urdf_string(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "<?xml version=\"1.0\"?>");
        let _ = writeln!(
            s,
            "<!-- written by aanexo from model '{}' -->",
            xml_escape(&self.name)
        );
        let _ = writeln!(s, "<robot name=\"{}\">", xml_escape(&self.name));
        let _ = writeln!(s, "  <link name=\"base\"/>");
        let mut parent = "base".to_string();
        for (i, l) in self.links.iter().enumerate() {
            let u = self.urdf_link(i);
            let lim = &l.limits;
            let continuous = lim.lower.is_infinite() && lim.upper.is_infinite();
            let kind = if continuous { "continuous" } else { "revolute" };
            let _ = writeln!(
                s,
                "  <joint name=\"{}\" type=\"{kind}\">",
                xml_escape(&l.joint)
            );
            let _ = writeln!(s, "    <parent link=\"{}\"/>", xml_escape(&parent));
            let _ = writeln!(s, "    <child link=\"{}\"/>", xml_escape(&l.name));
            let _ = writeln!(
                s,
                "    <origin xyz=\"{}\" rpy=\"{}\"/>",
                vec_attr(&u.xyz),
                vec_attr(&u.rpy)
            );
            let _ = writeln!(s, "    <axis xyz=\"{}\"/>", vec_attr(&u.axis));
            if continuous {
                let _ = writeln!(
                    s,
                    "    <limit effort=\"{}\" velocity=\"{}\"/>",
                    num(lim.effort),
                    num(lim.velocity)
                );
            } else {
                let _ = writeln!(
                    s,
                    "    <limit lower=\"{}\" upper=\"{}\" effort=\"{}\" velocity=\"{}\"/>",
                    num(lim.lower),
                    num(lim.upper),
                    num(lim.effort),
                    num(lim.velocity)
                );
            }
            let jd = &l.joint_dynamics;
            if jd.viscous != 0.0 || jd.coulomb != 0.0 {
                let _ = writeln!(
                    s,
                    "    <dynamics damping=\"{}\" friction=\"{}\"/>",
                    num(jd.viscous),
                    num(jd.coulomb)
                );
            }
            let _ = writeln!(s, "  </joint>");
            let i3 = &u.inertia;
            let _ = writeln!(s, "  <link name=\"{}\">", xml_escape(&l.name));
            let _ = writeln!(s, "    <inertial>");
            let _ = writeln!(
                s,
                "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>",
                vec_attr(&u.com)
            );
            let _ = writeln!(s, "      <mass value=\"{}\"/>", num(l.mass));
            let _ = writeln!(
                s,
                "      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>",
                num(i3[0][0]),
                num(i3[0][1]),
                num(i3[0][2]),
                num(i3[1][1]),
                num(i3[1][2]),
                num(i3[2][2])
            );
            let _ = writeln!(s, "    </inertial>");
            let _ = writeln!(s, "  </link>");
            parent = l.name.clone();
        }
        let (xyz, rpy) = self.urdf_tool();
        let _ = writeln!(s, "  <joint name=\"tool_joint\" type=\"fixed\">");
        let _ = writeln!(s, "    <parent link=\"{}\"/>", xml_escape(&parent));
        let _ = writeln!(s, "    <child link=\"tool\"/>");
        let _ = writeln!(
            s,
            "    <origin xyz=\"{}\" rpy=\"{}\"/>",
            vec_attr(&xyz),
            vec_attr(&rpy)
        );
        let _ = writeln!(s, "  </joint>");
        let _ = writeln!(s, "  <link name=\"tool\"/>");
        let _ = writeln!(s, "</robot>");
        s
    }

    /// Read a serial revolute chain from URDF text.
    pub fn from_urdf_str(text: &str) -> Result<Model, ModelError> {
        let doc = match roxmltree::Document::parse(text) {
            Ok(d) => d,
            Err(e) => return err(format!("not valid XML: {e}")),
        };
        let robot = doc.root_element();
        if robot.tag_name().name() != "robot" {
            return err(format!(
                "the root element is <{}>, expected <robot>",
                robot.tag_name().name()
            ));
        }
        let name = robot.attribute("name").unwrap_or("robot").to_string();
        let mut links: Vec<(String, Option<BodyInertia>)> = Vec::new();
        let mut joints: Vec<UJoint> = Vec::new();
        for el in robot.children().filter(|n| n.is_element()) {
            match el.tag_name().name() {
                "link" => {
                    let lname = required_attr(&el, "name", "<link>")?;
                    links.push((lname.clone(), read_inertial(&el, &lname)?));
                }
                "joint" => joints.push(read_joint(&el)?),
                _ => {}
            }
        }
        let find_link = |n: &str| links.iter().find(|(l, _)| l == n);
        for j in &joints {
            for l in [&j.parent, &j.child] {
                if find_link(l).is_none() {
                    return err(format!("joint '{}': link '{l}' is not defined", j.name));
                }
            }
        }
        // A link with two parents closes a loop the walk below would follow forever.
        for (l, _) in &links {
            let parents: Vec<&str> = joints
                .iter()
                .filter(|j| &j.child == l)
                .map(|j| j.name.as_str())
                .collect();
            if parents.len() > 1 {
                return err(format!(
                    "link '{l}' is the child of {} joints ({}): the joints form a loop",
                    parents.len(),
                    parents.join(", ")
                ));
            }
        }
        let roots: Vec<&String> = links
            .iter()
            .map(|(l, _)| l)
            .filter(|l| !joints.iter().any(|j| &j.child == *l))
            .collect();
        let root = match roots.as_slice() {
            [r] => (*r).clone(),
            [] => return err("no root link: the joints form a loop"),
            many => {
                return err(format!(
                    "{} root links ({}): expected one connected chain",
                    many.len(),
                    many.iter()
                        .map(|s| s.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            }
        };

        let mut out: Vec<Link> = Vec::new();
        // The fixed transform from the last moving link's frame to the current URDF link frame.
        let mut pending = Pose::IDENTITY;
        // The fixed transform as written, while it is a single joint's origin (kept verbatim so
        // that URDF -> model -> URDF is text-identical); `None` once fixed joints are composed.
        let mut stated: Option<(V3, V3)> = Some(([0.0; 3], [0.0; 3]));
        let mut current = root;
        loop {
            let children: Vec<&UJoint> = joints.iter().filter(|j| j.parent == current).collect();
            // A fixed subtree with no moving joint below (a sensor, a marker, a DH frame) is a
            // part of this link: its inertia is folded in. The chain goes on through the one
            // child that leads to a moving joint.
            let (onward, side): (Vec<&UJoint>, Vec<&UJoint>) = children
                .iter()
                .partition(|j| j.kind != "fixed" || moves_below(&joints, &j.child));
            if onward.len() > 1 {
                return err(format!(
                    "link '{current}' has {} child joints that lead to moving joints ({}): \
                     aanexo handles serial chains",
                    onward.len(),
                    onward
                        .iter()
                        .map(|j| j.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
            let j = match (onward.first(), side.as_slice()) {
                (Some(j), _) => {
                    for b in &side {
                        fold_fixed(&joints, &find_link, b, &pending, out.last_mut());
                    }
                    *j
                }
                (None, []) => break,
                // One fixed chain after the last moving joint: it leads to the tool frame.
                (None, [j]) => *j,
                // Several: all are part of the last link, whose frame is the tool's.
                (None, many) => {
                    for b in many {
                        fold_fixed(&joints, &find_link, b, &pending, out.last_mut());
                    }
                    stated = None;
                    break;
                }
            };
            let child_inertia = find_link(&j.child).and_then(|(_, b)| *b);
            match j.kind.as_str() {
                "fixed" => {
                    stated = if pending == Pose::IDENTITY && stated.is_some() {
                        Some((j.xyz, j.rpy))
                    } else {
                        None
                    };
                    pending = pending.compose(&Pose::from_xyz_rpy(j.xyz, j.rpy));
                    if let (Some(b), Some(last)) = (child_inertia, out.last_mut()) {
                        let merged = last.body().combine(&b.transformed(&pending));
                        last.set_body(&merged);
                    }
                }
                "revolute" | "continuous" => {
                    let (xyz, rpy) = if pending == Pose::IDENTITY {
                        (j.xyz, j.rpy)
                    } else {
                        let o = pending.compose(&Pose::from_xyz_rpy(j.xyz, j.rpy));
                        (o.p, matrix_to_rpy(&o.r))
                    };
                    pending = Pose::IDENTITY;
                    stated = Some(([0.0; 3], [0.0; 3]));
                    let Some(b) = child_inertia else {
                        return err(format!(
                            "link '{}': no <inertial>; every moving link needs a mass > 0",
                            j.child
                        ));
                    };
                    let (lower, upper) = if j.kind == "continuous" {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    } else {
                        (j.lower, j.upper)
                    };
                    let (Some(effort), Some(velocity)) = (j.effort, j.velocity) else {
                        return err(format!(
                            "joint '{}': <limit> needs effort and velocity",
                            j.name
                        ));
                    };
                    out.push(Link {
                        name: j.child.clone(),
                        joint: j.name.clone(),
                        placement: Placement::Origin {
                            xyz,
                            rpy,
                            axis: j.axis,
                        },
                        mass: b.mass,
                        com: b.com,
                        inertia: b.inertia_com,
                        limits: Limits {
                            lower,
                            upper,
                            velocity,
                            effort,
                        },
                        // URDF has no armature: it stays zero.
                        joint_dynamics: JointDynamics {
                            viscous: j.damping,
                            coulomb: j.friction,
                            armature: 0.0,
                        },
                    });
                }
                other => {
                    return err(format!(
                        "joint '{}': type '{other}' is not supported (aanexo handles revolute, \
                         continuous and fixed joints)",
                        j.name
                    ))
                }
            }
            current = j.child.clone();
        }
        if out.is_empty() {
            return err("no revolute or continuous joint found");
        }
        let tool = stated.unwrap_or((pending.p, matrix_to_rpy(&pending.r)));
        Model::new(name, Convention::Urdf, [0.0, 0.0, -9.81], out, Some(tool)).map_err(|e| {
            // Name the URDF link rather than the TOML path.
            ModelError(format!("in URDF: {e}"))
        })
    }
}

/// A URDF link's name and inertia (none for a massless link).
type NamedLink = (String, Option<BodyInertia>);

/// Whether a moving (non-fixed) joint hangs anywhere below `link`.
fn moves_below(joints: &[UJoint], link: &str) -> bool {
    joints
        .iter()
        .filter(|j| j.parent == link)
        .any(|j| j.kind != "fixed" || moves_below(joints, &j.child))
}

/// Merge the inertia of the fixed subtree under joint `j` (its child link and everything fixed
/// below it) into `into`, the last moving link, whose frame is `pending` away from `j`'s parent.
/// Before the first moving joint (`into` is `None`) the subtree is part of the fixed base.
fn fold_fixed<'a>(
    joints: &'a [UJoint],
    find_link: &dyn Fn(&str) -> Option<&'a NamedLink>,
    j: &UJoint,
    pending: &Pose,
    into: Option<&mut Link>,
) {
    let Some(last) = into else { return };
    let mut stack = vec![(j, pending.compose(&Pose::from_xyz_rpy(j.xyz, j.rpy)))];
    while let Some((j, at)) = stack.pop() {
        if let Some((_, Some(b))) = find_link(&j.child) {
            let merged = last.body().combine(&b.transformed(&at));
            last.set_body(&merged);
        }
        for c in joints.iter().filter(|c| c.parent == j.child) {
            stack.push((c, at.compose(&Pose::from_xyz_rpy(c.xyz, c.rpy))));
        }
    }
}

struct UJoint {
    name: String,
    kind: String,
    parent: String,
    child: String,
    xyz: V3,
    rpy: V3,
    axis: V3,
    lower: f64,
    upper: f64,
    effort: Option<f64>,
    velocity: Option<f64>,
    /// `<dynamics damping friction>`: viscous (N·m·s/rad) and Coulomb (N·m) friction.
    damping: f64,
    friction: f64,
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn required_attr(el: &roxmltree::Node, attr: &str, what: &str) -> Result<String, ModelError> {
    match el.attribute(attr) {
        Some(v) => Ok(v.to_string()),
        None => err(format!("{what}: missing attribute '{attr}'")),
    }
}

fn parse_f64(s: &str, what: &str) -> Result<f64, ModelError> {
    match s.trim().parse::<f64>() {
        Ok(v) => Ok(v),
        Err(_) => err(format!("{what}: expected a number, got '{s}'")),
    }
}

fn parse_v3(s: &str, what: &str) -> Result<V3, ModelError> {
    let parts: Vec<&str> = s.split_whitespace().collect();
    if parts.len() != 3 {
        return err(format!("{what}: expected 3 numbers, got '{s}'"));
    }
    Ok([
        parse_f64(parts[0], what)?,
        parse_f64(parts[1], what)?,
        parse_f64(parts[2], what)?,
    ])
}

fn child<'a>(el: &roxmltree::Node<'a, 'a>, tag: &str) -> Option<roxmltree::Node<'a, 'a>> {
    el.children()
        .find(|n| n.is_element() && n.tag_name().name() == tag)
}

fn read_origin(el: &roxmltree::Node, what: &str) -> Result<(V3, V3), ModelError> {
    match child(el, "origin") {
        None => Ok(([0.0; 3], [0.0; 3])),
        Some(o) => {
            let xyz = match o.attribute("xyz") {
                Some(v) => parse_v3(v, &format!("{what} <origin xyz>"))?,
                None => [0.0; 3],
            };
            let rpy = match o.attribute("rpy") {
                Some(v) => parse_v3(v, &format!("{what} <origin rpy>"))?,
                None => [0.0; 3],
            };
            Ok((xyz, rpy))
        }
    }
}

fn read_inertial(el: &roxmltree::Node, lname: &str) -> Result<Option<BodyInertia>, ModelError> {
    let Some(inertial) = child(el, "inertial") else {
        return Ok(None);
    };
    let what = format!("link '{lname}'");
    let (com, rpy) = read_origin(&inertial, &what)?;
    let mass = match child(&inertial, "mass").and_then(|m| m.attribute("value")) {
        Some(v) => parse_f64(v, &format!("{what} <mass value>"))?,
        None => return err(format!("{what}: <inertial> needs <mass value=\"…\"/>")),
    };
    let Some(i) = child(&inertial, "inertia") else {
        return err(format!("{what}: <inertial> needs <inertia …/>"));
    };
    let get = |k: &str| -> Result<f64, ModelError> {
        match i.attribute(k) {
            Some(v) => parse_f64(v, &format!("{what} <inertia {k}>")),
            None => err(format!("{what} <inertia>: missing attribute '{k}'")),
        }
    };
    let (xx, yy, zz) = (get("ixx")?, get("iyy")?, get("izz")?);
    let (xy, xz, yz) = (get("ixy")?, get("ixz")?, get("iyz")?);
    let stated: M3 = [[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]];
    let inertia_com = if rpy == [0.0; 3] {
        stated
    } else {
        crate::spatial::rotate_tensor(&rpy_to_matrix(rpy), &stated)
    };
    Ok(Some(BodyInertia {
        mass,
        com,
        inertia_com,
    }))
}

fn read_joint(el: &roxmltree::Node) -> Result<UJoint, ModelError> {
    let name = required_attr(el, "name", "<joint>")?;
    let what = format!("joint '{name}'");
    let kind = required_attr(el, "type", &what)?;
    let link_of = |tag: &str| -> Result<String, ModelError> {
        match child(el, tag).and_then(|c| c.attribute("link")) {
            Some(l) => Ok(l.to_string()),
            None => err(format!("{what}: needs <{tag} link=\"…\"/>")),
        }
    };
    let (parent, child_link) = (link_of("parent")?, link_of("child")?);
    let (xyz, rpy) = read_origin(el, &what)?;
    // URDF's default axis is x.
    let axis = match child(el, "axis").and_then(|a| a.attribute("xyz")) {
        Some(v) => parse_v3(v, &format!("{what} <axis xyz>"))?,
        None => [1.0, 0.0, 0.0],
    };
    let limit = child(el, "limit");
    let lim = |k: &str| -> Result<Option<f64>, ModelError> {
        match limit.and_then(|l| l.attribute(k)) {
            Some(v) => Ok(Some(parse_f64(v, &format!("{what} <limit {k}>"))?)),
            None => Ok(None),
        }
    };
    let dynamics = child(el, "dynamics");
    let dyn_attr = |k: &str| -> Result<f64, ModelError> {
        match dynamics.and_then(|d| d.attribute(k)) {
            Some(v) => parse_f64(v, &format!("{what} <dynamics {k}>")),
            None => Ok(0.0),
        }
    };
    Ok(UJoint {
        damping: dyn_attr("damping")?,
        friction: dyn_attr("friction")?,
        lower: lim("lower")?.unwrap_or(0.0),
        upper: lim("upper")?.unwrap_or(0.0),
        effort: lim("effort")?,
        velocity: lim("velocity")?,
        name,
        kind,
        parent,
        child: child_link,
        xyz,
        rpy,
        axis,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PAPER_MODEL_TOML;

    #[test]
    fn urdf_round_trip_is_exact() {
        let m = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let urdf = m.to_urdf_string();
        let m2 = Model::from_urdf_str(&urdf).unwrap();
        assert_eq!(m2.dof(), 4);
        // URDF -> model -> URDF is text-identical, and so is TOML of the URDF-convention model.
        assert_eq!(m2.to_urdf_string().replace("'robot'", "'paper'"), urdf);
        let m3 = Model::from_toml_str(&m2.to_toml_string()).unwrap();
        assert_eq!(m3.links, m2.links);
        for i in 0..4 {
            let (a, b) = (m.body_inertia(i), m2.body_inertia(i));
            assert_eq!(a, b);
        }
    }

    #[test]
    fn urdf_errors() {
        let m = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let urdf = m.to_urdf_string();
        let bad = urdf.replacen("type=\"revolute\"", "type=\"prismatic\"", 1);
        let e = Model::from_urdf_str(&bad).unwrap_err().0;
        assert!(
            e.contains("joint 'shoulder_1': type 'prismatic' is not supported"),
            "{e}"
        );
        let e = Model::from_urdf_str("<robot><link").unwrap_err().0;
        assert!(e.starts_with("not valid XML"), "{e}");
        let bad = urdf.replacen("<mass value=\"0.425\"/>", "<mass value=\"heavy\"/>", 1);
        let e = Model::from_urdf_str(&bad).unwrap_err().0;
        assert!(
            e.contains("link 'forearm' <mass value>: expected a number"),
            "{e}"
        );
        let bad = urdf.replacen("<mass value=\"0.425\"/>", "<mass value=\"-1\"/>", 1);
        let e = Model::from_urdf_str(&bad).unwrap_err().0;
        assert!(e.contains("(forearm).mass: must be > 0"), "{e}");
    }
}
