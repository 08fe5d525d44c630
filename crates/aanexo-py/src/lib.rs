//! PyO3 bindings of aanexo-core, as the module `aanexo._core`. No logic lives here: arguments are
//! checked and converted, the core is called, and numpy arrays are returned.

use aanexo_core::control::{AanConfig, AanController, SlidingMode, SmcParams, Trajectory};
use aanexo_core::dynamics as dyn_;
use aanexo_core::emg::{EffortConfig, EffortEstimator, EffortSample, MuscleEffort, QualityMonitor};
use aanexo_core::fuzzy::{FuzzySystem, Variable, Workspace};
use aanexo_core::sim::{ClosedLoop, Disturbance, HumanTorque, Plant};
use aanexo_core::{Data, Model};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyAny;

mod hw;

create_exception!(
    _core,
    FisError,
    PyValueError,
    "A fuzzy system or .fis file that cannot be used; the message names the line or part."
);

create_exception!(
    _core,
    ModelError,
    PyValueError,
    "A model file or description that cannot be used; the message names the field."
);

const MAX_DOF: usize = aanexo_core::model::MAX_DOF;

/// A joint-space vector argument copied onto the stack after its shape and values are checked.
struct Arg {
    buf: [f64; MAX_DOF],
    n: usize,
}

impl Arg {
    fn slice(&self) -> &[f64] {
        &self.buf[..self.n]
    }
}

fn vector(obj: &Bound<'_, PyAny>, name: &str, n: usize) -> PyResult<Arg> {
    let mut buf = [0.0; MAX_DOF];
    if let Ok(arr) = obj.cast::<PyArray1<f64>>() {
        let len = arr.len();
        if len != n {
            return Err(PyValueError::new_err(format!(
                "{name}: expected shape ({n},), got ({len},)"
            )));
        }
        // SAFETY: the GIL is held and the values are copied out at once, before any Python code
        // can run and mutate the array; strided arrays take the element-wise path.
        match unsafe { arr.as_slice() } {
            Ok(s) => buf[..n].copy_from_slice(s),
            Err(_) => {
                let view = unsafe { arr.as_array() };
                for (b, v) in buf.iter_mut().zip(view.iter()) {
                    *b = *v;
                }
            }
        }
    } else {
        // Lists, tuples, integer or float32 arrays, higher-dimensional arrays: via numpy.
        let np = obj.py().import("numpy")?;
        let arr = np.call_method1("asarray", (obj, "float64")).map_err(|_| {
            PyTypeError::new_err(format!("{name}: expected an array of {n} numbers"))
        })?;
        let shape: Vec<usize> = arr.getattr("shape")?.extract()?;
        if shape != [n] {
            return Err(PyValueError::new_err(format!(
                "{name}: expected shape ({n},), got {}",
                shape_str(&shape)
            )));
        }
        let v: Vec<f64> = arr.extract()?;
        buf[..n].copy_from_slice(&v);
    }
    if buf[..n].iter().any(|v| !v.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "{name}: contains NaN or infinity: {:?}",
            &buf[..n]
        )));
    }
    Ok(Arg { buf, n })
}

fn shape_str(shape: &[usize]) -> String {
    match shape {
        [a] => format!("({a},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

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

fn square<'py>(py: Python<'py>, n: usize, m: &[f64]) -> Bound<'py, PyArray2<f64>> {
    // SAFETY: a new C-contiguous array, filled completely before it is handed to Python.
    unsafe {
        let arr = PyArray2::<f64>::new(py, [n, n], false);
        arr.as_slice_mut().expect("contiguous").copy_from_slice(m);
        arr
    }
}

/// A model derived from `slf`'s, as an object of `slf`'s Python class (so `aanexo.Model`
/// methods return `aanexo.Model`s); it goes through TOML, which reads back exactly.
fn same_class<'py>(
    slf: &Bound<'py, PyModel>,
    derived: Result<Model, aanexo_core::ModelError>,
) -> PyResult<Bound<'py, PyAny>> {
    let text = derived
        .map_err(|e| PyValueError::new_err(e.0))?
        .to_toml_string();
    slf.get_type().call1((text, "toml"))
}

