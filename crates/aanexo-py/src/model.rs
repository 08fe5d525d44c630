//! Bindings of the robot model and the dynamics algorithms (aanexo-core `model`, `dynamics`).

use super::{same_class, square, vector, ModelError};
use aanexo_core::dynamics as dyn_;
use aanexo_core::{Data, Model};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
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
