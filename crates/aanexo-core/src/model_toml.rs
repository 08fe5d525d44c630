//! The TOML model format (see [`crate::model`] for the schema): reading with errors that name the
//! field, and writing that reads back to the identical model.
//!
//! Reading is serde's, into the private structs below; [`read`] turns serde's error into one line
//! that names the field. What a valid model is (masses, inertias, limits) is
//! [`Model::new`]'s business.

use crate::model::{err, Convention, JointDynamics, Limits, Link, Model, ModelError, Placement};
use crate::spatial::{M3, V3};
use serde::de::{DeserializeOwned, IgnoredAny};
use serde::Deserialize;
use serde_path_to_error::Segment;
use std::fmt::Write;
use toml::{Table, Value};

// The schema. Every table rejects unknown keys; an optional key's default is given with it.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    model: Head,
    // Each link is read on its own, from the table as parsed, so that an error names its link.
    #[serde(rename = "links")]
    _links: Vec<IgnoredAny>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Head {
    name: String,
    convention: String,
    #[serde(default = "gravity")]
    gravity: V3,
    tool: Option<Origin>,
}

/// A link of a `convention = "dh"` model.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct DhLink {
    name: String,
    joint: String,
    dh: Dh,
    mass: f64,
    #[serde(default)]
    com: V3,
    inertia: Inertia,
    #[serde(with = "LimitsDef")]
    limits: Limits,
    #[serde(default, with = "FrictionDef")]
    friction: JointDynamics,
    #[serde(default)]
    armature: f64,
}

/// A link of a `convention = "urdf"` model.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct UrdfLink {
    name: String,
    joint: String,
    origin: Origin,
    #[serde(default = "z_axis")]
    axis: V3,
    mass: f64,
    #[serde(default)]
    com: V3,
    inertia: Inertia,
    #[serde(with = "LimitsDef")]
    limits: Limits,
    #[serde(default, with = "FrictionDef")]
    friction: JointDynamics,
    #[serde(default)]
    armature: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Dh {
    a: f64,
    alpha: f64,
    d: f64,
    #[serde(default)]
    theta_offset: f64,
    #[serde(default = "one")]
    sign: f64,
}

#[derive(Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Origin {
    xyz: V3,
    rpy: V3,
}

#[derive(Deserialize)]
#[serde(remote = "Limits", deny_unknown_fields)]
struct LimitsDef {
    #[serde(default = "neg_inf")]
    lower: f64,
    #[serde(default = "inf")]
    upper: f64,
    velocity: f64,
    effort: f64,
}

/// The `friction` table; the armature is the link's own key.
#[derive(Deserialize)]
#[serde(remote = "JointDynamics", deny_unknown_fields)]
struct FrictionDef {
    #[serde(default)]
    viscous: f64,
    #[serde(default)]
    coulomb: f64,
    #[serde(skip)]
    armature: f64,
}

