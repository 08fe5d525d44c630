//! The TOML model format (see [`crate::model`] for the schema): reading with errors that name the
//! field, and writing that reads back to the identical model.

use crate::model::{err, Convention, JointDynamics, Limits, Link, Model, ModelError, Placement};
use crate::spatial::{M3, V3};
use std::fmt::Write;
use toml::{Table, Value};

const DEFAULT_GRAVITY: V3 = [0.0, 0.0, -9.81];

struct Fields<'a> {
    table: &'a Table,
    at: String,
}

impl<'a> Fields<'a> {
    fn new(table: &'a Table, at: impl Into<String>, allowed: &[&str]) -> Result<Self, ModelError> {
        let at = at.into();
        for key in table.keys() {
            if !allowed.contains(&key.as_str()) {
                return err(format!(
                    "{at}: unknown key '{key}' (expected one of: {})",
                    allowed.join(", ")
                ));
            }
        }
        Ok(Fields { table, at })
    }

    fn path(&self, key: &str) -> String {
        if self.at.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.at)
        }
    }

    fn get(&self, key: &str) -> Result<&'a Value, ModelError> {
        match self.table.get(key) {
            Some(v) => Ok(v),
            None => err(format!("{}: missing field", self.path(key))),
        }
    }

    fn number(&self, key: &str) -> Result<f64, ModelError> {
        as_number(self.get(key)?, &self.path(key))
    }

    fn number_or(&self, key: &str, default: f64) -> Result<f64, ModelError> {
        match self.table.get(key) {
            Some(v) => as_number(v, &self.path(key)),
            None => Ok(default),
        }
    }

    fn string(&self, key: &str) -> Result<String, ModelError> {
        match self.get(key)? {
            Value::String(s) => Ok(s.clone()),
            other => err(format!(
                "{}: expected a string, got {}",
                self.path(key),
                other.type_str()
            )),
        }
    }

    fn vec3_or(&self, key: &str, default: V3) -> Result<V3, ModelError> {
        match self.table.get(key) {
            Some(v) => as_vec3(v, &self.path(key)),
            None => Ok(default),
        }
    }

    fn table(&self, key: &str, allowed: &[&str]) -> Result<Fields<'a>, ModelError> {
        match self.get(key)? {
            Value::Table(t) => Fields::new(t, self.path(key), allowed),
            other => err(format!(
                "{}: expected a table, got {}",
                self.path(key),
                other.type_str()
            )),
        }
    }
}

fn as_number(v: &Value, path: &str) -> Result<f64, ModelError> {
    match v {
        Value::Float(f) => Ok(*f),
        Value::Integer(i) => Ok(*i as f64),
        other => err(format!(
            "{path}: expected a number, got {}",
            other.type_str()
        )),
    }
}

fn as_vec3(v: &Value, path: &str) -> Result<V3, ModelError> {
    match v {
        Value::Array(a) if a.len() == 3 => Ok([
            as_number(&a[0], &format!("{path}[0]"))?,
            as_number(&a[1], &format!("{path}[1]"))?,
            as_number(&a[2], &format!("{path}[2]"))?,
        ]),
        Value::Array(a) => err(format!("{path}: expected 3 numbers, got {}", a.len())),
        other => err(format!(
            "{path}: expected an array of 3 numbers, got {}",
            other.type_str()
        )),
    }
}

