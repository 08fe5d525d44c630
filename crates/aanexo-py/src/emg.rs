//! Bindings of the sEMG effort pipeline (aanexo-core `emg`).

use super::{f64_slice, Pair};
use aanexo_core::emg::{
    butterworth_lowpass2, EffortConfig, EffortEstimator, EffortSample, MuscleEffort,
    QualityMonitor, SosFilter,
};
use numpy::ndarray::Array2;
use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

/// The causal sEMG effort pipeline of one channel (aanexo-core `emg::MuscleEffort`).
#[pyclass(module = "aanexo._core", name = "EffortPipeline")]
pub(crate) struct PyEffort {
    pub(crate) inner: MuscleEffort,
}

type EffortArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<u32>>,
);

fn sos_rows(sos: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<[f64; 6]>> {
    let shape = sos.shape();
    if shape[1] != 6 {
        return Err(PyValueError::new_err(format!(
            "sos: expected shape (sections, 6), got ({}, {})",
            shape[0], shape[1]
        )));
    }
    Ok(sos
        .as_array()
        .rows()
        .into_iter()
        .map(|r| std::array::from_fn(|k| r[k]))
        .collect())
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
    /// `fs` Hz; the rest by name, the fields of [`EffortConfig`] in samples: `sos` the band-pass
    /// as a `(sections, 6)` array, `window` (RMS), `calibration`, `rails` `(low, high)` or None,
    /// `flat_samples`, `flat_tol`, `gap_factor`, `holdoff`, `noise_floor`.
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (fs, *, sos, window, calibration, rails, flat_samples, flat_tol, gap_factor, holdoff, noise_floor = 0.0))]
    fn new(
        fs: f64,
        sos: PyReadonlyArray2<'_, f64>,
        window: usize,
        calibration: usize,
        rails: Option<(f64, f64)>,
        flat_samples: usize,
        flat_tol: f64,
        gap_factor: f64,
        holdoff: usize,
        noise_floor: f64,
    ) -> PyResult<Self> {
        let cfg = EffortConfig {
            window,
            calibration,
            rails,
            flat_samples,
            flat_tol,
            gap_factor,
            holdoff,
            noise_floor,
            ..EffortConfig::new(fs)
        };
        cfg.validate().map_err(PyValueError::new_err)?;
        let inner = MuscleEffort::new(cfg, &sos_rows(&sos)?).map_err(PyValueError::new_err)?;
        Ok(PyEffort { inner })
    }

    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Samples after a flagged one during which β may not rise: the band-pass's settling (its
    /// ringing down 60 dB) plus one RMS window.
    #[getter]
    fn beta_freeze(&self) -> usize {
        self.inner.config().beta_freeze()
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

/// Each column of `x` (samples × channels) through the 2nd-order Butterworth low-pass at
/// `cutoff_hz`, forward and backward (zero phase, as `scipy.signal.sosfiltfilt`): aanexo-core
/// `emg::butterworth_lowpass2` and `SosFilter::zero_phase`.
#[pyfunction]
pub(crate) fn lowpass_zero_phase<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    cutoff_hz: f64,
    fs: f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let sos = butterworth_lowpass2(cutoff_hz, fs).map_err(PyValueError::new_err)?;
    let mut f = SosFilter::new(&[sos]).map_err(PyValueError::new_err)?;
    let x = x.as_array();
    let mut y = Array2::<f64>::zeros(x.raw_dim());
    let (mut col, mut out) = (Vec::with_capacity(x.nrows()), Vec::new());
    for (c, mut dst) in x.columns().into_iter().zip(y.columns_mut()) {
        col.clear();
        col.extend(c.iter());
        f.zero_phase(&col, &mut out)
            .map_err(PyValueError::new_err)?;
        dst.iter_mut().zip(&out).for_each(|(d, v)| *d = *v);
    }
    Ok(y.into_pyarray(py))
}
