//! Bindings of the controller and the closed-loop simulation (aanexo-core `control`, `sim`).

use super::law::{Law, PyLaw};
use super::{f64_slice, vector, PyEffort, PyFis, PyModel, Triple};
use aanexo_core::control::trajectory::Fourier;
use aanexo_core::control::{
    AanUnit, BuiltIn, Combine, Controller, EffortStage, LawParams, Trajectory,
};
use aanexo_core::sim::{
    ClosedLoop, Disturbance, HumanTorque, Muscle, Person, PersonConfig, PersonKind, Plant,
};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyAny, PyDict};

/// A trapezoidal-velocity trajectory through joint-space waypoints, or a Fourier excitation
/// (aanexo-core).
#[pyclass(module = "aanexo._core", name = "Trajectory", subclass)]
pub(crate) struct PyTrajectory {
    pub(crate) inner: Trajectory,
}

/// A Fourier excitation by name, the fields of [`Fourier`]: `offset` per joint (rad), `a` and
/// `b` one row of harmonics per joint (rad/s), `period_s`, `periods`, `ramp_periods`.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct FourierArgs {
    offset: Vec<f64>,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    period_s: f64,
    periods: usize,
    ramp_periods: usize,
}

#[pymethods]
impl PyTrajectory {
    /// Through `waypoints` (trapezoidal moves), or, with `fourier` (a mapping of
    /// [`FourierArgs`]' fields) and no waypoints, a Fourier excitation.
    #[new]
    #[pyo3(signature = (waypoints = None, v_max = None, a_max = None, dwell = 0.0, repeats = 1, *, fourier = None))]
    fn new(
        waypoints: Option<Vec<Vec<f64>>>,
        v_max: Option<Vec<f64>>,
        a_max: Option<Vec<f64>>,
        dwell: f64,
        repeats: usize,
        fourier: Option<FourierArgs>,
    ) -> PyResult<Self> {
        let inner = match (waypoints, v_max, a_max, fourier) {
            (Some(w), Some(v), Some(a), None) => Trajectory::new(&w, &v, &a, dwell, repeats),
            (None, None, None, Some(f)) => Trajectory::fourier(Fourier {
                offset: f.offset,
                a: f.a,
                b: f.b,
                period: f.period_s,
                periods: f.periods,
                ramp: f.ramp_periods,
            }),
            _ => Err("trajectory: give waypoints, v_max and a_max, or fourier alone".into()),
        }
        .map_err(PyValueError::new_err)?;
        Ok(PyTrajectory { inner })
    }

    /// Whether this is a Fourier excitation.
    #[getter]
    fn is_excitation(&self) -> bool {
        self.inner.excitation().is_some()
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

/// One adapted joint by name, the fields of [`AanUnit`] and of its [`Combine`]: `joint` and
/// `output` 0-based, `channels` (indices of the controller's pipelines), `combine` one of `max`,
/// `mean`, `weighted` (with `weights`, one per channel) or `direction` (with `agonist` and
/// `antagonist`, positions in `channels`, and `blend`, rad/s).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct UnitArgs<'py> {
    joint: usize,
    output: usize,
    fis: PyRef<'py, PyFis>,
    channels: Vec<usize>,
    combine: String,
    weights: Vec<f64>,
    agonist: Vec<usize>,
    antagonist: Vec<usize>,
    blend: f64,
}

impl UnitArgs<'_> {
    /// The unit; `k` is its 0-based position, for the error.
    fn unit(self, k: usize) -> PyResult<AanUnit> {
        let combine = match self.combine.as_str() {
            "max" => Combine::Max,
            "mean" => Combine::Mean,
            "weighted" => Combine::Weighted(self.weights),
            "direction" => Combine::Direction {
                agonist: self.agonist,
                antagonist: self.antagonist,
                blend: self.blend,
            },
            other => {
                return Err(PyValueError::new_err(format!(
                    "aan[{}].combine: expected max, mean, weighted or direction, got '{other}'",
                    k + 1
                )))
            }
        };
        Ok(AanUnit {
            joint: self.joint,
            output: self.output,
            channels: self.channels,
            combine,
            fis: self.fis.fis.clone(),
        })
    }
}

