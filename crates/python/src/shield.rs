//! `Shield`: the scan shield (`sim2d::Shield`) for any scan, and the `shield=` argument the
//! environment and `Policy.evaluate` take (`True`, or a dict of settings).

use numpy::PyArray1;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};

use crate::error::{IntoPy, value_error};
use crate::settings::sim_settings;
use crate::world::PyWorld;

/// The shield settings a dict may set, as the error messages list them.
const KEYS: &str = "horizon, margin, cell, rays, candidates, max_range, unseen_is_free, \
                    pass_fraction, fine, corners";

/// Shield settings from a dict of [`sim2d::ShieldParams`]' fields (missing or `None` keys
/// take their defaults).
fn shield_params(d: &Bound<'_, PyDict>) -> PyResult<sim2d::ShieldParams> {
    let mut p = sim2d::ShieldParams::default();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| PyTypeError::new_err("shield settings: keys must be strings"))?;
        if v.is_none() {
            continue;
        }
        let bad = |e: PyErr| value_error(format!("shield setting {key}: {e}"));
        match key.as_str() {
            "horizon" => p.horizon = v.extract().map_err(bad)?,
            "rays" => p.rays = v.extract().map_err(bad)?,
            "candidates" => p.candidates = v.extract().map_err(bad)?,
            "margin" => p.margin = v.extract().map_err(bad)?,
            "cell" => p.cell = v.extract().map_err(bad)?,
            "max_range" => p.max_range = v.extract().map_err(bad)?,
            "unseen_is_free" => p.unseen_is_free = v.extract().map_err(bad)?,
            "pass_fraction" => p.pass_fraction = v.extract().map_err(bad)?,
            "fine" => p.fine = v.extract().map_err(bad)?,
            "corners" => p.corners = v.extract().map_err(bad)?,
            _ => {
                return Err(value_error(format!(
                    "unknown shield setting {key:?}; expected one of {KEYS}"
                )));
            }
        }
    }
    Ok(p)
}

/// The `shield=` argument: `None` or `False` for no shield, `True` for the defaults, or a
/// dict of settings.
pub fn shield_arg(arg: Option<&Bound<'_, PyAny>>) -> PyResult<Option<sim2d::ShieldParams>> {
    let Some(a) = arg.filter(|a| !a.is_none()) else {
        return Ok(None);
    };
    if a.is_instance_of::<PyBool>() {
        return Ok(a.extract::<bool>()?.then(sim2d::ShieldParams::default));
    }
    let d = a.cast::<PyDict>().map_err(|_| {
        PyTypeError::new_err(format!(
            "shield: expected True, False, None or a dict of settings ({KEYS})"
        ))
    })?;
    shield_params(d).map(Some)
}

/// A shield for the robot and crash distance of `env`.
pub fn build(params: &sim2d::ShieldParams, env: &sim2d::EnvParams) -> PyResult<sim2d::Shield> {
    sim2d::Shield::for_env(params, env).py()
}

/// The scan shield, for scans from anywhere (a simulator, a logged run, a real robot's lidar):
/// before each step it checks the commanded turn rate with the robot's dynamics against the
/// scan and replaces it when no manoeuvre from where it leads stays clear for the look-ahead.
#[pyclass(module = "kernelnav._native", name = "Shield")]
#[derive(Debug)]
pub struct PyShield {
    shield: sim2d::Shield,
    state: sim2d::shield::ShieldState,
    /// The `sim` dict it was built with (a copy), for pickling.
    sim: Option<Py<PyDict>>,
}

#[pymethods]
impl PyShield {
    /// A shield with `settings` (a dict; missing keys take their defaults) for the robot and
    /// crash distance of `sim` (the keys of a config's `[sim]` table, as the environments take).
    #[new]
    #[pyo3(signature = (settings = None, sim = None))]
    fn new(
        settings: Option<&Bound<'_, PyDict>>,
        sim: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let params = match settings {
            Some(d) => shield_params(d)?,
            None => sim2d::ShieldParams::default(),
        };
        let env = sim_settings(sim)?.params(0).py()?;
        let shield = build(&params, &env)?;
        Ok(Self {
            state: shield.state(),
            shield,
            sim: sim.map(|d| d.copy()).transpose()?.map(Bound::unbind),
        })
    }

