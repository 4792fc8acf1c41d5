//! KNAF policies: `Policy` (a `knaf::PolicyFile`: the model and its provenance, the same files
//! as `cargo xtask train` writes), `train` (through `lab::train`, exactly what the CLI runs, so
//! the same seed and config give the same bytes) and `compose`.

use std::path::{Path, PathBuf};

use knaf::{Observer, PolicyFile, Progress};
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2, PyArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::error::{IntoPy, value_error};
use crate::settings::{sim_settings, train_config};
use crate::shield::shield_arg;

/// A KNAF policy with its provenance.
#[pyclass(module = "kernelnav._native", frozen)]
#[derive(Debug, Clone)]
pub struct Policy {
    file: PolicyFile,
    /// The file it was loaded from or saved to last, for composite provenance.
    label: String,
    summary: Option<lab::RunSummary>,
}

impl Policy {
    fn check_state(&self, got: usize) -> PyResult<()> {
        let p = self.file.model.state_dim();
        if got != p {
            return Err(value_error(format!(
                "observation has {got} values, the policy's state dimension is {p}"
            )));
        }
        Ok(())
    }
}

/// Whether `obs` is a 2-D array (a batch, even an empty one, which numpy would also read as
/// an empty 1-D array).
fn is_batch(obs: &Bound<'_, PyAny>) -> bool {
    obs.getattr("ndim")
        .ok()
        .and_then(|n| n.extract::<usize>().ok())
        == Some(2)
}

fn finite_rows(v: &[f64]) -> PyResult<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(value_error(format!("observation value {i} is not finite"))),
        None => Ok(()),
    }
}