/// The rigid-body model of a serial revolute chain and its dynamics (aanexo-core).
#[pyclass(subclass, module = "aanexo._core", name = "Model")]
struct PyModel {
    model: Model,
    data: Data,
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

/// Three (m, n) arrays returned together.
type Triple<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// Two arrays returned together.
type Pair<'py, A, B> = (Bound<'py, A>, Bound<'py, B>);

type VarTuple = (String, (f64, f64), Vec<(String, String, Vec<f64>)>);

/// A fuzzy inference system (Mamdani or Sugeno) with MATLAB's semantics (aanexo-core).
#[pyclass(subclass, module = "aanexo._core", name = "FuzzySystem")]
struct PyFis {
    fis: FuzzySystem,
    ws: Workspace,
}

fn var_tuples(vars: &[Variable]) -> Vec<VarTuple> {
    vars.iter()
        .map(|v| {
            let mfs = v
                .mfs
                .iter()
                .map(|m| (m.name.clone(), m.kind.name().to_string(), m.params.clone()))
                .collect();
            (v.name.clone(), (v.range[0], v.range[1]), mfs)
        })
        .collect()
}

#[pymethods]
impl PyFis {
    /// Build from `.fis` text.
    #[new]
    fn new(text: &str) -> PyResult<Self> {
        let fis = FuzzySystem::from_fis_str(text).map_err(FisError::new_err)?;
        let ws = fis.workspace();
        Ok(PyFis { fis, ws })
    }

    fn to_fis_string(&self) -> String {
        self.fis.to_fis_string()
    }

    #[getter]
    fn name(&self) -> String {
        self.fis.spec().name.clone()
    }

    /// "mamdani" or "sugeno".
    #[getter]
    fn kind(&self) -> &'static str {
        self.fis.spec().kind.name()
    }

    /// The methods: and, or, implication, aggregation, defuzzification.
    #[getter]
    fn methods(
        &self,
    ) -> (
        &'static str,
        &'static str,
        &'static str,
        &'static str,
        &'static str,
    ) {
        let s = self.fis.spec();
        (
            s.and_method.name(),
            s.or_method.name(),
            s.imp_method.name(),
            s.agg_method.name(),
            s.defuzz.name(),
        )
    }

    /// Points at which Mamdani output sets are sampled (MATLAB's NumSamplePoints, default 101).
    #[getter]
    fn num_samples(&self) -> usize {
        self.fis.spec().num_samples
    }

    #[getter]
    fn n_inputs(&self) -> usize {
        self.fis.n_inputs()
    }

    #[getter]
    fn n_outputs(&self) -> usize {
        self.fis.n_outputs()
    }

    fn _inputs(&self) -> Vec<VarTuple> {
        var_tuples(&self.fis.spec().inputs)
    }

    fn _outputs(&self) -> Vec<VarTuple> {
        var_tuples(&self.fis.spec().outputs)
    }

    fn _rules(&self) -> Vec<(Vec<i32>, Vec<i32>, f64, bool)> {
        self.fis
            .spec()
            .rules
            .iter()
            .map(|r| (r.antecedent.clone(), r.consequent.clone(), r.weight, r.and))
            .collect()
    }

