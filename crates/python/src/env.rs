//! `Sim` (one `sim2d::Env`) and `VecSim` (many, stepped in parallel with rayon while the GIL
//! is released), with Gymnasium's step semantics: reward +1 per step and the crash reward on a
//! crash, which terminates the episode (`knaf`'s `Environment` for `sim2d::Env`, the paper's
//! training task). Observations, rewards and actions are `float64`.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyFloat, PyTuple};
use rayon::prelude::*;

use crate::error::{IntoPy, value_error};
use crate::render::rasterise;
use crate::settings::sim_settings;
use crate::shield::shield_arg;
use crate::world::PyWorld;

fn build_env(
    world: &PyWorld,
    settings: Option<&Bound<'_, PyDict>>,
    seed: u64,
) -> PyResult<sim2d::Env> {
    let s = sim_settings(settings)?;
    let params = s.params(seed).py()?;
    sim2d::Env::new(world.world.clone(), params).py()
}

/// "NaN", "inf" or "-inf".
pub(crate) fn not_finite(x: f64) -> String {
    if x.is_nan() {
        "NaN".into()
    } else {
        x.to_string()
    }
}

/// Reads the action(s) of `n` envs with `q` values each from a number, a sequence or an
/// array of any float dtype, into `out` (length n * q), rejecting None and values that are
/// not finite.
fn read_actions(a: &Bound<'_, PyAny>, n: usize, q: usize, out: &mut Vec<f64>) -> PyResult<()> {
    out.clear();
    if a.is_none() {
        return Err(pyo3::exceptions::PyTypeError::new_err(
            "action: expected numbers, got None",
        ));
    }
    if let Ok(arr) = a.cast::<numpy::PyArrayDyn<f64>>() {
        let ro = arr.try_readonly()?;
        match ro.as_slice() {
            Ok(s) => out.extend_from_slice(s),
            Err(_) => out.extend(ro.as_array().iter().copied()),
        }
    } else if let Ok(arr) = a.cast::<numpy::PyArrayDyn<f32>>() {
        let ro = arr.try_readonly()?;
        out.extend(ro.as_array().iter().map(|&x| f64::from(x)));
    } else if a.is_instance_of::<PyFloat>() {
        out.push(a.extract()?);
    } else {
        let arr: numpy::PyArrayLikeDyn<'_, f64, numpy::AllowTypeChange> =
            a.extract().map_err(|_| {
                value_error(format!(
                    "action: expected numbers, got {}",
                    a.get_type().name().map_or("?".into(), |n| n.to_string())
                ))
            })?;
        out.extend(arr.as_array().iter().copied());
    }
    if out.len() != n * q {
        return Err(value_error(if n == 1 {
            format!("action has {} values, expected {q}", out.len())
        } else {
            format!(
                "actions have {} values, expected {n} envs x {q} = {}",
                out.len(),
                n * q
            )
        }));
    }
    // NaN and the infinities alike: an action that is not a number is refused, not clipped.
    if let Some(i) = out.iter().position(|x| !x.is_finite()) {
        return Err(value_error(format!(
            "action value {i} is {}: actions must be finite",
            not_finite(out[i])
        )));
    }
    Ok(())
}

fn rgb_array<'py>(py: Python<'py>, svg: &str) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let img = rasterise(svg)?;
    img.data
        .into_pyarray(py)
        .reshape([img.height, img.width, 3])
}

fn picture_svg(env: &sim2d::Env, px_per_m: f64) -> String {
    sim2d::Picture::new(env.world())
        .scale(px_per_m)
        .lidar(env.pose(), env.params().lidar())
        .to_svg()
}

/// One environment in a world: the core of `kernelnav.KernelNavEnv`.
#[pyclass(module = "kernelnav._native")]
#[derive(Debug)]
pub struct Sim {
    env: sim2d::Env,
    obs: Vec<f64>,
    action: Vec<f64>,
    started: bool,
    /// The scan shield the commands pass, with its scan (noisy as the robot's), as
    /// `knaf::Shielded` runs it.
    shield: Option<(sim2d::Shield, sim2d::ShieldScan)>,
    /// The world it was built from (with its text).
    world: PyWorld,
}