#[pymethods]
impl Policy {
    /// Loads a policy file (written by `cargo xtask train`, `compose` or `Policy.save`).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        Ok(Self {
            file: PolicyFile::load(&path).py()?,
            label: path.display().to_string(),
            summary: None,
        })
    }

    /// Writes the policy file (atomically).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        self.file.save(&path).py()
    }

    /// The bytes of the policy file `save` writes.
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyBytes>> {
        Ok(pyo3::types::PyBytes::new(py, &self.file.to_bytes().py()?))
    }

    /// A policy from the bytes of a policy file (`to_bytes`, or a file's contents); `label`
    /// names it in errors and in composites' provenance.
    #[staticmethod]
    #[pyo3(signature = (data, label = "<bytes>"))]
    fn from_bytes(data: &[u8], label: &str) -> PyResult<Self> {
        Ok(Self {
            file: PolicyFile::from_bytes(data, Path::new(label)).py()?,
            label: label.to_string(),
            summary: None,
        })
    }

    /// Pickling (and `copy.deepcopy`, joblib, Ray): the policy file's bytes and the label.
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        (Bound<'py, pyo3::types::PyBytes>, String),
    )> {
        let me = slf.get();
        let from_bytes = slf.get_type().getattr("from_bytes")?;
        Ok((from_bytes, (me.to_bytes(slf.py())?, me.label.clone())))
    }

    /// Policies are equal when their files' bytes are (model and provenance).
    fn __eq__(&self, other: &Self) -> PyResult<bool> {
        Ok(self.file.to_bytes().py()? == other.file.to_bytes().py()?)
    }

    fn __hash__(&self) -> PyResult<u64> {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        self.file.to_bytes().py()?.hash(&mut h);
        Ok(h.finish())
    }

    /// The deterministic action pi(s), clipped to the action bounds: `obs` (p,) gives (q,),
    /// a batch (n, p) gives (n, q).
    fn act<'py>(&self, py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let m = &self.file.model;
        let (p, q) = (m.state_dim(), m.action_dim());
        if let (false, Ok(one)) = (
            is_batch(obs),
            obs.extract::<PyArrayLike1<'py, f64, AllowTypeChange>>(),
        ) {
            let s = one.as_array().to_vec();
            self.check_state(s.len())?;
            finite_rows(&s)?;
            let mut a = vec![0.0; q];
            m.policy_into(&s, &mut a);
            return Ok(PyArray1::from_vec(py, a).into_any());
        }
        let batch: PyArrayLike2<'py, f64, AllowTypeChange> = obs
            .extract()
            .map_err(|_| value_error("obs: expected an array of shape (p,) or (n, p)"))?;
        let (n, got) = batch.as_array().dim();
        self.check_state(got)?;
        let s: Vec<f64> = batch.as_array().iter().copied().collect();
        finite_rows(&s)?;
        let mut a = vec![0.0; n * q];
        py.detach(|| {
            for (si, ai) in s.chunks_exact(p).zip(a.chunks_exact_mut(q)) {
                m.policy_into(si, ai);
            }
        });
        Ok(PyArray1::from_vec(py, a).reshape([n, q])?.into_any())
    }

    /// The value V(s) of one observation (p,) (a float) or a batch (n, p) (an array (n,)).
    fn value<'py>(&self, py: Python<'py>, obs: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let m = &self.file.model;
        if let (false, Ok(one)) = (
            is_batch(obs),
            obs.extract::<PyArrayLike1<'py, f64, AllowTypeChange>>(),
        ) {
            let s = one.as_array().to_vec();
            self.check_state(s.len())?;
            finite_rows(&s)?;
            return Ok(m.value(&s).into_pyobject(py)?.into_any());
        }
        let batch: PyArrayLike2<'py, f64, AllowTypeChange> = obs
            .extract()
            .map_err(|_| value_error("obs: expected an array of shape (p,) or (n, p)"))?;
        self.check_state(batch.as_array().dim().1)?;
        let s: Vec<f64> = batch.as_array().iter().copied().collect();
        finite_rows(&s)?;
        let v: Vec<f64> = s
            .chunks_exact(m.state_dim())
            .map(|si| m.value(si))
            .collect();
        Ok(PyArray1::from_vec(py, v).into_any())
    }

    /// The model order (atoms of the [V, pi, L] expansion).
    #[getter]
    fn model_order(&self) -> usize {
        self.file.model.model_order()
    }

    /// The state (observation) dimension p.
    #[getter]
    fn state_dim(&self) -> usize {
        self.file.model.state_dim()
    }

    /// The action dimension q.
    #[getter]
    fn action_dim(&self) -> usize {
        self.file.model.action_dim()
    }

    /// Lower and upper action bounds (lists).
    #[getter]
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let (l, h) = self.file.model.action_bounds();
        (l.to_vec(), h.to_vec())
    }

    /// The dictionary (model_order, p).
    fn atoms<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let f = self.file.model.expansion();
        let v: Vec<f64> = (0..f.len()).flat_map(|n| f.atom(n).to_vec()).collect();
        PyArray1::from_vec(py, v).reshape([f.len(), f.dim()])
    }

    /// Where the policy came from: source, seed, steps, crate_version, sim (TOML text) and
    /// config (TOML text, or None for a composite).
    #[getter]
    fn provenance<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = &self.file.provenance;
        let d = PyDict::new(py);
        d.set_item("source", &p.source)?;
        d.set_item("seed", p.seed)?;
        d.set_item("steps", p.steps)?;
        d.set_item("crate_version", &p.crate_version)?;
        d.set_item("sim", toml::to_string(&p.sim).unwrap_or_default())?;
        d.set_item("config", p.config.as_ref().map(knaf::TrainConfig::to_toml))?;
        Ok(d)
    }

    /// For a policy returned by `train`: steps, finish ("solved" or "step-cap"), model order,
    /// loss, the final test's reward, wall time and the training commands the shield replaced
    /// (`interventions`, 0 without `[shielded_training]`); else None.
    #[getter]
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(s) = &self.summary else {
            return Ok(None);
        };
        let d = PyDict::new(py);
        d.set_item("world", &s.world)?;
        d.set_item("seed", s.seed)?;
        d.set_item("steps", s.steps)?;
        d.set_item(
            "finish",
            match s.finish {
                knaf::Finish::Solved => "solved",
                knaf::Finish::StepCap => "step-cap",
            },
        )?;
        d.set_item("model_order", s.model_order)?;
        d.set_item("loss", s.loss)?;
        d.set_item("test_reward", s.test_reward)?;
        d.set_item("wall_s", s.wall_s)?;
        d.set_item("interventions", s.interventions)?;
        Ok(Some(d))
    }

    /// The authors' test protocol in a world (as `cargo xtask eval`; `world`: a world file, the
    /// name of one of the paper's worlds, or a `World`): `steps` steps of
    /// the deterministic policy from a reset with `seed`, resetting after each crash, under the
    /// policy's own simulator settings unless `sim` (a `[sim]` dict) is given. Returns
    /// {"reward", "crashes", "steps", "coverage"} (coverage: distinct 0.5 m cells visited).
    /// `shield` tests the policy behind a scan shield and adds
    /// "shield_replaced", the commands it replaced, and "shield_replaced_share", their share
    /// of the steps: `True` for the settings of the policy's
    /// config's `[shield]` table (or the defaults), as `cargo xtask eval --shield` does, or a
    /// dict of settings.
    #[pyo3(signature = (world, steps = 1000, seed = 0, sim = None, shield = None))]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        world: &Bound<'py, PyAny>,
        steps: i128,
        seed: i128,
        sim: Option<&Bound<'py, PyDict>>,
        shield: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let steps = crate::error::unsigned("steps", steps)?;
        let seed = crate::error::unsigned("seed", seed)?;
        let tmp = tempfile::tempdir().py()?;
        let world = crate::world::world_file(world, tmp.path())?;
        let settings = match sim {
            Some(d) => sim_settings(Some(d))?,
            None => self.file.sim_settings().clone(),
        };
        let protocol = lab::Protocol { steps, seed };
        // `True`: the policy's own [shield] table or the defaults, as `cargo xtask eval
        // --shield`; a dict: those settings.
        let own = shield.is_some_and(|a| a.is_instance_of::<pyo3::types::PyBool>());
        let shield = shield_arg(shield)?.map(|p| match (own, self.file.config()) {
            (true, Some(c)) => c.shield_params(),
            _ => p,
        });
        let model = &self.file.model;
        // The test runs on a thread of its own while this one, with the GIL, looks for Ctrl-C
        // (every 50 ms at most); a KeyboardInterrupt stops the test (knaf::with_stop) and is raised.
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let mut interrupt = None;
        let result = std::thread::scope(|scope| {
            let flag = stop.clone();
            let worker = scope.spawn(|| {
                knaf::with_stop(flag, || {
                    lab::eval(model, &world, &settings, protocol, shield.as_ref())
                })
            });
            let mut wait = std::time::Duration::from_micros(200);
            while !worker.is_finished() {
                py.detach(|| std::thread::sleep(wait));
                wait = (wait * 2).min(std::time::Duration::from_millis(50));
                if interrupt.is_none()
                    && let Err(e) = py.check_signals()
                {
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                    interrupt = Some(e);
                }
            }
            worker.join()
        });
        if let Some(e) = interrupt {
            return Err(e);
        }
        let e = result
            .map_err(|_| PyRuntimeError::new_err("the evaluation thread panicked"))?
            .py()?;
        let d = PyDict::new(py);
        d.set_item("reward", e.result.reward)?;
        d.set_item("crashes", e.result.crashes)?;
        d.set_item("steps", e.result.steps)?;
        d.set_item("coverage", e.result.coverage)?;
        if let (Some(n), Some(share)) = (e.shield_replaced, e.shield_replaced_share()) {
            d.set_item("shield_replaced", n)?;
            d.set_item("shield_replaced_share", share)?;
        }
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "Policy(source={:?}, model_order={}, state_dim={}, action_dim={})",
            self.file.provenance.source,
            self.file.model.model_order(),
            self.file.model.state_dim(),
            self.file.model.action_dim()
        )
    }
}