    /// Evaluate the rows of a C-contiguous float64 array of shape (m, n_inputs): returns the
    /// outputs (m, n_outputs) and the flag bits (m,).
    fn _evaluate_rows<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyArray2<f64>>,
    ) -> PyResult<Pair<'py, PyArray2<f64>, PyArray1<u32>>> {
        let (ni, no) = (self.fis.n_inputs(), self.fis.n_outputs());
        let shape = x.shape();
        if shape.len() != 2 || shape[1] != ni {
            return Err(PyValueError::new_err(format!(
                "x: expected shape (m, {ni}), got {}",
                shape_str(shape)
            )));
        }
        let m = shape[0];
        // SAFETY: read while the GIL is held; nothing else runs meanwhile.
        let xs = unsafe { x.as_slice() }
            .map_err(|_| PyValueError::new_err("x: must be C-contiguous"))?;
        let out = unsafe { PyArray2::<f64>::new(py, [m, no], false) };
        let flags = unsafe { PyArray1::<u32>::new(py, [m], false) };
        {
            let o = unsafe { out.as_slice_mut() }.expect("contiguous");
            let f = unsafe { flags.as_slice_mut() }.expect("contiguous");
            for r in 0..m {
                f[r] = self.fis.evaluate(
                    &xs[r * ni..(r + 1) * ni],
                    &mut o[r * no..(r + 1) * no],
                    &mut self.ws,
                );
            }
        }
        Ok((out, flags))
    }

    /// Membership values of one MF of an input (`output=False`) or output variable at `x`.
    #[pyo3(signature = (variable, mf, x, output = false))]
    fn _mf_values<'py>(
        &self,
        py: Python<'py>,
        variable: usize,
        mf: usize,
        x: Vec<f64>,
        output: bool,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let spec = self.fis.spec();
        let vars = if output { &spec.outputs } else { &spec.inputs };
        let f = vars
            .get(variable)
            .and_then(|v| v.mfs.get(mf))
            .ok_or_else(|| PyValueError::new_err(format!("no MF {mf} on variable {variable}")))?;
        if f.kind.is_sugeno_output() {
            return Err(PyValueError::new_err(format!(
                "'{}' is a Sugeno output function of the inputs, not a membership function",
                f.kind
            )));
        }
        let y: Vec<f64> = x.iter().map(|&v| f.eval(v)).collect();
        Ok(y.into_pyarray(py))
    }

    /// The aggregated output set of a Mamdani system at `x`: (points, membership).
    #[pyo3(signature = (x, output = 0))]
    fn _aggregate<'py>(
        &self,
        py: Python<'py>,
        x: Vec<f64>,
        output: usize,
    ) -> PyResult<Pair<'py, PyArray1<f64>, PyArray1<f64>>> {
        if x.len() != self.fis.n_inputs() || output >= self.fis.n_outputs() {
            return Err(PyValueError::new_err("x or output out of range"));
        }
        let (xs, mu) = self
            .fis
            .aggregate(&x, output)
            .ok_or_else(|| PyValueError::new_err("only Mamdani systems have output sets"))?;
        Ok((xs.into_pyarray(py), mu.into_pyarray(py)))
    }

    fn __repr__(&self) -> String {
        let s = self.fis.spec();
        format!(
            "FuzzySystem(name={:?}, type={:?}, inputs={}, outputs={}, rules={})",
            s.name,
            s.kind.name(),
            s.inputs.len(),
            s.outputs.len(),
            s.rules.len()
        )
    }
}

fn f64_slice<'a>(x: &'a Bound<'_, PyArray1<f64>>, name: &str) -> PyResult<&'a [f64]> {
    // SAFETY: read while the GIL is held and before any Python code runs.
    unsafe { x.as_slice() }
        .map_err(|_| PyValueError::new_err(format!("{name}: must be contiguous")))
}

/// The causal sEMG effort pipeline of one channel (aanexo-core `emg::MuscleEffort`).
#[pyclass(module = "aanexo._core", name = "EffortPipeline")]
struct PyEffort {
    inner: MuscleEffort,
}

type EffortArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<u32>>,
);

fn sos_rows(sos: Vec<Vec<f64>>) -> PyResult<Vec<[f64; 6]>> {
    sos.into_iter()
        .map(|r| {
            <[f64; 6]>::try_from(r.as_slice())
                .map_err(|_| PyValueError::new_err("sos: each section needs 6 coefficients"))
        })
        .collect()
}

/// Run `step` over the samples, writing the pipeline's arrays.
fn collect_effort<'py>(
    py: Python<'py>,
    n: usize,
    mut step: impl FnMut(usize) -> EffortSample,
) -> EffortArrays<'py> {
    // SAFETY: new C-contiguous arrays, every element written below before Python sees them.
    unsafe {
        let new = || PyArray1::<f64>::new(py, [n], false);
        let (f, r, b, a) = (new(), new(), new(), new());
        let c = PyArray1::<bool>::new(py, [n], false);
        let q = PyArray1::<u32>::new(py, [n], false);
        {
            let (fs, rs) = (f.as_slice_mut().unwrap(), r.as_slice_mut().unwrap());
            let (bs, als) = (b.as_slice_mut().unwrap(), a.as_slice_mut().unwrap());
            let (cs, qs) = (c.as_slice_mut().unwrap(), q.as_slice_mut().unwrap());
            for k in 0..n {
                let s = step(k);
                fs[k] = s.filtered;
                rs[k] = s.rms;
                bs[k] = s.beta;
                als[k] = s.alpha;
                cs[k] = s.calibrating;
                qs[k] = s.quality;
            }
        }
        (f, r, b, a, c, q)
    }
}