/// An inertia given as `{ixx, iyy, izz, ixy, ixz, iyz}` or as a 3×3 array of rows.
fn as_inertia(v: &Value, path: &str) -> Result<M3, ModelError> {
    match v {
        Value::Table(t) => {
            let f = Fields::new(t, path, &["ixx", "iyy", "izz", "ixy", "ixz", "iyz"])?;
            let (xx, yy, zz) = (f.number("ixx")?, f.number("iyy")?, f.number("izz")?);
            let (xy, xz, yz) = (f.number("ixy")?, f.number("ixz")?, f.number("iyz")?);
            Ok([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
        }
        Value::Array(rows) if rows.len() == 3 => Ok([
            as_vec3(&rows[0], &format!("{path}[0]"))?,
            as_vec3(&rows[1], &format!("{path}[1]"))?,
            as_vec3(&rows[2], &format!("{path}[2]"))?,
        ]),
        _ => err(format!(
            "{path}: expected {{ ixx, iyy, izz, ixy, ixz, iyz }} or a 3x3 array"
        )),
    }
}

const LINK_KEYS_DH: &[&str] = &[
    "name", "joint", "dh", "mass", "com", "inertia", "limits", "friction", "armature",
];
const LINK_KEYS_URDF: &[&str] = &[
    "name", "joint", "origin", "axis", "mass", "com", "inertia", "limits", "friction", "armature",
];

impl Model {
    /// Parse a model from TOML text. Errors name the field, e.g. `links[3] (forearm).mass: …`.
    pub fn from_toml_str(text: &str) -> Result<Model, ModelError> {
        let root: Table = match text.parse() {
            Ok(t) => t,
            Err(e) => {
                let msg = e.to_string();
                let first = msg.lines().next().unwrap_or("invalid TOML").trim();
                let detail = msg.lines().last().unwrap_or("").trim();
                return err(format!("invalid TOML: {first} {detail}"));
            }
        };
        let top = Fields::new(&root, "", &["model", "links"])?;
        let head = top.table("model", &["name", "convention", "gravity", "tool"])?;
        let name = head.string("name")?;
        let convention = match head.string("convention")?.as_str() {
            "dh" => Convention::Dh,
            "urdf" => Convention::Urdf,
            other => {
                return err(format!(
                    "model.convention: expected \"dh\" or \"urdf\", got \"{other}\""
                ))
            }
        };
        let gravity = head.vec3_or("gravity", DEFAULT_GRAVITY)?;
        let tool_origin = match (convention, head.table.get("tool")) {
            (_, None) => None,
            (Convention::Dh, Some(_)) => {
                return err("model.tool: only for convention \"urdf\" (DH places the tool itself)")
            }
            (Convention::Urdf, Some(_)) => {
                let t = head.table("tool", &["xyz", "rpy"])?;
                Some((t.vec3_or("xyz", [0.0; 3])?, t.vec3_or("rpy", [0.0; 3])?))
            }
        };
        let rows = match top.get("links")? {
            Value::Array(a) => a,
            other => {
                return err(format!(
                    "links: expected an array of tables ([[links]]), got {}",
                    other.type_str()
                ))
            }
        };
        let mut links = Vec::with_capacity(rows.len());
        for (i, row) in rows.iter().enumerate() {
            let Value::Table(t) = row else {
                return err(format!("links[{i}]: expected a table"));
            };
            let label = match t.get("name") {
                Some(Value::String(s)) => format!("links[{i}] ({s})"),
                _ => format!("links[{i}]"),
            };
            let keys = match convention {
                Convention::Dh => LINK_KEYS_DH,
                Convention::Urdf => LINK_KEYS_URDF,
            };
            let f = Fields::new(t, label, keys)?;
            links.push(parse_link(&f, convention)?);
        }
        Model::new(name, convention, gravity, links, tool_origin)
    }

    /// Write the model as TOML, in the convention it was stated in; it reads back identical.
    pub fn to_toml_string(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "[model]");
        let _ = writeln!(s, "name = {}", quote(&self.name));
        let _ = writeln!(s, "convention = \"{}\"", self.convention.as_str());
        let _ = writeln!(s, "gravity = {}", fmt_vec(&self.gravity));
        if let Some((xyz, rpy)) = self.tool_origin {
            let _ = writeln!(
                s,
                "tool = {{ xyz = {}, rpy = {} }}",
                fmt_vec(&xyz),
                fmt_vec(&rpy)
            );
        }
        for l in &self.links {
            let _ = writeln!(s, "\n[[links]]");
            let _ = writeln!(s, "name = {}", quote(&l.name));
            let _ = writeln!(s, "joint = {}", quote(&l.joint));
            match l.placement {
                Placement::Dh {
                    a,
                    alpha,
                    d,
                    theta_offset,
                    sign,
                } => {
                    let _ = writeln!(
                        s,
                        "dh = {{ a = {}, alpha = {}, d = {}, theta_offset = {}, sign = {} }}",
                        num(a),
                        num(alpha),
                        num(d),
                        num(theta_offset),
                        num(sign)
                    );
                }
                Placement::Origin { xyz, rpy, axis } => {
                    let _ = writeln!(
                        s,
                        "origin = {{ xyz = {}, rpy = {} }}",
                        fmt_vec(&xyz),
                        fmt_vec(&rpy)
                    );
                    let _ = writeln!(s, "axis = {}", fmt_vec(&axis));
                }
            }
            let i = &l.inertia;
            let _ = writeln!(s, "mass = {}", num(l.mass));
            let _ = writeln!(s, "com = {}", fmt_vec(&l.com));
            let _ = writeln!(
                s,
                "inertia = {{ ixx = {}, iyy = {}, izz = {}, ixy = {}, ixz = {}, iyz = {} }}",
                num(i[0][0]),
                num(i[1][1]),
                num(i[2][2]),
                num(i[0][1]),
                num(i[0][2]),
                num(i[1][2])
            );
            let lim = &l.limits;
            let _ = writeln!(
                s,
                "limits = {{ lower = {}, upper = {}, velocity = {}, effort = {} }}",
                num(lim.lower),
                num(lim.upper),
                num(lim.velocity),
                num(lim.effort)
            );
            let jd = &l.joint_dynamics;
            if jd.viscous != 0.0 || jd.coulomb != 0.0 {
                let _ = writeln!(
                    s,
                    "friction = {{ viscous = {}, coulomb = {} }}",
                    num(jd.viscous),
                    num(jd.coulomb)
                );
            }
            if jd.armature != 0.0 {
                let _ = writeln!(s, "armature = {}", num(jd.armature));
            }
        }
        s
    }
}

fn parse_link(f: &Fields, convention: Convention) -> Result<Link, ModelError> {
    let placement = match convention {
        Convention::Dh => {
            let dh = f.table("dh", &["a", "alpha", "d", "theta_offset", "sign"])?;
            Placement::Dh {
                a: dh.number("a")?,
                alpha: dh.number("alpha")?,
                d: dh.number("d")?,
                theta_offset: dh.number_or("theta_offset", 0.0)?,
                sign: dh.number_or("sign", 1.0)?,
            }
        }
        Convention::Urdf => {
            let o = f.table("origin", &["xyz", "rpy"])?;
            Placement::Origin {
                xyz: o.vec3_or("xyz", [0.0; 3])?,
                rpy: o.vec3_or("rpy", [0.0; 3])?,
                axis: f.vec3_or("axis", [0.0, 0.0, 1.0])?,
            }
        }
    };
    let lim = f.table("limits", &["lower", "upper", "velocity", "effort"])?;
    let (viscous, coulomb) = match f.table.get("friction") {
        None => (0.0, 0.0),
        Some(_) => {
            let fr = f.table("friction", &["viscous", "coulomb"])?;
            (fr.number_or("viscous", 0.0)?, fr.number_or("coulomb", 0.0)?)
        }
    };
    Ok(Link {
        name: f.string("name")?,
        joint: f.string("joint")?,
        placement,
        mass: f.number("mass")?,
        com: f.vec3_or("com", [0.0; 3])?,
        inertia: as_inertia(f.get("inertia")?, &f.path("inertia"))?,
        limits: Limits {
            lower: lim.number_or("lower", f64::NEG_INFINITY)?,
            upper: lim.number_or("upper", f64::INFINITY)?,
            velocity: lim.number("velocity")?,
            effort: lim.number("effort")?,
        },
        joint_dynamics: JointDynamics {
            viscous,
            coulomb,
            armature: f.number_or("armature", 0.0)?,
        },
    })
}

/// A float as TOML: shortest text that reads back to the same bits (`inf`/`nan` spelled TOML's way).
pub(crate) fn num(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:?}")
    }
}

