//! The training loop: exploration, updates, periodic deterministic tests, metrics,
//! checkpoints, and the observer that watches it all.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;
use crate::env::Environment;
use crate::error::{Error, Result};
use crate::model::Knaf;

/// One finished training episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Training step at the end of the episode.
    pub step: u64,
    /// Episode number, from 0.
    pub episode: u64,
    /// Sum of rewards.
    pub reward: f64,
    /// Steps in the episode.
    pub length: u64,
    /// Mean of 0.5 delta^2 over the last `bellman_window` steps.
    pub bellman_error: f64,
    /// Model order of [V, pi, L].
    pub model_order: usize,
    /// Atoms of the density rho.
    pub density_order: usize,
}

/// One periodic deterministic test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TestRecord {
    /// Training step of the test.
    pub step: u64,
    /// Test reward (1000 - 201 crashes for the robot task).
    pub reward: f64,
    /// Crashes during the test.
    pub crashes: u64,
    /// Model order at the test.
    pub model_order: usize,
    /// Bellman error at the test.
    pub bellman_error: f64,
}

/// The result of the test protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct TestResult {
    /// Sum of rewards over the test.
    pub reward: f64,
    /// Terminal states reached (each followed by a reset).
    pub crashes: u64,
    /// Steps run.
    pub steps: u64,
    /// Positions visited, if the environment reports them.
    pub trajectory: Vec<(f64, f64)>,
    /// Indices into `trajectory` where a crash happened.
    pub crash_indices: Vec<usize>,
}

/// The test protocol of the paper's authors: `steps` steps with the deterministic policy
/// pi(s) (no noise), starting from `env.reset(Some(seed))`; on a terminal state count a crash,
/// reset and go on.
pub fn evaluate<C: Controller + ?Sized, E: Environment + ?Sized>(
    policy: &C,
    env: &mut E,
    steps: u64,
    seed: u64,
) -> Result<TestResult> {
    let p = env.observation_dim();
    if p != policy.state_dim() {
        return Err(Error::Mismatch {
            what: "state dimension (policy vs environment)",
            expected: policy.state_dim().to_string(),
            got: p.to_string(),
        });
    }
    let mut obs = vec![0.0; p];
    let mut a = vec![0.0; policy.action_dim()];
    env.reset(Some(seed), &mut obs);
    let mut r = TestResult {
        reward: 0.0,
        crashes: 0,
        steps,
        trajectory: Vec::new(),
        crash_indices: Vec::new(),
    };
    if let Some(xy) = env.position() {
        r.trajectory.push(xy);
    }
    for _ in 0..steps {
        policy.act(&obs, &mut a);
        let t = env.step(&a, &mut obs);
        r.reward += t.reward;
        if let Some(xy) = env.position() {
            r.trajectory.push(xy);
        }
        if t.terminated || t.truncated {
            if t.terminated {
                r.crashes += 1;
                r.crash_indices.push(r.trajectory.len().saturating_sub(1));
            }
            env.reset(None, &mut obs);
            if let Some(xy) = env.position() {
                r.trajectory.push(xy);
            }
        }
    }
    Ok(r)
}

/// Anything that maps a state to a deterministic action: a [`Knaf`] model (pi(s), clipped),
/// or a controller built from several (such as switching between policies).
pub trait Controller {
    /// The state dimension.
    fn state_dim(&self) -> usize;
    /// The action dimension.
    fn action_dim(&self) -> usize;
    /// Writes the action at state `s` into `out`.
    fn act(&self, s: &[f64], out: &mut [f64]);
}

impl Controller for Knaf {
    fn state_dim(&self) -> usize {
        Knaf::state_dim(self)
    }
    fn action_dim(&self) -> usize {
        Knaf::action_dim(self)
    }
    fn act(&self, s: &[f64], out: &mut [f64]) {
        self.policy_into(s, out);
    }
}

/// A snapshot of a run in progress, for progress displays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Steps done.
    pub step: u64,
    /// The step cap.
    pub max_steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Reward of the last finished episode.
    pub last_reward: f64,
    /// Windowed Bellman error.
    pub bellman_error: f64,
    /// Model order.
    pub model_order: usize,
    /// The last test's reward, if any.
    pub last_test: Option<f64>,
}