#[pymethods]
impl Sim {
    /// An environment in `world` with simulator settings `settings` (the keys of a config's
    /// `[sim]` table; missing keys take their defaults) and generator seed `seed`. `shield`
    /// (`True` or a dict of settings) passes every command through a scan shield first.
    #[new]
    #[pyo3(signature = (world, settings = None, seed = 0, shield = None))]
    fn new(
        world: &PyWorld,
        settings: Option<&Bound<'_, PyDict>>,
        seed: i128,
        shield: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let seed = crate::error::unsigned("seed", seed)?;
        let env = build_env(world, settings, seed)?;
        let shield = match shield_arg(shield)? {
            Some(p) => {
                let s = crate::shield::build(&p, env.params())?;
                // The robot's own range noise, as the benchmark's shielded envs have it.
                let noise = env.params().lidar().params().noise_std;
                let scan = sim2d::ShieldScan::new(&s, noise, seed).py()?;
                Some((s, scan))
            }
            None => None,
        };
        Ok(Self {
            obs: vec![0.0; env.observation_dim()],
            action: Vec::with_capacity(1),
            env,
            started: false,
            shield,
            world: world.clone(),
        })
    }

    /// Whether commands pass a scan shield.
    #[getter]
    fn shielded(&self) -> bool {
        self.shield.is_some()
    }

    /// Lower and upper bounds of each observation value (lists).
    fn observation_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let b = self.env.observation_bounds();
        (b.low, b.high)
    }

    /// Lower and upper bounds of each action value (lists).
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let b = self.env.action_bounds();
        (b.low, b.high)
    }

    /// The step length in seconds.
    #[getter]
    fn dt(&self) -> f64 {
        self.env.params().robot().dt
    }

    /// Starts an episode; `seed` reseeds the reset and noise generators (`None` continues
    /// them). Returns the first observation.
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<i128>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let seed = seed
            .map(|s| crate::error::unsigned("seed", s))
            .transpose()?;
        if let Some((_, scan)) = &mut self.shield {
            scan.reset();
            if let Some(s) = seed {
                scan.reseed(s);
            }
        }
        self.env.reset_into(seed, &mut self.obs);
        self.started = true;
        Ok(PyArray1::from_slice(py, &self.obs))
    }

    /// One step: `(observation, reward, terminated, truncated, info)`. Behind a shield, `info`
    /// holds `shield_replaced` (whether the shield replaced the command) and `shield_action`
    /// (the turn rate applied).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        if !self.started || self.env.is_done() {
            return Err(PyRuntimeError::new_err(
                "step called before reset or after the episode ended; call reset first",
            ));
        }
        read_actions(action, 1, 1, &mut self.action)?;
        let info = PyDict::new(py);
        let mut u = self.action[0];
        if let Some((shield, scan)) = &mut self.shield {
            let v = scan.filter(shield, self.env.world(), self.env.pose(), u);
            u = v.action;
            info.set_item("shield_replaced", v.overridden)?;
            info.set_item("shield_action", v.action)?;
        }
        let o = self.env.step_into(u, &mut self.obs);
        (
            PyArray1::from_slice(py, &self.obs),
            o.reward,
            o.terminated,
            o.truncated,
            info,
        )
            .into_pyobject(py)
    }

    /// The robot's pose (x, y, yaw).
    #[getter]
    fn pose(&self) -> (f64, f64, f64) {
        let p = self.env.pose();
        (p.x, p.y, p.yaw)
    }

    /// Steps in the current episode.
    #[getter]
    fn episode_steps(&self) -> u64 {
        self.env.episode_steps()
    }

    /// The world.
    #[getter]
    fn world(&self) -> PyWorld {
        self.world.clone()
    }

    /// The world, the robot and its lidar beams as SVG.
    #[pyo3(signature = (px_per_m = 60.0))]
    fn render_svg(&self, px_per_m: f64) -> String {
        picture_svg(&self.env, px_per_m)
    }

    /// The same picture as an `H x W x 3` uint8 image.
    #[pyo3(signature = (px_per_m = 60.0))]
    fn render_rgb<'py>(
        &self,
        py: Python<'py>,
        px_per_m: f64,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        rgb_array(py, &picture_svg(&self.env, px_per_m))
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Outcome {
    reward: f64,
    terminated: bool,
    truncated: bool,
}