/// A law's parameters by name: a number or per-joint numbers each.
fn law_params(params: Option<&Bound<'_, PyDict>>) -> PyResult<LawParams> {
    let mut values = Vec::new();
    for (k, v) in params.into_iter().flat_map(|d| d.iter()) {
        let key: String = k.extract()?;
        let bad = || {
            PyValueError::new_err(format!(
                "controller.{key}: expected a number or a list of numbers"
            ))
        };
        let v: Vec<f64> = match v.extract::<f64>() {
            Ok(x) => vec![x],
            Err(_) => {
                let np = v.py().import("numpy")?;
                let arr = np
                    .call_method1("asarray", (&v, "float64"))
                    .map_err(|_| bad())?;
                arr.extract::<Vec<f64>>().map_err(|_| bad())?
            }
        };
        values.push((key, v));
    }
    Ok(LawParams::new(values))
}

/// The controller (aanexo-core `control::Controller`) around a law: built-in by name, or a
/// Python object that keeps `aanexo.ControlLaw`'s contract.
#[pyclass(module = "aanexo._core", name = "Controller")]
pub(crate) struct PyController {
    pub(crate) inner: Controller<Law>,
}

#[pymethods]
impl PyController {
    /// The controller: `law` a built-in law's name (its `params` by name, the defaults for the
    /// rest) or a Python law object (named `law_name`); `units` the adapted joints, one mapping
    /// each (joint, output, fis, channels, combine, weights, agonist, antagonist, blend);
    /// `efforts` one pipeline per sEMG channel (may be empty: full assistance); the sEMG counts
    /// as lost after `stale_s` without a sample.
    #[new]
    #[pyo3(signature = (model, trajectory, *, law, units, efforts, stale_s, params = None, law_name = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: PyRef<'_, PyModel>,
        trajectory: PyRef<'_, PyTrajectory>,
        law: &Bound<'_, PyAny>,
        units: Vec<UnitArgs<'_>>,
        efforts: Vec<PyRef<'_, PyEffort>>,
        stale_s: f64,
        params: Option<&Bound<'_, PyDict>>,
        law_name: Option<String>,
    ) -> PyResult<Self> {
        let list = units
            .into_iter()
            .enumerate()
            .map(|(k, u)| u.unit(k))
            .collect::<PyResult<Vec<_>>>()?;
        let m = &model.model;
        let n = m.dof();
        let built = if let Ok(name) = law.extract::<String>() {
            let p = law_params(params)?;
            Law::BuiltIn(BuiltIn::build(&name, m, &list, &p).map_err(PyValueError::new_err)?)
        } else {
            let name = law_name.unwrap_or_else(|| "python".into());
            Law::Python(PyLaw::new(py, law.clone().unbind(), name, n)?)
        };
        let efforts = efforts.iter().map(|e| e.inner.clone()).collect();
        let effort = EffortStage::new(list, efforts, n, stale_s).map_err(PyValueError::new_err)?;
        let inner = Controller::with_law(built, m.clone(), trajectory.inner.clone(), effort)
            .map_err(PyValueError::new_err)?;
        Ok(PyController { inner })
    }

    /// The law's name.
    #[getter]
    fn law(&self) -> String {
        use aanexo_core::control::ControlLaw;
        self.inner.law().name().to_string()
    }

    /// The names of the law's signals (logged as `law_NAME`).
    #[getter]
    fn signal_names(&self) -> Vec<String> {
        self.inner.signal_names().to_vec()
    }

    /// The momentum observer's gain `K_O`, per joint (1/s; 20 by default).
    fn set_observer_gain(&mut self, gain: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        self.inner
            .set_observer_gain(gain.as_array().to_vec())
            .map_err(PyValueError::new_err)
    }

    /// The momentum observer's external torque at the last tick, per joint (N·m).
    #[getter]
    fn tau_ext<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.inner.out.tau_ext)
    }

    /// sEMG values a sample (one per channel; at least 1).
    #[getter]
    fn channels(&self) -> usize {
        self.inner.channels()
    }

    /// The adapted joints (0-based), in the order of the per-joint logs.
    #[getter]
    fn adapted_joints(&self) -> Vec<usize> {
        self.inner.adapted_joints()
    }

    /// One tick: (tau, lambda, assist bits) for the measured state and the sEMG samples that
    /// came since the last tick: a `(samples, channels)` array, or with one channel a flat one
    /// (a list will do; none: an empty one).
    fn tick<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        qd: &Bound<'py, PyAny>,
        emg: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, u32)> {
        let n = self.inner.dof();
        let (q, qd) = (vector(q, "q", n)?, vector(qd, "qd", n)?);
        let emg = samples_of(emg, self.inner.channels())?;
        let tau = PyArray1::from_slice(py, &self.inner.tick(t, q.slice(), qd.slice(), &emg).tau);
        let lead = self.inner.lead();
        Ok((tau, lead.lambda, lead.assist))
    }
}