fn fmt_vec(v: &V3) -> String {
    format!("[{}, {}, {}]", num(v[0]), num(v[1]), num(v[2]))
}

fn quote(s: &str) -> String {
    Value::String(s.to_string()).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PAPER_MODEL_TOML;

    #[test]
    fn paper_model_round_trips_exactly() {
        let m = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        assert_eq!(m.dof(), 4);
        let text = m.to_toml_string();
        let m2 = Model::from_toml_str(&text).unwrap();
        assert_eq!(m.links, m2.links);
        assert_eq!(m2.to_toml_string(), text);
    }

    fn paper_with(old: &str, new: &str) -> Result<Model, ModelError> {
        assert!(PAPER_MODEL_TOML.contains(old), "{old}");
        Model::from_toml_str(&PAPER_MODEL_TOML.replacen(old, new, 1))
    }

    #[test]
    fn errors_name_the_field() {
        let e = paper_with("mass = 0.425", "mass = -0.425").unwrap_err().0;
        assert!(e.starts_with("links[3] (forearm).mass: must be > 0"), "{e}");
        let e = paper_with("mass = 0.425", "mas = 0.425").unwrap_err().0;
        assert!(e.contains("links[3] (forearm): unknown key 'mas'"), "{e}");
        let e = paper_with("mass = 0.425", "").unwrap_err().0;
        assert_eq!(e, "links[3] (forearm).mass: missing field");
        let e = paper_with("mass = 0.425", "mass = \"heavy\"")
            .unwrap_err()
            .0;
        assert_eq!(e, "links[3] (forearm).mass: expected a number, got string");
        let e = paper_with("mass = 0.425", "mass = nan").unwrap_err().0;
        assert!(e.contains("(forearm).mass: must be > 0 kg, got NaN"), "{e}");
        let e = paper_with("ixx = 0.008", "ixx = -0.008").unwrap_err().0;
        assert!(
            e.contains("(forearm).inertia: must be positive-definite"),
            "{e}"
        );
        let e = paper_with("convention = \"dh\"", "convention = \"mdh\"")
            .unwrap_err()
            .0;
        assert!(e.starts_with("model.convention"), "{e}");
        let e = paper_with("com = [0.0, 0.0, 0.0]", "com = [0.0, 0.0]")
            .unwrap_err()
            .0;
        assert!(
            e.contains("(shoulder_link_1).com: expected 3 numbers, got 2"),
            "{e}"
        );
        let e = Model::from_toml_str("[model\nname=").unwrap_err().0;
        assert!(e.starts_with("invalid TOML"), "{e}");
    }

    #[test]
    fn non_symmetric_inertia_is_an_error() {
        let e = paper_with(
            "inertia = { ixx = 0.008, iyy = 0.029, izz = 0.022, ixy = 0.002, ixz = -0.011, iyz = -0.001 }",
            "inertia = [[0.008, 0.002, -0.011], [0.0, 0.029, -0.001], [-0.011, -0.001, 0.022]]",
        )
        .unwrap_err()
        .0;
        assert!(e.contains("(forearm).inertia: must be symmetric"), "{e}");
    }

    #[test]
    fn paper_inertias_warn_about_triangle_inequality() {
        let m = Model::from_toml_str(PAPER_MODEL_TOML).unwrap();
        let w = m.warnings();
        assert!(
            w.iter().any(|s| s.contains("(shoulder_link_1).inertia")),
            "{w:?}"
        );
        assert!(w.iter().any(|s| s.contains("(forearm).inertia")), "{w:?}");
        assert!(!w.iter().any(|s| s.contains("(shoulder_link_2)")), "{w:?}");
    }

    #[test]
    fn errors_keep_their_wording() {
        let first_limits = "limits = { lower = -3.141592653589793, upper = 3.141592653589793, velocity = 10.0, effort = 9.0 }";
        let at = "links[0] (shoulder_link_1)";
        for (old, new, want) in [
            ("com = [0.0, 0.0, 0.0]", "com = [0.0, 0.0, 0.0, 1.0]", format!("{at}.com: expected 3 numbers, got 4")),
            ("com = [0.0, 0.0, 0.0]", "com = 0", format!("{at}.com: expected an array of 3 numbers, got integer")),
            ("com = [0.0, 0.0, 0.0]", "com = [0.0, \"x\", 0.0]", format!("{at}.com[1]: expected a number, got string")),
            ("dh = { a = 0.0, alpha", "dh = { alpha", format!("{at}.dh.a: missing field")),
            ("dh = { a = 0.0,", "dh = { a = 0.0, b = 1,", format!("{at}.dh: unknown key 'b' (expected one of: a, alpha, d, theta_offset, sign)")),
            (first_limits, "limits = 3", format!("{at}.limits: expected a table, got integer")),
            (first_limits, "limits = { effort = 9.0 }", format!("{at}.limits.velocity: missing field")),
            ("com = [0.0, 0.0, 0.0]", "friction = { viscous = 1.0, stiction = 1 }", format!("{at}.friction: unknown key 'stiction' (expected one of: viscous, coulomb)")),
            ("com = [0.0, 0.0, 0.0]", "friction = { viscous = true }", format!("{at}.friction.viscous: expected a number, got boolean")),
            ("com = [0.0, 0.0, 0.0]", "armature = 1979-05-27", format!("{at}.armature: expected a number, got datetime")),
            ("inertia = { ixx = 0.076, iyy = 0.165, izz = 0.089, ixy = 0.0002, ixz = -0.078, iyz = 0.0000882 }", "inertia = 1", format!("{at}.inertia: expected {{ ixx, iyy, izz, ixy, ixz, iyz }} or a 3x3 array")),
            ("com = [0.0, 0.0, 0.0]", "axis = [0, 0, 1]", format!("{at}: unknown key 'axis' (expected one of: name, joint, dh, mass, com, inertia, limits, friction, armature)")),
            ("convention = \"dh\"", "convention = \"urdf\"", format!("{at}: unknown key 'dh' (expected one of: name, joint, origin, axis, mass, com, inertia, limits, friction, armature)")),
            ("ixy = 0.0002,", "ixy = 0.0002, foo = 1,", format!("{at}.inertia: unknown key 'foo' (expected one of: ixx, iyy, izz, ixy, ixz, iyz)")),
            ("iyz = 0.0000882 }", "}", format!("{at}.inertia.iyz: missing field")),
            ("inertia = { ixx = 0.076, iyy = 0.165, izz = 0.089, ixy = 0.0002, ixz = -0.078, iyz = 0.0000882 }", "inertia = [[1, 0, 0], [0, 1], [0, 0, 1]]", format!("{at}.inertia[1]: expected 3 numbers, got 2")),
            ("inertia = { ixx = 0.076, iyy = 0.165, izz = 0.089, ixy = 0.0002, ixz = -0.078, iyz = 0.0000882 }", "inertia = [[1, 0, 0], [0, 1, 0]]", format!("{at}.inertia: expected {{ ixx, iyy, izz, ixy, ixz, iyz }} or a 3x3 array")),
            ("name = \"shoulder_link_1\"", "name = 3", "links[0].name: expected a string, got integer".into()),
            ("gravity = [0.0, 0.0, -9.81]", "wheels = 3", "model: unknown key 'wheels' (expected one of: name, convention, gravity, tool)".into()),
            ("gravity = [0.0, 0.0, -9.81]", "tool = {}", "model.tool: only for convention \"urdf\" (DH places the tool itself)".into()),
            ("name = \"paper\"", "name = [1]", "model.name: expected a string, got array".into()),
        ] {
            assert_eq!(paper_with(old, new).unwrap_err().0, want);
        }
        let head = "[model]\nname = \"x\"\nconvention = \"dh\"\n";
        let e = Model::from_toml_str(&format!("{head}[links]\n"))
            .unwrap_err()
            .0;
        assert_eq!(
            e,
            "links: expected an array of tables ([[links]]), got table"
        );
        let e = Model::from_toml_str(&format!("links = [1]\n{head}"))
            .unwrap_err()
            .0;
        assert!(e.starts_with("links[0]: expected a table"), "{e}");
        let e = Model::from_toml_str(head).unwrap_err().0;
        assert_eq!(e, "links: missing field");
        let e = Model::from_toml_str("links = []").unwrap_err().0;
        assert_eq!(e, "model: missing field");
        let e = Model::from_toml_str(&format!("links = []\nx = 1\n{head}"))
            .unwrap_err()
            .0;
        assert!(
            e.ends_with("unknown key 'x' (expected one of: model, links)"),
            "{e}"
        );
    }

    #[test]
    fn optional_keys_take_their_defaults() {
        let m = Model::from_toml_str(
            "[model]\nname = \"x\"\nconvention = \"dh\"\n[[links]]\nname = \"l\"\njoint = \"j\"\n\
             dh = { a = 1, alpha = 0, d = 0 }\nmass = 1\n\
             inertia = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\nlimits = { velocity = 1, effort = 1 }\n",
        )
        .unwrap();
        assert_eq!(m.gravity, [0.0, 0.0, -9.81]);
        let l = &m.links[0];
        let dh = Placement::Dh {
            a: 1.0,
            alpha: 0.0,
            d: 0.0,
            theta_offset: 0.0,
            sign: 1.0,
        };
        assert_eq!((l.placement, l.com, l.mass), (dh, [0.0; 3], 1.0));
        assert_eq!(
            (l.limits.lower, l.limits.upper),
            (f64::NEG_INFINITY, f64::INFINITY)
        );
        assert!(l.joint_dynamics.is_zero());
        let m = Model::from_toml_str(
            "[model]\nname = \"x\"\nconvention = \"urdf\"\ntool = {}\n[[links]]\nname = \"l\"\n\
             joint = \"j\"\norigin = {}\nmass = 1\ninertia = { ixx = 1, iyy = 1, izz = 1, ixy = 0, \
             ixz = 0, iyz = 0 }\nlimits = { velocity = 1, effort = 1 }\nfriction = { coulomb = 0.5 }\n",
        )
        .unwrap();
        let o = Placement::Origin {
            xyz: [0.0; 3],
            rpy: [0.0; 3],
            axis: [0.0, 0.0, 1.0],
        };
        assert_eq!(
            (m.links[0].placement, m.tool_origin),
            (o, Some(([0.0; 3], [0.0; 3])))
        );
        let jd = m.links[0].joint_dynamics;
        assert_eq!((jd.viscous, jd.coulomb, jd.armature), (0.0, 0.5, 0.0));
    }
}