#[pymethods]
impl PyEffort {
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (fs, sos, window, calibration, rails, flat_samples, flat_tol, gap_factor, holdoff))]
    fn new(
        fs: f64,
        sos: Vec<Vec<f64>>,
        window: usize,
        calibration: usize,
        rails: Option<(f64, f64)>,
        flat_samples: usize,
        flat_tol: f64,
        gap_factor: f64,
        holdoff: usize,
    ) -> PyResult<Self> {
        let cfg = EffortConfig {
            fs,
            window,
            calibration,
            rails,
            flat_samples,
            flat_tol,
            gap_factor,
            holdoff,
        };
        cfg.validate().map_err(PyValueError::new_err)?;
        let inner = MuscleEffort::new(cfg, &sos_rows(sos)?).map_err(PyValueError::new_err)?;
        Ok(PyEffort { inner })
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Push raw samples (and optional timestamps): (filtered, rms, beta, alpha, calibrating,
    /// quality) for each.
    #[pyo3(signature = (x, t = None))]
    fn push<'py>(
        &mut self,
        py: Python<'py>,
        x: &Bound<'py, PyArray1<f64>>,
        t: Option<&Bound<'py, PyArray1<f64>>>,
    ) -> PyResult<EffortArrays<'py>> {
        let xs = f64_slice(x, "samples")?;
        let ts = match t {
            Some(t) => Some(f64_slice(t, "timestamps")?),
            None => None,
        };
        if let Some(ts) = ts {
            if ts.len() != xs.len() {
                return Err(PyValueError::new_err(format!(
                    "timestamps: expected {} values, got {}",
                    xs.len(),
                    ts.len()
                )));
            }
        }
        let inner = &mut self.inner;
        Ok(collect_effort(py, xs.len(), |k| {
            inner.push(xs[k], ts.map(|t| t[k]))
        }))
    }

    /// The checks alone, from a fresh state: (values to filter, quality bits).
    #[pyo3(signature = (x, t = None))]
    fn check<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyArray1<f64>>,
        t: Option<&Bound<'py, PyArray1<f64>>>,
    ) -> PyResult<Pair<'py, PyArray1<f64>, PyArray1<u32>>> {
        let xs = f64_slice(x, "samples")?;
        let ts = match t {
            Some(t) => Some(f64_slice(t, "timestamps")?),
            None => None,
        };
        let mut mon = QualityMonitor::new(self.inner.config());
        let (mut c, mut q) = (Vec::with_capacity(xs.len()), Vec::with_capacity(xs.len()));
        for k in 0..xs.len() {
            let (v, f) = mon.step(xs[k], ts.map(|t| t[k]));
            c.push(v);
            q.push(f);
        }
        Ok((c.into_pyarray(py), q.into_pyarray(py)))
    }

    /// RMS, β and α from an already filtered signal and its raw quality bits, from a fresh state.
    fn estimate<'py>(
        &self,
        py: Python<'py>,
        filtered: &Bound<'py, PyArray1<f64>>,
        quality: Vec<u32>,
    ) -> PyResult<EffortArrays<'py>> {
        let xs = f64_slice(filtered, "filtered")?;
        if quality.len() != xs.len() {
            return Err(PyValueError::new_err("quality: one value per sample"));
        }
        let mut est = EffortEstimator::new(self.inner.config());
        Ok(collect_effort(py, xs.len(), |k| {
            est.step(xs[k], quality[k])
        }))
    }
}

/// A trapezoidal-velocity trajectory through joint-space waypoints (aanexo-core).
#[pyclass(module = "aanexo._core", name = "Trajectory", subclass)]
struct PyTrajectory {
    inner: Trajectory,
}