/// sEMG samples of `channels` values each, row by row: from a `(samples, channels)` array, or a
/// flat run of whole samples; anything numpy reads as floats.
fn samples_of(obj: &Bound<'_, PyAny>, channels: usize) -> PyResult<Vec<f64>> {
    let np = obj.py().import("numpy")?;
    let arr = np.call_method1("asarray", (obj, np.getattr("float64")?))?;
    let bad = |what: String| PyValueError::new_err(format!("emg: {what}"));
    if let Ok(a) = arr.extract::<PyReadonlyArray2<'_, f64>>() {
        return sample_rows(&a, channels, "controller");
    }
    let flat = arr
        .extract::<PyReadonlyArray1<'_, f64>>()
        .map_err(|_| bad("expected a (samples, channels) array of numbers".into()))?;
    let v = flat.as_array().to_vec();
    if v.len() % channels != 0 {
        return Err(bad(format!(
            "{} values are not whole samples of {channels} channels",
            v.len()
        )));
    }
    Ok(v)
}

/// sEMG as a `(samples, channels)` array with `width` channels (those of the `whose`), row by
/// row; no samples may have any width.
pub(crate) fn sample_rows(
    emg: &PyReadonlyArray2<'_, f64>,
    width: usize,
    whose: &str,
) -> PyResult<Vec<f64>> {
    let (rows, cols) = (emg.shape()[0], emg.shape()[1]);
    if rows > 0 && cols != width {
        return Err(PyValueError::new_err(format!(
            "emg: expected shape (samples, {width}), got ({rows}, {cols}): a column for each of \
             the {whose}'s channels"
        )));
    }
    Ok(rows_of(emg))
}

/// A `(samples, channels)` array's values row by row, whatever its memory layout (a column
/// selection is often Fortran-ordered).
fn rows_of(x: &PyReadonlyArray2<'_, f64>) -> Vec<f64> {
    match x.as_slice() {
        Ok(s) if x.is_c_contiguous() => s.to_vec(),
        _ => x.as_array().iter().copied().collect(),
    }
}

/// A sinusoidal disturbance torque by name, the fields of [`Disturbance`]: `joint` 0-based,
/// `amplitude` N·m, `period` s, `phase` rad.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct DisturbanceArgs {
    joint: usize,
    amplitude: f64,
    period: f64,
    phase: f64,
}

impl From<DisturbanceArgs> for Disturbance {
    fn from(d: DisturbanceArgs) -> Disturbance {
        Disturbance {
            joint: d.joint,
            amplitude: d.amplitude,
            period: d.period,
            phase: d.phase,
        }
    }
}

/// The human's torque on a joint by name, the fields of [`HumanTorque`]: `joint` 0-based,
/// `gain` N·m per unit of effort.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct HumanArgs {
    joint: usize,
    gain: f64,
}

impl From<HumanArgs> for HumanTorque {
    fn from(h: HumanArgs) -> HumanTorque {
        HumanTorque {
            joint: h.joint,
            gain: h.gain,
        }
    }
}

/// The simulated person by name, the fields of [`PersonConfig`] (`kind` one of passive,
/// tracking, slacking; `muscles` `(joint 0-based, flexor)` pairs), `robot` the controller's model
/// and `arm` the same with the person's arm on it, `dt` how often they decide (the control
/// tick), and `carrier` the sEMG noise's band-pass as second-order sections at the sEMG rate.
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
pub(crate) struct PersonArgs {
    kind: String,
    capability: Vec<f64>,
    max_torque: Vec<f64>,
    stiffness: Vec<f64>,
    damping: Vec<f64>,
    kp: Vec<f64>,
    kd: Vec<f64>,
    delay_s: f64,
    noise: f64,
    spasticity: Vec<f64>,
    spasticity_speed: f64,
    fatigue_rate: f64,
    recovery_rate: f64,
    forgetting: f64,
    learning: f64,
    muscles: Vec<(usize, bool)>,
    cocontraction: f64,
    emg_mv: f64,
    emg_floor_mv: f64,
    seed: u64,
    robot: Py<PyModel>,
    arm: Py<PyModel>,
    dt: f64,
    carrier: Vec<[f64; 6]>,
}

