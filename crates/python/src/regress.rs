//! `SparseExpansion`: online sparse kernel regression for numpy arrays, rkhs's [`rkhs::Polk`]
//! with a Gaussian kernel: conversions and argument checks only.
//!
//! Each sample takes one step of functional stochastic gradient descent on the squared loss
//! (POLK): f <- f + step (y - f(x)) k(x, .), then KOMP removes atoms while the squared RKHS
//! change stays within `eps`.

use std::path::PathBuf;

use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2, PyArrayMethods};
use pyo3::prelude::*;
use rkhs::{Gaussian, KompParams, Polk, PolkParams};

use crate::error::{IntoPy, value_error};

/// An online sparse kernel regressor (Gaussian kernel, KOMP pruning).
#[pyclass(module = "kernelnav._native", name = "SparseExpansion")]
#[derive(Debug, Clone)]
pub struct Regressor {
    model: Polk<Gaussian>,
}

/// The largest input dimension or number of outputs (each atom holds that many numbers).
const MAX_SIZE: usize = 1 << 20;

/// The largest step size: the functional gradient step on (y - f(x))^2 / 2 with k(x, x) = 1
/// changes f(x) by step_size (y - f(x)), which converges for steps in (0, 2).
const MAX_STEP: f64 = 2.0;

/// The work [`Regressor::fit`] does between two checks for Ctrl-C.
const FIT_SLICE: std::time::Duration = std::time::Duration::from_millis(20);

/// The learning parameters, checked before anything else is read, with the binding's own
/// messages ("step_size must be finite and > 0, got 0").
fn rate(step_size: f64, eps: f64) -> PyResult<PolkParams> {
    // With the Gaussian kernel (k(x, x) = 1) a step beyond 2 overshoots every sample by more
    // than it corrects: the weights grow without bound (1e308 gave a NaN model).
    if step_size > MAX_STEP {
        return Err(value_error(format!(
            "step_size must be at most {MAX_STEP} (a larger step overshoots each sample and \
             diverges), got {step_size:e}"
        )));
    }
    let params = PolkParams::default().step_size(step_size).eps(eps);
    match params.validate() {
        Ok(()) => Ok(params),
        Err(rkhs::Error::InvalidParameter { what, message }) => {
            Err(value_error(format!("{what} {message}")))
        }
        Err(e) => Err(e).py(),
    }
}

/// The KOMP parameters: rkhs's defaults, with `jitter` if given.
fn komp(jitter: Option<f64>) -> KompParams {
    let mut params = KompParams::default();
    if let Some(j) = jitter {
        params = params.jitter(j);
    }
    params
}

/// `x` must have one column per kernel dimension.
fn check_columns(d: usize, dim: usize) -> PyResult<()> {
    if d != dim {
        return Err(value_error(format!(
            "x has {d} columns, the kernel has dimension {dim}"
        )));
    }
    Ok(())
}

fn finite(what: &str, v: &[f64]) -> PyResult<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(value_error(format!("{what}: value {i} is not finite"))),
        None => Ok(()),
    }
}

impl Regressor {
    fn f(&self) -> &rkhs::SparseExpansion<Gaussian> {
        self.model.expansion()
    }

    fn check_x(&self, x: &[f64]) -> PyResult<()> {
        if x.len() != self.f().dim() {
            return Err(value_error(format!(
                "x has {} values, the kernel has dimension {}",
                x.len(),
                self.f().dim()
            )));
        }
        finite("x", x)
    }
}

#[pymethods]
impl Regressor {
    /// A model with no atoms. `bandwidth`: one per input dimension, or one number for all
    /// `dim` dimensions (then `dim` is needed); `outputs`: values per sample; `step_size`: the
    /// gradient step; `eps`: the KOMP budget per sample (squared RKHS norm); `jitter`: added to
    /// the Gram diagonal (rkhs's default 1e-9).
    #[new]
    #[pyo3(signature = (bandwidth, dim = None, outputs = 1, step_size = 0.5, eps = 1e-4, jitter = None))]
    fn new(
        bandwidth: &Bound<'_, PyAny>,
        dim: Option<i128>,
        outputs: i128,
        step_size: f64,
        eps: f64,
        jitter: Option<f64>,
    ) -> PyResult<Self> {
        let params = rate(step_size, eps)?;
        let outputs = crate::error::unsigned_size("outputs", outputs)?;
        let dim = dim
            .map(|d| crate::error::unsigned_size("dim", d))
            .transpose()?;
        crate::error::check_size("outputs", outputs, MAX_SIZE)?;
        if let Some(d) = dim {
            crate::error::check_size("dim", d, MAX_SIZE)?;
        }
        let kernel = if let Ok(b) = bandwidth.extract::<f64>() {
            let d = dim.ok_or_else(|| {
                value_error("one bandwidth for all dimensions needs dim= (the input dimension)")
            })?;
            Gaussian::isotropic(d, b).py()?
        } else {
            let b: Vec<f64> = bandwidth.extract().map_err(|_| {
                value_error("bandwidth: expected a number or a sequence of numbers")
            })?;
            if let Some(d) = dim
                && d != b.len()
            {
                return Err(value_error(format!("{} bandwidths for dim={d}", b.len())));
            }
            Gaussian::new(b).py()?
        };
        Ok(Self {
            model: Polk::new(kernel, outputs, komp(jitter), params).py()?,
        })
    }

