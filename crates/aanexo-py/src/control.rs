//! Bindings of the controller and the closed-loop simulation (aanexo-core `control`, `sim`).

use super::{f64_slice, vector, PyEffort, PyFis, PyModel, Triple};
use aanexo_core::control::{
    AanConfig, AanController, AanUnit, Combine, SlidingMode, SmcParams, Trajectory,
};
use aanexo_core::sim::{ClosedLoop, Disturbance, HumanTorque, Plant};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyAny;

/// A trapezoidal-velocity trajectory through joint-space waypoints (aanexo-core).
#[pyclass(module = "aanexo._core", name = "Trajectory", subclass)]
pub(crate) struct PyTrajectory {
    pub(crate) inner: Trajectory,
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
pub(crate) struct PyController {
    pub(crate) inner: AanController,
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
        let law = law(&model, smc)?;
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

    /// Several adapted joints: `units = [(joint, output, fis, channels, combine, weights,
    /// agonist, antagonist, blend)]` with `combine` one of `max`, `mean`, `weighted`,
    /// `direction`; `efforts` one pipeline per sEMG channel (may be empty: full assistance).
    #[staticmethod]
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    fn multi(
        model: PyRef<'_, PyModel>,
        trajectory: PyRef<'_, PyTrajectory>,
        smc: (Vec<f64>, Vec<f64>, f64, Vec<f64>),
        lambda_: Vec<f64>,
        units: Vec<(
            usize,
            usize,
            PyRef<'_, PyFis>,
            Vec<usize>,
            String,
            Vec<f64>,
            Vec<usize>,
            Vec<usize>,
            f64,
        )>,
        efforts: Vec<PyRef<'_, PyEffort>>,
        stale_s: f64,
    ) -> PyResult<Self> {
        let law = law(&model, smc)?;
        let mut list = Vec::with_capacity(units.len());
        for (k, (joint, output, fis, channels, combine, weights, agonist, antagonist, blend)) in
            units.into_iter().enumerate()
        {
            let combine = match combine.as_str() {
                "max" => Combine::Max,
                "mean" => Combine::Mean,
                "weighted" => Combine::Weighted(weights),
                "direction" => Combine::Direction {
                    agonist,
                    antagonist,
                    blend,
                },
                other => {
                    return Err(PyValueError::new_err(format!(
                        "aan[{}].combine: expected max, mean, weighted or direction, got '{other}'",
                        k + 1
                    )))
                }
            };
            list.push(AanUnit {
                joint,
                output,
                channels,
                combine,
                fis: fis.fis.clone(),
            });
        }
        let efforts = efforts.iter().map(|e| e.inner.clone()).collect();
        let inner = AanController::with_units(
            law,
            trajectory.inner.clone(),
            list,
            efforts,
            lambda_,
            stale_s,
        )
        .map_err(PyValueError::new_err)?;
        Ok(PyController { inner })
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
        if emg.len() % self.inner.channels() != 0 {
            return Err(PyValueError::new_err(format!(
                "emg: {} values are not whole samples of {} channels",
                emg.len(),
                self.inner.channels()
            )));
        }
        let out = self.inner.tick(t, q.slice(), qd.slice(), &emg);
        Ok((PyArray1::from_slice(py, &out.tau), out.lambda, out.assist))
    }
}

/// The sliding-mode law on `model`, `smc = (eta, theta, rho, disturbance_bound)`.
fn law(model: &PyModel, smc: (Vec<f64>, Vec<f64>, f64, Vec<f64>)) -> PyResult<SlidingMode> {
    let (eta, theta, rho, disturbance_bound) = smc;
    let params = SmcParams {
        eta,
        theta,
        rho,
        disturbance_bound,
    };
    SlidingMode::new(model.model.clone(), params).map_err(PyValueError::new_err)
}

/// `[(joint, amplitude, period, phase)]` as the plant's disturbances.
pub(crate) fn disturbance_list(v: Vec<(usize, f64, f64, f64)>) -> Vec<Disturbance> {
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
pub(crate) struct PySimulation {
    pub(crate) inner: ClosedLoop,
    pub(crate) n: usize,
}

#[pymethods]
impl PySimulation {
    /// `disturbances = [(joint, amplitude, period, phase)]`, `human = [(joint, gain)]`; `emg`
    /// row-major, the controller's channels a sample.
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (controller, plant, disturbances, human, dt, substeps, duration, emg, emg_fs))]
    fn new(
        controller: PyRef<'_, PyController>,
        plant: PyRef<'_, PyModel>,
        disturbances: Vec<(usize, f64, f64, f64)>,
        human: Vec<(usize, f64)>,
        dt: f64,
        substeps: usize,
        duration: f64,
        emg: Vec<f64>,
        emg_fs: f64,
    ) -> PyResult<Self> {
        let human = human
            .into_iter()
            .map(|(joint, gain)| HumanTorque { joint, gain })
            .collect();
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
        d.set_item("tau_human", mat(&l.tau_human))?;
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
        Ok(d)
    }
}