/// Watches a training run. Every method has a default that does nothing; returning `false`
/// from [`Observer::progress`] stops the run (with [`Error::Stopped`]).
pub trait Observer {
    /// Called every few thousand steps.
    fn progress(&mut self, _p: &Progress) -> bool {
        true
    }
    /// Called at the end of each episode.
    fn episode(&mut self, _e: &EpisodeRecord) {}
    /// Called after each periodic test.
    fn test(&mut self, _t: &TestRecord) {}
    /// Called when a checkpoint should be written; the trainer is in a consistent state.
    fn checkpoint(&mut self, _c: &Checkpoint) -> Result<()> {
        Ok(())
    }
}

/// An observer that does nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;
impl Observer for Silent {}

/// Everything needed to continue a run exactly where it stopped.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The config of the run (stored as TOML: schedules are untagged, which bincode cannot
    /// decode).
    #[serde(with = "crate::config::as_toml")]
    pub config: TrainConfig,
    /// The model.
    pub model: Knaf,
    /// Steps done.
    pub step: u64,
    /// The exploration generator: its word position (its seed is the config's).
    pub rng_word_pos: u128,
    /// The current observation.
    pub obs: Vec<f64>,
    /// The state of the exploration noise process (one value per action dimension).
    pub noise_state: Vec<f64>,
    /// Environment state to restore (for `sim2d`: the pose x, y, yaw).
    pub env_state: Vec<f64>,
    /// Steps and reward of the episode in progress.
    pub episode_steps: u64,
    /// Reward so far in the episode in progress.
    pub episode_reward: f64,
    /// The ring of recent 0.5 delta^2 values.
    pub bellman_ring: Vec<f64>,
    /// Their running sum, exactly as the run had it.
    pub bellman_sum: f64,
    /// Consecutive perfect tests so far.
    pub passes: u32,
    /// All finished episodes.
    pub episodes: Vec<EpisodeRecord>,
    /// All tests.
    pub tests: Vec<TestRecord>,
}

/// An environment whose state can be saved into and restored from a checkpoint.
pub trait Resumable: Environment {
    /// The state to save.
    fn save_state(&self) -> Vec<f64>;
    /// Restores a saved state (mid-episode).
    fn restore_state(&mut self, state: &[f64]) -> Result<()>;
}

