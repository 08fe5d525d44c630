//! Bindings of the fuzzy engine (aanexo-core `fuzzy`).

use super::{shape_str, FisError, Pair};
use aanexo_core::fuzzy::{FuzzySystem, Variable, Workspace};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

type VarTuple = (String, (f64, f64), Vec<(String, String, Vec<f64>)>);

/// A fuzzy inference system (Mamdani or Sugeno) with MATLAB's semantics (aanexo-core).
#[pyclass(subclass, module = "aanexo._core", name = "FuzzySystem")]
pub(crate) struct PyFis {
    pub(crate) fis: FuzzySystem,
    pub(crate) ws: Workspace,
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