    /// Pickling (and `copy.deepcopy`): the settings and the `sim` dict. The copy starts as
    /// after `reset()`: the manoeuvre under way is not carried.
    #[allow(clippy::type_complexity)]
    fn __reduce__<'py>(
        slf: &Bound<'py, Self>,
    ) -> PyResult<(
        Bound<'py, PyAny>,
        (Bound<'py, PyDict>, Option<Bound<'py, PyDict>>),
    )> {
        let py = slf.py();
        let me = slf.borrow();
        let sim = me.sim.as_ref().map(|d| d.bind(py).copy()).transpose()?;
        Ok((slf.get_type().into_any(), (me.settings(py)?, sim)))
    }

    /// The angle of each ray of the scan `filter` takes, radians in the robot's frame (0 ahead,
    /// counter-clockwise positive).
    #[getter]
    fn angles<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.shield.lidar().scan_angles())
    }

    /// The range of the shield's own scan, metres: the look-ahead's travel plus the margins
    /// (3.6 m by default), whatever the robot's sensor range; farther hits cannot matter.
    #[getter]
    fn max_range(&self) -> f64 {
        self.shield.lidar().params().max_range
    }

    /// The settings, as a dict `Shield(settings=...)` accepts.
    #[getter]
    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = self.shield.params();
        Ok(fields_dict!(
            py,
            p,
            [
                horizon,
                margin,
                cell,
                rays,
                candidates,
                max_range,
                unseen_is_free,
                pass_fraction,
                fine,
                corners,
            ]
        ))
    }

    /// Forgets the manoeuvre under way: call it when the robot is moved or an episode starts.
    fn reset(&mut self) {
        self.state.reset();
    }

    /// Filters turn rate `action` (rad/s) against `scan`, one range per ray of `angles`
    /// (metres; `inf` or `nan` where a ray returned nothing: a range of 0 is a hit at the
    /// robot). Returns `(turn_rate, replaced, survival)`: the turn rate to apply; whether it
    /// differs from `action` clipped to the turn limit (a command beyond the limit that passes
    /// comes back clipped, not replaced); and the steps its manoeuvre stays clear (for a
    /// command that passed, at least the pass check's look-ahead, `pass_fraction` of the horizon),
    /// capped at the horizon, 0 when the robot is inside the shield's margin already and the
    /// last resort chose (the turn rate nearest `action` that keeps farthest from the hits,
    /// which can be `action` itself).
    fn filter(&mut self, scan: Vec<f64>, action: f64) -> PyResult<(f64, bool, usize)> {
        let n = self.shield.lidar().scan_len();
        if scan.len() != n {
            return Err(value_error(format!(
                "scan has {} ranges, expected {n} (one per ray of Shield.angles)",
                scan.len()
            )));
        }
        if let Some(i) = scan.iter().position(|&r| r < 0.0) {
            return Err(value_error(format!(
                "scan range {i} is {}: ranges must be >= 0 (inf or nan for no return)",
                scan[i]
            )));
        }
        if !action.is_finite() {
            return Err(value_error(format!(
                "action is {}: actions must be finite",
                crate::env::not_finite(action)
            )));
        }
        let v = self.shield.filter(&scan, action, &mut self.state);
        Ok((v.action, v.overridden, v.survival))
    }

    /// The shield's own noiseless scan of `world` from pose `(x, y, yaw)`, as `filter` takes.
    fn scan<'py>(
        &self,
        py: Python<'py>,
        world: &PyWorld,
        pose: (f64, f64, f64),
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (x, y, yaw) = pose;
        if !(x.is_finite() && y.is_finite() && yaw.is_finite()) {
            return Err(value_error(format!(
                "pose ({x}, {y}, {yaw}) must be finite"
            )));
        }
        let s = self
            .shield
            .lidar()
            .scan(&world.world, sim2d::Pose { x, y, yaw });
        Ok(PyArray1::from_vec(py, s))
    }

    fn __repr__(&self) -> String {
        let p = self.shield.params();
        format!(
            "Shield(horizon={}, margin={}, cell={}, rays={}, candidates={})",
            p.horizon, p.margin, p.cell, p.rays, p.candidates
        )
    }
}