/// How a [`VecSim`] resets a copy whose episode ended, as Gymnasium's `AutoresetMode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Autoreset {
    /// The step after an episode ends resets that copy (reward 0, not terminated, not
    /// truncated) instead of applying its action. Gymnasium's default.
    NextStep,
    /// The step that ends an episode resets the copy at once: it returns the first
    /// observation of the next episode, and the last one of the ended episode is kept for
    /// `final_observations`.
    SameStep,
    /// Never: a copy whose episode ended must be reset (with a mask) before it steps again.
    Disabled,
}

impl Autoreset {
    fn parse(name: &str) -> PyResult<Self> {
        match name {
            "next-step" => Ok(Autoreset::NextStep),
            "same-step" => Ok(Autoreset::SameStep),
            "disabled" => Ok(Autoreset::Disabled),
            _ => Err(value_error(format!(
                "autoreset {name:?}: expected \"next-step\", \"same-step\" or \"disabled\""
            ))),
        }
    }
}

/// `n` copies of one environment, stepped in parallel, resetting a copy whose episode ended
/// as its [`Autoreset`] mode says. The core of `kernelnav.KernelNavVectorEnv`.
#[pyclass(module = "kernelnav._native")]
#[derive(Debug)]
pub struct VecSim {
    envs: Vec<sim2d::Env>,
    obs: Vec<f64>,
    outcomes: Vec<Outcome>,
    autoreset: Vec<bool>,
    actions: Vec<f64>,
    max_episode_steps: Option<u64>,
    p: usize,
    started: bool,
    mode: Autoreset,
    /// Same-step mode: the last observation of each copy whose episode the last step ended.
    final_obs: Vec<f64>,
}

/// One copy's state, output slots (observation, final observation) and action, as the step
/// loop zips them.
type Slot<'a> = (
    ((&'a mut sim2d::Env, &'a mut [f64]), &'a mut [f64]),
    ((&'a mut Outcome, &'a mut bool), &'a f64),
);

/// Below this many copies a step runs on the calling thread: a copy's step takes about 0.5 us,
/// and handing the work to rayon's threads costs about 20 us per call on the 2-core machine
/// this was measured on, so parallel steps only pay for thousands of copies (raw `VecSim.step`,
/// env-steps/s, sequential / parallel: 64 copies 1.99M / 0.72M, 1,024 copies 1.96M / 2.02M,
/// 4,096 copies 2.08M / 2.39M; `crates/python/bench/vector.py` for the whole env).
const PARALLEL_FROM: usize = 1024;

impl VecSim {
    fn run(&mut self) {
        let p = self.p;
        let limit = self.max_episode_steps;
        let mode = self.mode;
        let one = |(((env, obs), last), ((out, ended), a)): Slot<'_>| {
            if *ended && mode == Autoreset::NextStep {
                env.reset_into(None, obs);
                *out = Outcome::default();
            } else {
                let o = env.step_into(*a, obs);
                // As Gymnasium's TimeLimit: truncated at the limit even when also terminated.
                let truncated = o.truncated || limit.is_some_and(|m| env.episode_steps() >= m);
                *out = Outcome {
                    reward: o.reward,
                    terminated: o.terminated,
                    truncated,
                };
                if mode == Autoreset::SameStep && (o.terminated || truncated) {
                    last.copy_from_slice(obs);
                    env.reset_into(None, obs);
                }
            }
            *ended = out.terminated || out.truncated;
        };
        // Same-step mode keeps final observations; the others write them nowhere (an empty
        // slot per copy).
        let width = if mode == Autoreset::SameStep { p } else { 0 };
        let n = self.envs.len();
        self.final_obs.resize(n * width, 0.0);
        let mut empty = vec![[0.0f64; 0]; n];
        let finals: Vec<&mut [f64]> = if width > 0 {
            self.final_obs.chunks_mut(width).collect()
        } else {
            empty.iter_mut().map(|e| &mut e[..]).collect()
        };
        if n < PARALLEL_FROM || rayon::current_num_threads() < 2 {
            self.envs
                .iter_mut()
                .zip(self.obs.chunks_mut(p))
                .zip(finals)
                .zip(
                    self.outcomes
                        .iter_mut()
                        .zip(self.autoreset.iter_mut())
                        .zip(&self.actions),
                )
                .for_each(one);
        } else {
            self.envs
                .par_iter_mut()
                .zip(self.obs.par_chunks_mut(p))
                .zip(finals)
                .zip(
                    self.outcomes
                        .par_iter_mut()
                        .zip(self.autoreset.par_iter_mut())
                        .zip(self.actions.par_iter()),
                )
                .with_min_len(n.div_ceil(rayon::current_num_threads().max(1)))
                .for_each(one);
        }
    }

    fn obs_array<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        PyArray1::from_slice(py, &self.obs).reshape([self.envs.len(), self.p])
    }
}