impl PersonArgs {
    /// The person, their arm what `arm` has beyond `robot`.
    pub(crate) fn build(self, py: Python<'_>) -> PyResult<Person> {
        let cfg = PersonConfig {
            kind: PersonKind::parse(&self.kind).map_err(PyValueError::new_err)?,
            capability: self.capability,
            max_torque: self.max_torque,
            stiffness: self.stiffness,
            damping: self.damping,
            kp: self.kp,
            kd: self.kd,
            delay_s: self.delay_s,
            noise: self.noise,
            spasticity: self.spasticity,
            spasticity_speed: self.spasticity_speed,
            fatigue_rate: self.fatigue_rate,
            recovery_rate: self.recovery_rate,
            forgetting: self.forgetting,
            learning: self.learning,
            muscles: self
                .muscles
                .into_iter()
                .map(|(joint, flexor)| Muscle { joint, flexor })
                .collect(),
            cocontraction: self.cocontraction,
            emg_mv: self.emg_mv,
            emg_floor_mv: self.emg_floor_mv,
            seed: self.seed,
        };
        let arm = self.arm.borrow(py).model.clone();
        let robot = self.robot.borrow(py).model.clone();
        Person::new(cfg, arm, robot, self.dt, &self.carrier).map_err(PyValueError::new_err)
    }
}

/// A closed-loop simulation (aanexo-core `sim::ClosedLoop`), run in chunks of ticks.
#[pyclass(module = "aanexo._core", name = "Simulation")]
pub(crate) struct PySimulation {
    pub(crate) inner: ClosedLoop<Law>,
    pub(crate) n: usize,
}

#[pymethods]
impl PySimulation {
    /// `disturbances` and `human` one mapping each (the fields of [`Disturbance`] and
    /// [`HumanTorque`]); `emg` the samples as a `(samples, channels)` array, the controller's
    /// channels, at `emg_fs`; `dt` the control period, `substeps` RK4 steps of the plant each;
    /// `person` the simulated person ([`PersonArgs`]), whose muscles, if any, give the sEMG
    /// (then `emg` has no rows).
    #[new]
    #[pyo3(signature = (controller, plant, *, disturbances, human, dt, substeps, duration, emg, emg_fs, person = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        controller: PyRef<'_, PyController>,
        plant: PyRef<'_, PyModel>,
        disturbances: Vec<DisturbanceArgs>,
        human: Vec<HumanArgs>,
        dt: f64,
        substeps: usize,
        duration: f64,
        emg: PyReadonlyArray2<'_, f64>,
        emg_fs: f64,
        person: Option<PersonArgs>,
    ) -> PyResult<Self> {
        let samples = sample_rows(&emg, controller.inner.channels(), "controller")?;
        let plant = Plant::new(
            plant.model.clone(),
            disturbances.into_iter().map(Disturbance::from).collect(),
            human.into_iter().map(HumanTorque::from).collect(),
        )
        .map_err(PyValueError::new_err)?;
        let n = plant.model().dof();
        let inner = ClosedLoop::new(
            controller.inner.clone(),
            plant,
            dt,
            substeps,
            duration,
            samples,
            emg_fs,
        )
        .map_err(PyValueError::new_err)?;
        let inner = match person {
            Some(p) => {
                let person = p.build(py)?;
                inner.with_person(person).map_err(PyValueError::new_err)?
            }
            None => inner,
        };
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
    /// A fault of the law (it raised, returned NaN or the wrong shape) is a `ValueError`
    /// naming the law, the tick and what it did.
    fn advance(&mut self, py: Python<'_>, ticks: usize) -> PyResult<usize> {
        let inner = &mut self.inner;
        py.detach(|| inner.advance(ticks))
            .map_err(PyValueError::new_err)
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
        if let Some(p) = self.inner.person().filter(|p| p.muscles() > 0) {
            // The sEMG the person's muscles gave, recorded up to the last tick.
            let raw = self.inner.emg();
            let rows = raw.len() / p.muscles();
            let a = Array2::from_shape_vec((rows, p.muscles()), raw[..rows * p.muscles()].to_vec())
                .expect("samples × muscles");
            d.set_item("emg", a.into_pyarray(py))?;
        }
        d.set_item("tau_human", mat(&l.tau_human))?;
        d.set_item("tau_ext", mat(&l.tau_ext))?;
        let units = l.lambdas.len().checked_div(m).unwrap_or(0);
        let per_unit_f = |v: &Vec<f64>| {
            Array2::from_shape_vec((m, units), v.clone())
                .expect("ticks × units")
                .into_pyarray(py)
        };
        d.set_item("lambdas", per_unit_f(&l.lambdas))?;
        d.set_item("alphas", per_unit_f(&l.alphas))?;
        let assists = Array2::from_shape_vec((m, units), l.assists.clone()).expect("ticks × units");
        d.set_item("assists", assists.into_pyarray(py))?;
        let k = self.inner.controller.signal_names().len();
        let signals = Array2::from_shape_vec((m, k), l.signals.clone()).expect("ticks × signals");
        d.set_item("signals", signals.into_pyarray(py))?;
        Ok(d)
    }
}