impl Resumable for sim2d::Env {
    fn save_state(&self) -> Vec<f64> {
        let p = self.pose();
        vec![p.x, p.y, p.yaw]
    }
    fn restore_state(&mut self, s: &[f64]) -> Result<()> {
        if s.len() != 3 || s.iter().any(|v| !v.is_finite()) {
            return Err(Error::Mismatch {
                what: "sim2d checkpoint state (x, y, yaw)",
                expected: "3 finite numbers".into(),
                got: format!("{s:?}"),
            });
        }
        self.set_pose(sim2d::Pose {
            x: s[0],
            y: s[1],
            yaw: s[2],
        });
        Ok(())
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Finish {
    /// `tests_to_pass` consecutive perfect tests.
    Solved,
    /// The step cap was reached.
    StepCap,
}

/// A training run of [`Knaf`] in an environment.
#[derive(Debug, Clone)]
pub struct Trainer<E> {
    cfg: TrainConfig,
    model: Knaf,
    env: E,
    test_env: E,
    rng: ChaCha8Rng,
    step: u64,
    obs: Vec<f64>,
    next_obs: Vec<f64>,
    action: Vec<f64>,
    noise_state: Vec<f64>,
    episode_steps: u64,
    episode_reward: f64,
    ring: Vec<f64>,
    ring_sum: f64,
    passes: u32,
    episodes: Vec<EpisodeRecord>,
    tests: Vec<TestRecord>,
}

impl<E: Resumable + Clone> Trainer<E> {
    /// A new run from the zero model (or from `init`, e.g. an existing or composed policy).
    pub fn new(cfg: TrainConfig, env: E, init: Option<Knaf>) -> Result<Self> {
        cfg.validate()?;
        let p = env.observation_dim();
        let (low, high) = env.action_bounds();
        let model = match init {
            Some(m) => {
                if m.state_dim() != p || m.action_dim() != low.len() {
                    return Err(Error::Mismatch {
                        what: "initial policy (state dim, action dim)",
                        expected: format!("({p}, {})", low.len()),
                        got: format!("({}, {})", m.state_dim(), m.action_dim()),
                    });
                }
                m
            }
            None => Knaf::new(
                rkhs::Gaussian::new(cfg.bandwidths(p)?)?,
                low,
                high,
                cfg.l0,
                cfg.density_tolerance,
            )?,
        };
        let mut env = env;
        let test_env = env.clone();
        let mut obs = vec![0.0; p];
        env.reset(Some(cfg.seed), &mut obs);
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let q = model.action_dim();
        Ok(Trainer {
            ring: vec![0.0; cfg.bellman_window as usize],
            cfg,
            model,
            env,
            test_env,
            rng,
            step: 0,
            next_obs: vec![0.0; p],
            obs,
            action: vec![0.0; q],
            noise_state: vec![0.0; q],
            episode_steps: 0,
            episode_reward: 0.0,
            ring_sum: 0.0,
            passes: 0,
            episodes: Vec::new(),
            tests: Vec::new(),
        })
    }

    /// Continues a run from a checkpoint, in an environment built like the original.
    pub fn resume(ck: Checkpoint, env: E) -> Result<Self> {
        let mut t = Trainer::new(ck.config.clone(), env, Some(ck.model))?;
        if ck.obs.len() != t.obs.len()
            || ck.bellman_ring.len() != t.ring.len()
            || ck.noise_state.len() != t.noise_state.len()
        {
            return Err(Error::Mismatch {
                what: "checkpoint sizes",
                expected: t.obs.len().to_string(),
                got: ck.obs.len().to_string(),
            });
        }
        t.env.restore_state(&ck.env_state)?;
        t.rng.set_word_pos(ck.rng_word_pos);
        t.step = ck.step;
        t.obs = ck.obs;
        t.noise_state = ck.noise_state;
        t.episode_steps = ck.episode_steps;
        t.episode_reward = ck.episode_reward;
        t.ring_sum = ck.bellman_sum;
        t.ring = ck.bellman_ring;
        t.passes = ck.passes;
        t.episodes = ck.episodes;
        t.tests = ck.tests;
        Ok(t)
    }

    /// A checkpoint of the current state.
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            config: self.cfg.clone(),
            model: self.model.clone(),
            step: self.step,
            rng_word_pos: self.rng.get_word_pos(),
            obs: self.obs.clone(),
            noise_state: self.noise_state.clone(),
            env_state: self.env.save_state(),
            episode_steps: self.episode_steps,
            episode_reward: self.episode_reward,
            bellman_ring: self.ring.clone(),
            bellman_sum: self.ring_sum,
            passes: self.passes,
            episodes: self.episodes.clone(),
            tests: self.tests.clone(),
        }
    }

    /// Raises (or lowers) the step cap, so that [`Trainer::run`] can continue a finished run.
    pub fn set_max_steps(&mut self, max_steps: u64) {
        self.cfg.max_steps = max_steps;
    }

    /// The model.
    pub fn model(&self) -> &Knaf {
        &self.model
    }

    /// The config.
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// Steps done.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Finished episodes.
    pub fn episodes(&self) -> &[EpisodeRecord] {
        &self.episodes
    }

    /// Tests so far.
    pub fn tests(&self) -> &[TestRecord] {
        &self.tests
    }

    /// The windowed Bellman error.
    pub fn bellman_error(&self) -> f64 {
        let n = self.step.min(self.ring.len() as u64).max(1);
        self.ring_sum / n as f64
    }

    /// Gives the model back.
    pub fn into_model(self) -> Knaf {
        self.model
    }

    /// Runs the deterministic test now.
    pub fn test_now(&mut self) -> Result<TestResult> {
        evaluate(
            &self.model,
            &mut self.test_env,
            self.cfg.test_steps,
            self.cfg.seed,
        )
    }