/// An inertia given as `{ixx, iyy, izz, ixy, ixz, iyz}` or as a 3×3 array of rows.
#[derive(Deserialize)]
#[serde(untagged)]
enum Inertia {
    Six(Six),
    Rows(M3),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Six {
    ixx: f64,
    iyy: f64,
    izz: f64,
    ixy: f64,
    ixz: f64,
    iyz: f64,
}

fn gravity() -> V3 {
    [0.0, 0.0, -9.81]
}
fn z_axis() -> V3 {
    [0.0, 0.0, 1.0]
}
fn one() -> f64 {
    1.0
}
fn inf() -> f64 {
    f64::INFINITY
}
fn neg_inf() -> f64 {
    f64::NEG_INFINITY
}

impl Inertia {
    fn matrix(self) -> M3 {
        match self {
            Inertia::Six(i) => [
                [i.ixx, i.ixy, i.ixz],
                [i.ixy, i.iyy, i.iyz],
                [i.ixz, i.iyz, i.izz],
            ],
            Inertia::Rows(rows) => rows,
        }
    }
}

impl From<DhLink> for Link {
    fn from(l: DhLink) -> Link {
        let dh = l.dh;
        Link {
            name: l.name,
            joint: l.joint,
            placement: Placement::Dh {
                a: dh.a,
                alpha: dh.alpha,
                d: dh.d,
                theta_offset: dh.theta_offset,
                sign: dh.sign,
            },
            mass: l.mass,
            com: l.com,
            inertia: l.inertia.matrix(),
            limits: l.limits,
            joint_dynamics: JointDynamics {
                armature: l.armature,
                ..l.friction
            },
        }
    }
}

impl From<UrdfLink> for Link {
    fn from(l: UrdfLink) -> Link {
        Link {
            name: l.name,
            joint: l.joint,
            placement: Placement::Origin {
                xyz: l.origin.xyz,
                rpy: l.origin.rpy,
                axis: l.axis,
            },
            mass: l.mass,
            com: l.com,
            inertia: l.inertia.matrix(),
            limits: l.limits,
            joint_dynamics: JointDynamics {
                armature: l.armature,
                ..l.friction
            },
        }
    }
}

/// Deserialize `value`, found at `at` ("" for the file), as a `T`; serde's error becomes one line
/// that names the field, e.g. `links[3] (forearm).mass: expected a number, got string`.
fn read<T: DeserializeOwned>(value: &Value, at: &str) -> Result<T, ModelError> {
    serde_path_to_error::deserialize(value.clone()).map_err(|e| {
        let msg = e.inner().message();
        let unknown = between(msg, "unknown field `", "`");
        // Walk to the value the error is about: its place in the file and what is there.
        let mut path: Vec<&Segment> = e.path().iter().collect();
        if matches!(path.last(), Some(Segment::Map { key }) if Some(key.as_str()) == unknown) {
            path.pop(); // the unknown key itself: the error is about the table that has it
        }
        let (mut place, mut found) = (at.to_string(), Some(value));
        for segment in path {
            match segment {
                Segment::Map { key } => {
                    place = join(&place, key);
                    found = found.and_then(|v| v.get(key));
                }
                Segment::Seq { index } => {
                    place = format!("{place}[{index}]");
                    found = found.and_then(|v| v.get(index));
                }
                _ => {}
            }
        }
        if let Some(field) = between(msg, "missing field `", "`") {
            return ModelError(format!("{}: missing field", join(&place, field)));
        }
        let expected = msg.rsplit_once(", expected ").map(|(_, x)| x);
        let what = match (unknown, expected, found) {
            (Some(key), Some(keys), _) => format!(
                "unknown key '{key}' (expected one of: {})",
                keys.trim_start_matches("one of ")
                    .replace("` or `", ", ")
                    .replace('`', "")
            ),
            _ if msg.contains("untagged enum Inertia") => {
                // serde only says that neither form fits: read it again as the form it looks like.
                let again = match found {
                    Some(v @ Value::Table(_)) => read::<Six>(v, &place).err(),
                    Some(v @ Value::Array(rows)) if rows.len() == 3 => read::<M3>(v, &place).err(),
                    _ => None,
                };
                match again {
                    Some(e) => return e,
                    None => "expected { ixx, iyy, izz, ixy, ixz, iyz } or a 3x3 array".into(),
                }
            }
            (_, Some(x), Some(Value::Array(a))) if x.contains("array") => {
                format!("expected 3 numbers, got {}", a.len())
            }
            (_, Some(x), Some(v)) => {
                let x = match x {
                    "f64" => "a number",
                    "a sequence" => "an array of tables ([[links]])",
                    x if x.contains("array") => "an array of 3 numbers",
                    x if x.starts_with("struct ") => "a table",
                    x => x,
                };
                format!("expected {x}, got {}", v.type_str())
            }
            _ => msg.to_string(),
        };
        ModelError(if place.is_empty() {
            what
        } else {
            format!("{place}: {what}")
        })
    })
}

/// `at.key`, or `key` at the top of the file.
fn join(at: &str, key: &str) -> String {
    if at.is_empty() {
        key.to_string()
    } else {
        format!("{at}.{key}")
    }
}

/// The text between `start` (at the beginning of `s`) and the next `end`.
fn between<'a>(s: &'a str, start: &str, end: &str) -> Option<&'a str> {
    s.strip_prefix(start)?.split(end).next()
}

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
        let root = Value::Table(root);
        let head = read::<File>(&root, "")?.model;
        let convention = match head.convention.as_str() {
            "dh" => Convention::Dh,
            "urdf" => Convention::Urdf,
            other => {
                return err(format!(
                    "model.convention: expected \"dh\" or \"urdf\", got \"{other}\""
                ))
            }
        };
        let tool_origin = match (convention, head.tool) {
            (_, None) => None,
            (Convention::Dh, Some(_)) => {
                return err("model.tool: only for convention \"urdf\" (DH places the tool itself)")
            }
            (Convention::Urdf, Some(Origin { xyz, rpy })) => Some((xyz, rpy)),
        };
        let rows = root
            .get("links")
            .and_then(Value::as_array)
            .into_iter()
            .flatten();
        let links = rows
            .enumerate()
            .map(|(i, row)| {
                let at = match row.get("name").and_then(Value::as_str) {
                    Some(name) => format!("links[{i}] ({name})"),
                    None => format!("links[{i}]"),
                };
                match convention {
                    Convention::Dh => read::<DhLink>(row, &at).map(Link::from),
                    Convention::Urdf => read::<UrdfLink>(row, &at).map(Link::from),
                }
            })
            .collect::<Result<_, _>>()?;
        Model::new(head.name, convention, head.gravity, links, tool_origin)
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