/// Forwards progress to a Python callable (with the GIL taken for the call only) and stops
/// the run when it returns `False`, raises, or Ctrl-C is pressed.
struct PyObserver {
    callback: Option<Py<PyAny>>,
    error: Option<PyErr>,
}

impl Observer for PyObserver {
    fn progress(&mut self, p: &Progress) -> bool {
        Python::attach(|py| {
            if let Err(e) = py.check_signals() {
                self.error = Some(e);
                return false;
            }
            let Some(cb) = &self.callback else {
                return true;
            };
            let call = || -> PyResult<bool> {
                let d = fields_dict!(
                    py,
                    p,
                    [
                        step,
                        max_steps,
                        episodes,
                        last_reward,
                        bellman_error,
                        model_order,
                        last_test,
                    ]
                );
                let r = cb.call1(py, (d,))?;
                // Only an explicit False stops (None, the usual return, goes on).
                Ok(!r.bind(py).is(&*pyo3::types::PyBool::new(py, false)))
            };
            match call() {
                Ok(go_on) => go_on,
                Err(e) => {
                    self.error = Some(e);
                    false
                }
            }
        })
    }
}

/// Trains a KNAF policy in `world` (a world file, the name of one of the paper's worlds such as
/// "maze" when no file of that name exists, or a `World`; a name or `World` is written to a
/// temporary file, which the provenance then names), exactly as `cargo xtask train --world
/// WORLD [--config C] [--seed S] [--max-steps M] --out OUT` does (the same library call), and
/// returns it. `config`: None (the default config), a TOML path or a dict with its keys;
/// `seed` and `max_steps` override the config's. `out`: the run directory for policy.knaf and
/// checkpoints (a temporary one when None). `init`: start from this policy instead of zero.
/// `progress(dict)` is called every few thousand steps with step, max_steps, episodes,
/// last_reward, bellman_error, model_order and last_test; returning False stops the run
/// (RuntimeError). The GIL is released while training.
#[pyfunction]
#[pyo3(signature = (world, config = None, *, seed = None, max_steps = None, out = None, init = None, progress = None))]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    world: &Bound<'_, PyAny>,
    config: Option<&Bound<'_, PyAny>>,
    seed: Option<i128>,
    max_steps: Option<i128>,
    out: Option<PathBuf>,
    init: Option<&Policy>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Policy> {
    let seed = seed
        .map(|s| crate::error::unsigned("seed", s))
        .transpose()?;
    let max_steps = max_steps
        .map(|s| crate::error::unsigned("max_steps", s))
        .transpose()?;
    let config = train_config(config)?;
    let world_dir = tempfile::tempdir().py()?;
    let world = crate::world::world_file(world, world_dir.path())?;
    let tmp;
    let dir: &Path = match &out {
        Some(d) => d,
        None => {
            tmp = tempfile::tempdir().py()?;
            tmp.path()
        }
    };
    let overrides = lab::Overrides {
        seed,
        max_steps,
        init: init.map(|p| Box::new(p.file.model.clone())),
        ..lab::Overrides::default()
    };
    let job =
        lab::TrainJob::for_world(world, lab::RunDir::new(dir), Some(config), overrides).py()?;
    let policy_path = job.dir.policy();
    let mut observer = PyObserver {
        callback: progress,
        error: None,
    };
    let result = py.detach(|| lab::train(job, &mut observer));
    if let Some(e) = observer.error.take() {
        return Err(e);
    }
    let run = match result {
        Ok(r) => r,
        Err(lab::Error::Training { source, .. })
            if matches!(*source, knaf::Error::Stopped { .. }) =>
        {
            return Err(crate::error::Family::Stopped.err(source.to_string()));
        }
        Err(e) => return Err(crate::error::to_py(e)),
    };
    let file = PolicyFile::load(&policy_path).py()?;
    Ok(Policy {
        file,
        label: if out.is_some() {
            policy_path.display().to_string()
        } else {
            run.job.world.display().to_string()
        },
        summary: Some(run.summary),
    })
}