/// The most copies a [`VecSim`] holds (each is a few kilobytes: 65,536 take a few hundred
/// megabytes).
const MAX_ENVS: usize = 1 << 16;

#[pymethods]
impl VecSim {
    /// `num_envs` copies of the environment of [`Sim`], built alike (like `num_envs`
    /// separate `Sim`s with the same arguments; reset seeds make them differ).
    /// `max_episode_steps` truncates episodes (Gymnasium's `TimeLimit`). `autoreset`:
    /// `"next-step"` (Gymnasium's default), `"same-step"` or `"disabled"`.
    #[new]
    #[pyo3(signature = (world, num_envs, settings = None, seed = 0, max_episode_steps = None, autoreset = "next-step"))]
    fn new(
        world: &PyWorld,
        num_envs: i128,
        settings: Option<&Bound<'_, PyDict>>,
        seed: i128,
        max_episode_steps: Option<i128>,
        autoreset: &str,
    ) -> PyResult<Self> {
        let num_envs = crate::error::unsigned_size("num_envs", num_envs)?;
        let seed = crate::error::unsigned("seed", seed)?;
        let max_episode_steps = max_episode_steps
            .map(|s| crate::error::unsigned("max_episode_steps", s))
            .transpose()?;
        let mode = Autoreset::parse(autoreset)?;
        if num_envs == 0 {
            return Err(value_error("num_envs must be at least 1"));
        }
        crate::error::check_size("num_envs", num_envs, MAX_ENVS)?;
        if max_episode_steps == Some(0) {
            return Err(value_error("max_episode_steps must be at least 1"));
        }
        let first = build_env(world, settings, seed)?;
        let p = first.observation_dim();
        let envs = vec![first; num_envs];
        Ok(Self {
            obs: vec![0.0; num_envs * p],
            outcomes: vec![Outcome::default(); num_envs],
            autoreset: vec![false; num_envs],
            actions: Vec::with_capacity(num_envs),
            max_episode_steps,
            p,
            envs,
            started: false,
            mode,
            final_obs: Vec::new(),
        })
    }