#[pymethods]
impl PyTrajectory {
    #[new]
    #[pyo3(signature = (waypoints, v_max, a_max, dwell = 0.0, repeats = 1))]
    fn new(
        waypoints: Vec<Vec<f64>>,
        v_max: Vec<f64>,
        a_max: Vec<f64>,
        dwell: f64,
        repeats: usize,
    ) -> PyResult<Self> {
        let inner = Trajectory::new(&waypoints, &v_max, &a_max, dwell, repeats)
            .map_err(PyValueError::new_err)?;
        Ok(PyTrajectory { inner })
    }

    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }

    /// When the last move (and its dwell) ends, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.duration()
    }

    /// (q, qd, qdd) at the times `t`, each of shape (len(t), dof).
    fn _sample<'py>(
        &self,
        py: Python<'py>,
        t: &Bound<'py, PyArray1<f64>>,
    ) -> PyResult<Triple<'py>> {
        let ts = f64_slice(t, "t")?;
        let n = self.inner.dof();
        let m = ts.len();
        let (mut q, mut qd, mut qdd) = (vec![0.0; m * n], vec![0.0; m * n], vec![0.0; m * n]);
        for (k, &tk) in ts.iter().enumerate() {
            let r = k * n..(k + 1) * n;
            self.inner
                .sample(tk, &mut q[r.clone()], &mut qd[r.clone()], &mut qdd[r]);
        }
        let mk = |v: Vec<f64>| {
            Array2::from_shape_vec((m, n), v)
                .expect("m × n")
                .into_pyarray(py)
        };
        Ok((mk(q), mk(qd), mk(qdd)))
    }
}

/// The assist-as-needed controller of Figure 2 (aanexo-core `control::AanController`).
#[pyclass(module = "aanexo._core", name = "Controller")]
struct PyController {
    inner: AanController,
}

#[pymethods]
impl PyController {
    /// `smc = (eta, theta, rho, disturbance_bound)`; `fis`/`effort` may be None; the sEMG counts
    /// as lost after `stale_s` without a sample.
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (model, trajectory, smc, lambda_, aan_joint, aan_output, fis = None, effort = None, stale_s = 0.05))]
    fn new(
        model: PyRef<'_, PyModel>,
        trajectory: PyRef<'_, PyTrajectory>,
        smc: (Vec<f64>, Vec<f64>, f64, Vec<f64>),
        lambda_: Vec<f64>,
        aan_joint: usize,
        aan_output: usize,
        fis: Option<PyRef<'_, PyFis>>,
        effort: Option<PyRef<'_, PyEffort>>,
        stale_s: f64,
    ) -> PyResult<Self> {
        let (eta, theta, rho, disturbance_bound) = smc;
        let params = SmcParams {
            eta,
            theta,
            rho,
            disturbance_bound,
        };
        let law = SlidingMode::new(model.model.clone(), params).map_err(PyValueError::new_err)?;
        let cfg = AanConfig {
            lambda: lambda_,
            joint: aan_joint,
            output: aan_output,
            stale_s,
        };
        let inner = AanController::new(
            law,
            trajectory.inner.clone(),
            fis.map(|f| f.fis.clone()),
            effort.map(|e| e.inner.clone()),
            cfg,
        )
        .map_err(PyValueError::new_err)?;
        Ok(PyController { inner })
    }

    /// One tick: (tau, lambda, assist bits) for the measured state and new sEMG samples.
    fn tick<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        emg: Vec<f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, u32)> {
        let n = self.inner.dof();
        let (q, qd) = (vector(q, "q", n)?, vector(qd, "qd", n)?);
        let out = self.inner.tick(t, q.slice(), qd.slice(), &emg);
        Ok((PyArray1::from_slice(py, &out.tau), out.lambda, out.assist))
    }
}

/// `[(joint, amplitude, period, phase)]` as the plant's disturbances.
fn disturbance_list(v: Vec<(usize, f64, f64, f64)>) -> Vec<Disturbance> {
    v.into_iter()
        .map(|(joint, amplitude, period, phase)| Disturbance {
            joint,
            amplitude,
            period,
            phase,
        })
        .collect()
}

/// A closed-loop simulation (aanexo-core `sim::ClosedLoop`), run in chunks of ticks.
#[pyclass(module = "aanexo._core", name = "Simulation")]
struct PySimulation {
    inner: ClosedLoop,
    n: usize,
}