/// Composes policies into one (Algorithm 2 and its refinements, as `cargo xtask compose`).
/// `method`: "blend" (default), "sequential", "single-pass" or "least-squares"; `eps`: the
/// KOMP budget of the final compression (compose's default when None); `ridge`: the
/// interpolant's ridge; `seed`: the visiting order of the sequential methods; `progress`: a
/// callable given {stage, done, total, atoms} as the work goes on, which stops it by returning
/// False. Ctrl-C stops it too (KeyboardInterrupt).
#[pyfunction]
#[pyo3(signature = (policies, method = "blend", *, eps = None, ridge = None, seed = 0, progress = None))]
#[allow(clippy::too_many_arguments)]
pub fn compose(
    py: Python<'_>,
    policies: Vec<PyRef<'_, Policy>>,
    method: &str,
    eps: Option<f64>,
    ridge: Option<f64>,
    seed: u64,
    progress: Option<Py<PyAny>>,
) -> PyResult<Policy> {
    if policies.is_empty() {
        return Err(value_error("compose needs at least one policy"));
    }
    let spec = lab::CombineSpec {
        method: method.parse().py()?,
        seed,
        ..lab::CombineSpec::default()
    };
    let mut opts = spec.merge().py()?;
    if let Some(e) = eps {
        opts = opts.eps(e);
    }
    if let Some(r) = ridge {
        opts = opts.ridge(r);
    }
    let files: Vec<PolicyFile> = policies.iter().map(|p| p.file.clone()).collect();
    let labels: Vec<String> = policies.iter().map(|p| p.label.clone()).collect();
    let mut error: Option<PyErr> = None;
    let result = py.detach(|| {
        lab::compose_policies_observed(&files, &labels, &opts, &mut |p| {
            Python::attach(|py| {
                let call = || -> PyResult<bool> {
                    py.check_signals()?;
                    let Some(cb) = &progress else {
                        return Ok(true);
                    };
                    let d = pyo3::types::PyDict::new(py);
                    let stage = match p.stage {
                        ::compose::Stage::Targets => "targets",
                        _ => "solve",
                    };
                    d.set_item("stage", stage)?;
                    d.set_item("done", p.done)?;
                    d.set_item("total", p.total)?;
                    d.set_item("atoms", p.atoms)?;
                    let r = cb.call1(py, (d,))?;
                    Ok(!r.bind(py).is(&*pyo3::types::PyBool::new(py, false)))
                };
                call().unwrap_or_else(|e| {
                    error = Some(e);
                    false
                })
            })
        })
    });
    if let Some(e) = error {
        return Err(e);
    }
    let file = match result {
        Err(lab::Error::Compose(::compose::Error::Cancelled)) => {
            return Err(crate::error::Family::Stopped
                .err("composition stopped: the progress callback returned False"));
        }
        r => r.py()?,
    };
    Ok(Policy {
        label: format!("composite of {}", labels.join(" + ")),
        file,
        summary: None,
    })
}