    /// One sample: `x` (dim,), `y` (outputs,) or a number. Returns how many atoms the prune
    /// removed.
    fn partial_fit(
        &mut self,
        x: PyArrayLike1<'_, f64, AllowTypeChange>,
        y: &Bound<'_, PyAny>,
    ) -> PyResult<usize> {
        let x = x.as_array().to_vec();
        self.check_x(&x)?;
        let y: Vec<f64> = match y.extract::<f64>() {
            Ok(v) => vec![v],
            Err(_) => y
                .extract::<PyArrayLike1<'_, f64, AllowTypeChange>>()?
                .as_array()
                .to_vec(),
        };
        if y.len() != self.f().outputs() {
            return Err(value_error(format!(
                "y has {} values, the model has {} outputs",
                y.len(),
                self.f().outputs()
            )));
        }
        finite("y", &y)?;
        Ok(self.model.fit_one(&x, &y).removed)
    }

    /// Every row of `x` (n, dim) with its target `y` (n,) or (n, outputs), in order, with the
    /// GIL released. Returns the model order.
    fn fit(
        &mut self,
        py: Python<'_>,
        x: PyArrayLike2<'_, f64, AllowTypeChange>,
        y: &Bound<'_, PyAny>,
    ) -> PyResult<usize> {
        let xa = x.as_array();
        let (n, d) = xa.dim();
        check_columns(d, self.f().dim())?;
        let m = self.f().outputs();
        let ys: Vec<f64> = if let Ok(y1) = y.extract::<PyArrayLike1<'_, f64, AllowTypeChange>>() {
            if m != 1 {
                return Err(value_error(format!(
                    "y is 1-D but the model has {m} outputs; pass y of shape (n, {m})"
                )));
            }
            y1.as_array().to_vec()
        } else {
            let y2: PyArrayLike2<'_, f64, AllowTypeChange> = y.extract()?;
            if y2.as_array().dim().1 != m {
                return Err(value_error(format!(
                    "y has {} columns, the model has {m} outputs",
                    y2.as_array().dim().1
                )));
            }
            y2.as_array().iter().copied().collect()
        };
        if ys.len() != n * m {
            return Err(value_error(format!(
                "x has {n} rows, y has {}",
                ys.len() / m.max(1)
            )));
        }
        let xs: Vec<f64> = xa.iter().copied().collect();
        finite("x", &xs)?;
        finite("y", &ys)?;
        // Rows in order without the GIL, Ctrl-C checked every FIT_SLICE of work (the rows
        // fitted so far stay fitted): the same calls as one `fit` over every row.
        let d = self.f().dim();
        let mut next = 0;
        while next < n {
            next = py.detach(|| {
                let start = std::time::Instant::now();
                let mut i = next;
                while i < n && start.elapsed() < FIT_SLICE {
                    self.model
                        .fit_one(&xs[i * d..(i + 1) * d], &ys[i * m..(i + 1) * m]);
                    i += 1;
                }
                i
            });
            py.check_signals()?;
        }
        Ok(self.f().len())
    }

    /// f at every row of `x` (n, dim): (n,) for one output, else (n, outputs).
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x: PyArrayLike2<'py, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let xa = x.as_array();
        let (n, d) = xa.dim();
        check_columns(d, self.f().dim())?;
        let m = self.f().outputs();
        let xs: Vec<f64> = xa.iter().copied().collect();
        finite("x", &xs)?;
        let mut out = vec![0.0; n * m];
        py.detach(|| self.model.predict_rows_into(&xs, &mut out));
        let arr = PyArray1::from_vec(py, out);
        Ok(if m == 1 {
            arr.into_any()
        } else {
            arr.reshape([n, m])?.into_any()
        })
    }

    /// The number of atoms (the model order).
    #[getter]
    fn model_order(&self) -> usize {
        self.f().len()
    }

    fn __len__(&self) -> usize {
        self.f().len()
    }

    /// The input dimension.
    #[getter]
    fn dim(&self) -> usize {
        self.f().dim()
    }

    /// Values per sample.
    #[getter]
    fn outputs(&self) -> usize {
        self.f().outputs()
    }

    /// The kernel's bandwidths.
    #[getter]
    fn bandwidths(&self) -> Vec<f64> {
        self.f().kernel().bandwidths().to_vec()
    }

    /// The gradient step.
    #[getter]
    fn step_size(&self) -> f64 {
        self.model.params().step_size
    }

    /// The KOMP budget per sample.
    #[getter]
    fn eps(&self) -> f64 {
        self.model.params().eps
    }

    /// The dictionary, (model_order, dim).
    fn atoms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v: Vec<f64> = (0..self.f().len())
            .flat_map(|n| self.f().atom(n).to_vec())
            .collect();
        PyArray1::from_vec(py, v).reshape([self.f().len(), self.f().dim()])
    }

    /// The weights, (model_order, outputs).
    fn weights<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v: Vec<f64> = (0..self.f().len())
            .flat_map(|n| self.f().weight(n).to_vec())
            .collect();
        PyArray1::from_vec(py, v).reshape([self.f().len(), self.f().outputs()])
    }

    /// The squared RKHS norm of f.
    fn norm_sq(&self) -> f64 {
        self.f().norm_sq()
    }

    /// Saves the expansion (kernel, atoms, weights) in rkhs's versioned expansion file format.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.f().expansion().save(&path).py()
    }

    /// Loads an expansion saved by `save` (or by rkhs's `Expansion::save`), with the given
    /// learning parameters for further fitting.
    #[staticmethod]
    #[pyo3(signature = (path, step_size = 0.5, eps = 1e-4, jitter = None))]
    fn load(path: PathBuf, step_size: f64, eps: f64, jitter: Option<f64>) -> PyResult<Self> {
        let params = rate(step_size, eps)?;
        let e = rkhs::Expansion::<Gaussian>::load(&path).py()?;
        Ok(Self {
            model: Polk::from_expansion(e, komp(jitter), params).py()?,
        })
    }

    /// Rebuilds a model from the bytes of an expansion file (`__reduce__`'s state) and its
    /// learning parameters; the inverse Gram matrix is computed afresh.
    #[staticmethod]
    #[pyo3(signature = (data, step_size = 0.5, eps = 1e-4, jitter = None))]
    fn from_bytes(data: &[u8], step_size: f64, eps: f64, jitter: Option<f64>) -> PyResult<Self> {
        let params = rate(step_size, eps)?;
        let (e, _) = rkhs::file::decode::<rkhs::Expansion<Gaussian>>(
            data,
            rkhs::file::EXPANSION_KIND,
            rkhs::file::EXPANSION_VERSION,
        )
        .map_err(|problem| rkhs::Error::BadFile {
            path: "<bytes>".into(),
            problem,
        })
        .py()?;
        Ok(Self {
            model: Polk::from_expansion(e, komp(jitter), params).py()?,
        })
    }

    /// The bytes of the expansion file `save` writes.
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
        let bytes = rkhs::file::encode(
            rkhs::file::EXPANSION_KIND,
            rkhs::file::EXPANSION_VERSION,
            self.f().expansion(),
        )
        .py()?;
        Ok(pyo3::types::PyBytes::new(py, &bytes))
    }

    /// Pickling (and `copy.deepcopy`): the expansion's bytes and the learning parameters.
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        (Bound<'py, pyo3::types::PyBytes>, f64, f64, f64),
    )> {
        let me = slf.borrow();
        let params = *me.model.params();
        let jitter = me.f().params().jitter;
        let from_bytes = slf.get_type().getattr("from_bytes")?;
        Ok((
            from_bytes,
            (me.to_bytes(slf.py())?, params.step_size, params.eps, jitter),
        ))
    }

    fn __repr__(&self) -> String {
        format!(
            "SparseExpansion(dim={}, outputs={}, model_order={})",
            self.f().dim(),
            self.f().outputs(),
            self.f().len()
        )
    }
}