#[pymethods]
impl PySimulation {
    /// `disturbances = [(joint, amplitude, period, phase)]`, `human = (joint, gain)` or None.
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (controller, plant, disturbances, human, dt, substeps, duration, emg, emg_fs))]
    fn new(
        controller: PyRef<'_, PyController>,
        plant: PyRef<'_, PyModel>,
        disturbances: Vec<(usize, f64, f64, f64)>,
        human: Option<(usize, f64)>,
        dt: f64,
        substeps: usize,
        duration: f64,
        emg: Vec<f64>,
        emg_fs: f64,
    ) -> PyResult<Self> {
        let human = human.map(|(joint, gain)| HumanTorque { joint, gain });
        let plant = Plant::new(plant.model.clone(), disturbance_list(disturbances), human)
            .map_err(PyValueError::new_err)?;
        let n = plant.model().dof();
        let inner = ClosedLoop::new(
            controller.inner.clone(),
            plant,
            dt,
            substeps,
            duration,
            emg,
            emg_fs,
        )
        .map_err(PyValueError::new_err)?;
        Ok(PySimulation { inner, n })
    }

    #[getter]
    fn ticks(&self) -> usize {
        self.inner.ticks()
    }

    #[getter]
    fn done(&self) -> usize {
        self.inner.done()
    }

    /// Run up to `ticks` more control ticks (the GIL released meanwhile); returns how many ran.
    fn advance(&mut self, py: Python<'_>, ticks: usize) -> usize {
        let inner = &mut self.inner;
        py.detach(|| inner.advance(ticks))
    }

    /// The recorded arrays so far, by name.
    fn log<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let l = &self.inner.log;
        let m = l.t.len();
        let d = pyo3::types::PyDict::new(py);
        let mat = |v: &Vec<f64>| {
            Array2::from_shape_vec((m, self.n), v.clone())
                .expect("ticks × n")
                .into_pyarray(py)
        };
        d.set_item("t", PyArray1::from_slice(py, &l.t))?;
        d.set_item("q", mat(&l.q))?;
        d.set_item("qd", mat(&l.qd))?;
        d.set_item("q_d", mat(&l.q_des))?;
        d.set_item("qd_d", mat(&l.qd_des))?;
        d.set_item("tau", mat(&l.tau))?;
        d.set_item("lam", PyArray1::from_slice(py, &l.lambda))?;
        d.set_item("alpha", PyArray1::from_slice(py, &l.alpha))?;
        d.set_item("emg_quality", PyArray1::from_slice(py, &l.emg_quality))?;
        d.set_item("calibrating", PyArray1::from_slice(py, &l.calibrating))?;
        d.set_item("assist", PyArray1::from_slice(py, &l.assist))?;
        d.set_item("fis_flags", PyArray1::from_slice(py, &l.fis_flags))?;
        d.set_item("emg_filtered", PyArray1::from_slice(py, &l.emg_filtered))?;
        Ok(d)
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyController>()?;
    hw::register(m)?;
    m.add_class::<PySimulation>()?;
    {
        use aanexo_core::control::aan as a;
        for (name, bit) in [
            ("ASSIST_NO_EMG", a::ASSIST_NO_EMG),
            ("ASSIST_CALIBRATING", a::ASSIST_CALIBRATING),
            ("ASSIST_EMG_FAULT", a::ASSIST_EMG_FAULT),
            ("ASSIST_FIS_FLAG", a::ASSIST_FIS_FLAG),
        ] {
            m.add(name, bit)?;
        }
    }
    m.add_class::<PyEffort>()?;
    m.add_class::<PyTrajectory>()?;
    {
        use aanexo_core::emg::effort as q;
        for (name, bit) in [
            ("EMG_NONFINITE", q::NONFINITE),
            ("EMG_FLAT", q::FLAT),
            ("EMG_CLIPPED", q::CLIPPED),
            ("EMG_GAP", q::GAP),
            ("EMG_SETTLING", q::SETTLING),
            ("EMG_NO_REFERENCE", q::NO_REFERENCE),
        ] {
            m.add(name, bit)?;
        }
    }
    m.add_class::<PyModel>()?;
    m.add_class::<PyFis>()?;
    m.add("ModelError", m.py().get_type::<ModelError>())?;
    m.add("FisError", m.py().get_type::<FisError>())?;
    m.add("PAPER_FIS", aanexo_core::fuzzy::PAPER_FIS)?;
    m.add(
        "FLAG_INPUT_OUT_OF_RANGE",
        aanexo_core::fuzzy::INPUT_OUT_OF_RANGE,
    )?;
    m.add("FLAG_NO_RULE_FIRED", aanexo_core::fuzzy::NO_RULE_FIRED)?;
    m.add("FLAG_INVALID_INPUT", aanexo_core::fuzzy::INVALID_INPUT)?;
    m.add("PAPER_MODEL_TOML", aanexo_core::PAPER_MODEL_TOML)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
