//! Bindings of the robot model and the dynamics algorithms (aanexo-core `model`, `dynamics`).

use super::{same_class, square, vector, ModelError};
use aanexo_core::dynamics as dyn_;
use aanexo_core::model::JointDynamics;
use aanexo_core::{Data, Model};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyAny;

fn wrench(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<[f64; 6]>> {
    match obj {
        None => Ok(None),
        Some(o) if o.is_none() => Ok(None),
        Some(o) => {
            let a = vector(o, "f_tip", 6)?;
            let mut w = [0.0; 6];
            w.copy_from_slice(a.slice());
            Ok(Some(w))
        }
    }
}

/// A joint-space argument of one state (n,) or N states (N, n), flattened row-major, after its
/// shape and values are checked: one state on the stack ([`vector`]), many copied once.
// The one-state variant is the hot path and lives on the stack on purpose.
#[allow(clippy::large_enum_variant)]
enum States {
    One(super::Arg),
    Many(Vec<f64>),
}

impl States {
    fn slice(&self) -> &[f64] {
        match self {
            States::One(a) => a.slice(),
            States::Many(v) => v,
        }
    }
}

fn states(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<States> {
    if obj.cast::<PyArray1<f64>>().is_ok() {
        return Ok(States::One(vector(obj, name, n)?));
    }
    let np = obj.py().import("numpy")?;
    let arr = np
        .call_method1("ascontiguousarray", (obj, "float64"))
        .map_err(|_| PyValueError::new_err(format!("{name}: expected an array of numbers")))?;
    let shape: Vec<usize> = arr.getattr("shape")?.extract()?;
    match shape.as_slice() {
        [m] if *m == n => return Ok(States::One(vector(&arr, name, n)?)),
        [_, m] if *m == n => {}
        _ => {
            return Err(PyValueError::new_err(format!(
                "{name}: expected shape ({n},) or (N, {n}), got {}",
                super::shape_str(&shape)
            )))
        }
    }
    let arr = arr.cast_into::<PyArray2<f64>>()?;
    // SAFETY: a contiguous array made just above, read while the GIL is held.
    let v = unsafe { arr.as_slice() }
        .map_err(|_| PyValueError::new_err(format!("{name}: must be contiguous")))?
        .to_vec();
    if v.iter().any(|x| !x.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: contains NaN or infinity"
        )));
    }
    Ok(States::Many(v))
}

/// The number of states three [`states`] arguments of `n` joints share.
fn same_rows(n: usize, a: &[f64], b: &[f64], c: &[f64]) -> PyResult<usize> {
    if a.len() != b.len() || a.len() != c.len() {
        return Err(PyValueError::new_err(format!(
            "q, qd, qdd: need the same number of states, got {}, {} and {} values",
            a.len(),
            b.len(),
            c.len()
        )));
    }
    Ok(a.len() / n)
}

/// The rigid-body model of a serial revolute chain and its dynamics (aanexo-core).
#[pyclass(subclass, module = "aanexo._core", name = "Model")]
pub(crate) struct PyModel {
    pub(crate) model: Model,
    pub(crate) data: Data,
}

#[pymethods]
impl PyModel {
    /// Build from model text: `format` is "toml" or "urdf".
    #[new]
    #[pyo3(signature = (text, format = "toml"))]
    fn new(text: &str, format: &str) -> PyResult<Self> {
        let model = match format {
            "toml" => Model::from_toml_str(text),
            "urdf" => Model::from_urdf_str(text),
            other => {
                return Err(PyValueError::new_err(format!(
                    "format: expected 'toml' or 'urdf', got '{other}'"
                )))
            }
        }
        .map_err(|e| ModelError::new_err(e.0))?;
        let data = Data::new(&model);
        Ok(PyModel { model, data })
    }

    /// Number of joints.
    #[getter]
    fn dof(&self) -> usize {
        self.model.dof()
    }

    /// The model's name.
    #[getter]
    fn name(&self) -> String {
        self.model.name.clone()
    }