    /// The autoreset mode: `"next-step"`, `"same-step"` or `"disabled"`.
    #[getter]
    fn autoreset(&self) -> &'static str {
        match self.mode {
            Autoreset::NextStep => "next-step",
            Autoreset::SameStep => "same-step",
            Autoreset::Disabled => "disabled",
        }
    }

    /// Same-step mode: the last observation (`num_envs x p`; rows of the copies whose episode
    /// the last step did not end are meaningless) and the mask of the copies whose episode it
    /// ended. In the other modes the mask is all false.
    #[allow(clippy::type_complexity)]
    fn final_observations<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>)> {
        let n = self.envs.len();
        let same = self.mode == Autoreset::SameStep && self.final_obs.len() == n * self.p;
        let obs = if same {
            self.final_obs.clone()
        } else {
            vec![0.0; n * self.p]
        };
        let mask: Vec<bool> = self.autoreset.iter().map(|&e| e && same).collect();
        Ok((
            PyArray1::from_vec(py, obs).reshape([n, self.p])?,
            mask.into_pyarray(py),
        ))
    }

    /// The number of copies.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Lower and upper bounds of one copy's observation values (lists).
    fn observation_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let b = self.envs[0].observation_bounds();
        (b.low, b.high)
    }

    /// Lower and upper bounds of one copy's action values (lists).
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let b = self.envs[0].action_bounds();
        (b.low, b.high)
    }

    /// Resets the copies where `mask` is true (all when `None`); `seeds`, one per copy,
    /// reseeds them (`None` continues their generators). Returns all observations
    /// (`num_envs x p`).
    #[pyo3(signature = (seeds = None, mask = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<u64>>,
        mask: Option<Vec<bool>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.envs.len();
        if let Some(s) = &seeds
            && s.len() != n
        {
            return Err(value_error(format!("{} seeds for {n} envs", s.len())));
        }
        if let Some(m) = &mask
            && m.len() != n
        {
            return Err(value_error(format!(
                "reset mask has {} values for {n} envs",
                m.len()
            )));
        }
        if !self.started && mask.as_ref().is_some_and(|m| !m.iter().all(|&b| b)) {
            return Err(PyRuntimeError::new_err(
                "the first reset must reset every env (no mask)",
            ));
        }
        let p = self.p;
        for (i, (env, obs)) in self.envs.iter_mut().zip(self.obs.chunks_mut(p)).enumerate() {
            if mask.as_ref().is_none_or(|m| m[i]) {
                env.reset_into(seeds.as_ref().map(|s| s[i]), obs);
                self.autoreset[i] = false;
                self.outcomes[i] = Outcome::default();
            }
        }
        self.started = true;
        self.obs_array(py)
    }

    /// One step of every copy (actions `num_envs x q`, any float dtype), without the GIL:
    /// `(observations, rewards, terminated, truncated)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        if !self.started {
            return Err(PyRuntimeError::new_err("step called before reset"));
        }
        let n = self.envs.len();
        if self.mode == Autoreset::Disabled {
            let ended: Vec<usize> = (0..n).filter(|&i| self.autoreset[i]).collect();
            if !ended.is_empty() {
                return Err(PyRuntimeError::new_err(format!(
                    "step on envs {ended:?} whose episode ended (autoreset disabled): reset \
                     them first with options={{\"reset_mask\": mask}}"
                )));
            }
        }
        let mut buf = std::mem::take(&mut self.actions);
        let read = read_actions(actions, n, 1, &mut buf);
        self.actions = buf;
        read?;
        py.detach(|| self.run());
        let rewards: Vec<f64> = self.outcomes.iter().map(|o| o.reward).collect();
        let term: Vec<bool> = self.outcomes.iter().map(|o| o.terminated).collect();
        let trunc: Vec<bool> = self.outcomes.iter().map(|o| o.truncated).collect();
        Ok((
            self.obs_array(py)?,
            rewards.into_pyarray(py),
            term.into_pyarray(py),
            trunc.into_pyarray(py),
        ))
    }

    /// Copy `i` as SVG.
    #[pyo3(signature = (i = 0, px_per_m = 60.0))]
    fn render_svg(&self, i: usize, px_per_m: f64) -> PyResult<String> {
        let env = self
            .envs
            .get(i)
            .ok_or_else(|| value_error(format!("env {i} of {}", self.envs.len())))?;
        Ok(picture_svg(env, px_per_m))
    }

    /// Copy `i` as an `H x W x 3` uint8 image.
    #[pyo3(signature = (i = 0, px_per_m = 60.0))]
    fn render_rgb<'py>(
        &self,
        py: Python<'py>,
        i: usize,
        px_per_m: f64,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        rgb_array(py, &self.render_svg(i, px_per_m)?)
    }

    /// The poses of every copy, `num_envs x 3` (x, y, yaw).
    fn poses<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let v: Vec<f64> = self
            .envs
            .iter()
            .flat_map(|e| {
                let p = e.pose();
                [p.x, p.y, p.yaw]
            })
            .collect();
        v.into_pyarray(py).reshape([self.envs.len(), 3])
    }
}