    /// Hands a checkpoint to the observer. The model's factorisations are first recomputed
    /// from scratch, exactly as loading the checkpoint recomputes them, so that a resumed run
    /// continues bit for bit like the uninterrupted one.
    fn checkpoint_to(&mut self, observer: &mut dyn Observer) -> Result<()> {
        self.model.refresh()?;
        observer.checkpoint(&self.checkpoint())
    }

    /// Trains until solved or the step cap, reporting to `observer`.
    pub fn run(&mut self, observer: &mut dyn Observer) -> Result<Finish> {
        let q = self.model.action_dim();
        let (low, high) = {
            let (l, h) = self.model.action_bounds();
            (l.to_vec(), h.to_vec())
        };
        let window = self.ring.len() as u64;
        let rho = self.cfg.noise_correlation;
        let innovation = (1.0 - rho * rho).sqrt();
        while self.step < self.cfg.max_steps {
            let t = self.step;
            let rates = self.cfg.rates(t);
            let sd = self.cfg.noise.at(t);
            self.model.act_into(&self.obs, &mut self.action);
            for i in 0..q {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                // rho = 0: n = z exactly (white noise, the paper's exploration).
                let n = rho * self.noise_state[i] + innovation * z;
                self.noise_state[i] = n;
                self.action[i] = (self.action[i] + sd * n).clamp(low[i], high[i]);
            }
            let tr = self.env.step(&self.action, &mut self.next_obs);
            let info = self
                .model
                .update(
                    &self.obs,
                    &self.action,
                    tr.reward,
                    &self.next_obs,
                    tr.terminated,
                    &rates,
                )
                .map_err(|e| match e {
                    Error::Diverged { what, value, .. } => Error::Diverged {
                        step: t,
                        what,
                        value,
                    },
                    other => other,
                })?;
            let be = 0.5 * info.delta * info.delta;
            let slot = (t % window) as usize;
            self.ring_sum += be - self.ring[slot];
            self.ring[slot] = be;
            if slot == 0 {
                // Re-sum once per window so rounding in the running sum cannot build up.
                self.ring_sum = self.ring.iter().sum();
            }
            self.step += 1;
            self.episode_steps += 1;
            self.episode_reward += tr.reward;
            if tr.terminated || tr.truncated {
                let rec = EpisodeRecord {
                    step: self.step,
                    episode: self.episodes.len() as u64,
                    reward: self.episode_reward,
                    length: self.episode_steps,
                    bellman_error: self.bellman_error(),
                    model_order: self.model.model_order(),
                    density_order: self.model.density().len(),
                };
                self.episodes.push(rec);
                observer.episode(&rec);
                self.episode_steps = 0;
                self.episode_reward = 0.0;
                self.env.reset(None, &mut self.obs);
            } else {
                std::mem::swap(&mut self.obs, &mut self.next_obs);
            }
            if self.step.is_multiple_of(2_000) {
                let p = Progress {
                    step: self.step,
                    max_steps: self.cfg.max_steps,
                    episodes: self.episodes.len() as u64,
                    last_reward: self
                        .episodes
                        .last()
                        .map_or(self.episode_reward, |e| e.reward),
                    bellman_error: self.bellman_error(),
                    model_order: self.model.model_order(),
                    last_test: self.tests.last().map(|t| t.reward),
                };
                if !observer.progress(&p) {
                    return Err(Error::Stopped { step: self.step });
                }
            }
            if self.step.is_multiple_of(self.cfg.test_interval) {
                let r = self.test_now()?;
                let rec = TestRecord {
                    step: self.step,
                    reward: r.reward,
                    crashes: r.crashes,
                    model_order: self.model.model_order(),
                    bellman_error: self.bellman_error(),
                };
                self.tests.push(rec);
                observer.test(&rec);
                if r.crashes == 0 && r.reward >= self.cfg.test_steps as f64 {
                    self.passes += 1;
                } else {
                    self.passes = 0;
                }
                if self.cfg.tests_to_pass > 0 && self.passes >= self.cfg.tests_to_pass {
                    self.checkpoint_to(observer)?;
                    return Ok(Finish::Solved);
                }
            }
            if self.step.is_multiple_of(self.cfg.checkpoint_interval) {
                self.checkpoint_to(observer)?;
            }
        }
        self.checkpoint_to(observer)?;
        Ok(Finish::StepCap)
    }
}