    /// "dh" or "urdf": how the model states its kinematics.
    #[getter]
    fn convention(&self) -> &'static str {
        self.model.convention.as_str()
    }

    /// Gravity in the base frame, m/s².
    #[getter]
    fn gravity_vector<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.model.gravity)
    }

    #[getter]
    fn link_names(&self) -> Vec<String> {
        self.model.links.iter().map(|l| l.name.clone()).collect()
    }

    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.links.iter().map(|l| l.joint.clone()).collect()
    }

    /// Link masses, kg.
    #[getter]
    fn masses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let m: Vec<f64> = self.model.links.iter().map(|l| l.mass).collect();
        m.into_pyarray(py)
    }

    /// Per-joint limits as a (n, 4) array: lower, upper (rad), velocity (rad/s), effort (N·m).
    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let n = self.model.dof();
        let mut v = Vec::with_capacity(4 * n);
        for l in &self.model.links {
            let x = &l.limits;
            v.extend_from_slice(&[x.lower, x.upper, x.velocity, x.effort]);
        }
        Array2::from_shape_vec((n, 4), v)
            .expect("n × 4")
            .into_pyarray(py)
    }

    /// Warnings found while validating (errors stop construction instead).
    fn validate(&self) -> Vec<String> {
        self.model.warnings().to_vec()
    }

    fn to_toml_string(&self) -> String {
        self.model.to_toml_string()
    }

    fn to_urdf_string(&self) -> String {
        self.model.to_urdf_string()
    }

    /// A copy (of the same Python class) with link masses multiplied by `mass` and rotational
    /// inertias by `inertia` (one factor per link each).
    fn scaled<'py>(
        slf: &Bound<'py, Self>,
        mass: Vec<f64>,
        inertia: Vec<f64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let derived = slf.borrow().model.scaled(&mass, &inertia);
        same_class(slf, derived)
    }

    /// A copy (of the same Python class) with a point mass (kg) on link `link` (0-based) at
    /// `com` (m, in the link's stated frame).
    fn with_point_mass<'py>(
        slf: &Bound<'py, Self>,
        link: usize,
        mass: f64,
        com: [f64; 3],
    ) -> PyResult<Bound<'py, PyAny>> {
        let derived = slf.borrow().model.with_point_mass(link, mass, com);
        same_class(slf, derived)
    }

    /// The inertial parameters π, ten per body in joint order: [m, m·cx, m·cy, m·cz, Ixx, Ixy,
    /// Iyy, Ixz, Iyz, Izz], the inertia about the link frame's origin, in the link frame
    /// (Pinocchio's convention), shape (10n,).
    fn dynamic_parameters<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.model.dynamic_parameters())
    }

    /// The joint parameters, three per joint in joint order: [viscous, Coulomb, armature],
    /// shape (3n,).
    fn joint_parameters<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.model.joint_parameters())
    }

    /// A copy (of the same Python class) with other inertial parameters (10n, as
    /// `dynamic_parameters`) and, if given, joint parameters (3n, as `joint_parameters`).
    #[pyo3(signature = (pi, joint = None))]
    fn with_parameters<'py>(
        slf: &Bound<'py, Self>,
        pi: Vec<f64>,
        joint: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let derived = slf.borrow().model.with_parameters(&pi, joint.as_deref());
        same_class(slf, derived)
    }

    /// The regressor Y with τ_rigid = Y π (`dynamic_parameters`): for one state (arrays of n)
    /// shape (n, 10n); for N states (arrays of shape (N, n)) the N blocks stacked, (N·n, 10n).
    fn regressor<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.model.dof();
        let (q, qd, qdd) = (
            states(q, "q", n)?,
            states(qd, "qd", n)?,
            states(qdd, "qdd", n)?,
        );
        let (q, qd, qdd) = (q.slice(), qd.slice(), qdd.slice());
        let rows = same_rows(n, q, qd, qdd)?;
        let cols = 10 * n;
        // SAFETY: a new C-contiguous array, filled completely before it is handed to Python.
        let out = unsafe { PyArray2::<f64>::new(py, [rows * n, cols], false) };
        let flat = unsafe { out.as_slice_mut() }.expect("contiguous");
        for k in 0..rows {
            let at = k * n..(k + 1) * n;
            let y = dyn_::regressor(
                &self.model,
                &mut self.data,
                &q[at.clone()],
                &qd[at.clone()],
                &qdd[at],
            );
            flat[k * n * cols..(k + 1) * n * cols].copy_from_slice(y);
        }
        Ok(out)
    }

    /// The joint parameters' regressor (`joint_parameters`): row j has q̇_j, tanh(q̇_j/ε) and
    /// q̈_j in columns 3j, 3j+1, 3j+2; shapes as `regressor`, (n, 3n) or (N·n, 3n).
    fn joint_regressor<'py>(
        &self,
        py: Python<'py>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.model.dof();
        let (qd, qdd) = (states(qd, "qd", n)?, states(qdd, "qdd", n)?);
        let (qd, qdd) = (qd.slice(), qdd.slice());
        let rows = same_rows(n, qd, qd, qdd)?;
        let mut out = Array2::<f64>::zeros((rows * n, 3 * n));
        for k in 0..rows {
            for j in 0..n {
                let r = JointDynamics::regressor(qd[k * n + j], qdd[k * n + j]);
                for (c, v) in r.iter().enumerate() {
                    out[[k * n + j, 3 * j + c]] = *v;
                }
            }
        }
        Ok(out.into_pyarray(py))
    }

    /// Inverse dynamics τ = M q̈ + C q̇ + g + Jᵀ F_tip.
    #[pyo3(signature = (q, qd, qdd, f_tip = None))]
    fn rnea<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        qdd: &Bound<'py, PyAny>,
        f_tip: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.model.dof();
        let (q, qd, qdd) = (
            vector(q, "q", n)?,
            vector(qd, "qd", n)?,
            vector(qdd, "qdd", n)?,
        );
        let w = wrench(f_tip)?;
        let t = dyn_::rnea(
            &self.model,
            &mut self.data,
            q.slice(),
            qd.slice(),
            qdd.slice(),
            w.as_ref(),
        );
        Ok(PyArray1::from_slice(py, t))
    }

    /// h(q) = g(q) + J(q)ᵀ F_tip.
    #[pyo3(signature = (q, f_tip = None))]
    fn gravity<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        f_tip: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = vector(q, "q", self.model.dof())?;
        let w = wrench(f_tip)?;
        let t = dyn_::gravity(&self.model, &mut self.data, q.slice(), w.as_ref());
        Ok(PyArray1::from_slice(py, t))
    }

    /// The mass matrix M(q), shape (n, n).
    fn mass_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.model.dof();
        let q = vector(q, "q", n)?;
        let m = dyn_::mass_matrix(&self.model, &mut self.data, q.slice());
        Ok(square(py, n, m))
    }

    /// The Coriolis matrix C(q, q̇) of Echeandia & Wensing, shape (n, n).
    fn coriolis_matrix<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.model.dof();
        let (q, qd) = (vector(q, "q", n)?, vector(qd, "qd", n)?);
        let c = dyn_::coriolis_matrix(&self.model, &mut self.data, q.slice(), qd.slice());
        Ok(square(py, n, c))
    }

    /// Joint accelerations q̈ = M⁻¹ (τ − C q̇ − h).
    #[pyo3(signature = (q, qd, tau, f_tip = None))]
    fn forward_dynamics<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
        f_tip: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let n = self.model.dof();
        let (q, qd, tau) = (
            vector(q, "q", n)?,
            vector(qd, "qd", n)?,
            vector(tau, "tau", n)?,
        );
        let w = wrench(f_tip)?;
        let a = dyn_::forward_dynamics(
            &self.model,
            &mut self.data,
            q.slice(),
            qd.slice(),
            tau.slice(),
            w.as_ref(),
        );
        Ok(PyArray1::from_slice(py, a))
    }

    /// (M, C, g) in one pass, for a controller tick.
    #[allow(clippy::type_complexity)]
    fn controller_terms<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
    )> {
        let n = self.model.dof();
        let (q, qd) = (vector(q, "q", n)?, vector(qd, "qd", n)?);
        let (m, c, g) = dyn_::controller_terms(&self.model, &mut self.data, q.slice(), qd.slice());
        Ok((
            square(py, n, m),
            square(py, n, c),
            PyArray1::from_slice(py, g),
        ))
    }

    /// The end-effector pose in the base frame at q, as a 4×4 homogeneous matrix.
    fn tool_pose<'py>(
        &self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = vector(q, "q", self.model.dof())?;
        let t = dyn_::tool_pose(&self.model, q.slice());
        let mut h = vec![0.0; 16];
        for i in 0..3 {
            for j in 0..3 {
                h[i * 4 + j] = t.r[i][j];
            }
            h[i * 4 + 3] = t.p[i];
        }
        h[15] = 1.0;
        Ok(square(py, 4, &h))
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(name={:?}, dof={}, convention={:?})",
            self.model.name,
            self.model.dof(),
            self.model.convention.as_str()
        )
    }
}
