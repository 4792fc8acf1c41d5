//! The training loop: exploration, updates, periodic deterministic tests, metrics,
//! checkpoints, and the observer that watches it all.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;
use crate::env::Environment;
use crate::error::{Divergence, Error, Result, StepSize};
use crate::guard::Guard;
use crate::model::Knaf;
use crate::trajectory::Recorder;

/// How far a weight of the policy pi may grow, in widths of its action range (high - low),
/// before [`Trainer::run`] stops the run as diverged ([`Divergence::PiWeight`]). pi is clipped
/// to its action range, so a weight of many ranges only cancels others; normal runs stay
/// below about 10 ranges, a pi step size of 1,000 times the default below about 3,000.
pub const PI_WEIGHT_BOUND: f64 = 1e5;

/// How many atoms a run may add to the model order it started with before an order above
/// half the steps run counts as runaway ([`Divergence::ModelOrder`]). Normal runs keep a few
/// hundred atoms over hundreds of thousands of steps.
pub const ORDER_BOUND: usize = 2_000;

/// A non-finite weight, or the first pi weight beyond [`PI_WEIGHT_BOUND`] widths of its action
/// range.
fn weight_runaway(model: &Knaf) -> Option<Divergence> {
    let f = model.expansion().expansion();
    let (low, high) = model.action_bounds();
    let m = f.outputs();
    for w in f.weights().chunks_exact(m) {
        if let Some(k) = w.iter().position(|v| !v.is_finite()) {
            return Some(Divergence::NonFinite {
                what: crate::error::weight_of(k, low.len()),
                value: w[k],
                suspect: None,
            });
        }
        for (i, (l, h)) in low.iter().zip(high).enumerate() {
            let bound = PI_WEIGHT_BOUND * (h - l);
            if w[1 + i].abs() > bound {
                return Some(Divergence::PiWeight {
                    action: i,
                    value: w[1 + i],
                    bound,
                    suspect: None,
                });
            }
        }
    }
    None
}

/// `d` with the step size furthest above the default config's at step `t` as its suspect, when
/// it is a runaway pi weight or a non-finite value and one is above.
fn suspect(d: Divergence, rates: &crate::model::Rates, t: u64) -> Divergence {
    let defaults = TrainConfig::default().rates(t);
    let above = [
        ("alpha", rates.alpha, defaults.alpha),
        ("beta", rates.beta, defaults.beta),
        ("zeta", rates.zeta, defaults.zeta),
    ]
    .into_iter()
    .filter(|&(_, v, d)| d > 0.0 && v > d)
    .max_by(|a, b| (a.1 / a.2).total_cmp(&(b.1 / b.2)))
    .map(|(name, value, default)| StepSize {
        name,
        value,
        default,
    });
    match d {
        Divergence::PiWeight {
            action,
            value,
            bound,
            ..
        } => Divergence::PiWeight {
            action,
            value,
            bound,
            suspect: above,
        },
        Divergence::NonFinite { what, value, .. } if what.contains("step size") => {
            Divergence::NonFinite {
                what,
                value,
                suspect: above,
            }
        }
        d => d,
    }
}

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
    /// Commands the shield replaced in the episode (0 without `[shielded_training]`).
    pub interventions: u64,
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
    /// Training commands the shield replaced since the previous test (since the start for
    /// the first; 0 without `[shielded_training]`): the shield's share over the run even
    /// when it keeps the robot from ever crashing, so that no episode ends.
    pub interventions: u64,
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
    /// Positions visited, in order, if the environment reports them: all of them for a drive
    /// of up to [`TRAJECTORY_POINTS`](crate::TRAJECTORY_POINTS) positions; for a longer one, every `2^k`-th (the
    /// smallest `k` that fits) plus the marked crashes and the last position, so at most
    /// about [`TRAJECTORY_POINTS`](crate::TRAJECTORY_POINTS) whatever the number of steps.
    pub trajectory: Vec<(f64, f64)>,
    /// Indices into `trajectory` where a crash happened: every crash while there are at most
    /// [`CRASH_MARKS`](crate::CRASH_MARKS), else every `2^k`-th crash.
    pub crash_indices: Vec<usize>,
    /// Indices into `trajectory` after which a line through it must break: the drive was
    /// reset (after a crash, marked or not, or a truncation) before the next kept position.
    /// Equal to `crash_indices` for a drive with every crash marked and no truncation.
    pub breaks: Vec<usize>,
    /// Distinct cells of a [`COVERAGE_CELL`]-metre grid that the robot's positions (every one,
    /// not only the kept ones) fell in: how much of the world the drive saw. A robot circling
    /// in place covers a few; 0 if the environment reports no position.
    pub coverage: u64,
}

/// The side of the grid cells [`TestResult::coverage`] counts, metres.
pub const COVERAGE_CELL: f64 = 0.5;

thread_local! {
    /// The flag [`with_stop`] set for this thread.
    static STOP: std::cell::RefCell<Option<std::sync::Arc<std::sync::atomic::AtomicBool>>> =
        const { std::cell::RefCell::new(None) };
}

/// Steps [`evaluate`] takes between two looks at the flag of [`with_stop`].
const STOP_CHECK: u64 = 1024;

/// Runs `f` with `flag` as this thread's stop flag: an [`evaluate`] on this thread (however
/// deep in `f`, on this thread) that sees it set stops within [`STOP_CHECK`] steps with
/// [`Error::Stopped`]. For a caller that must be able to interrupt a long test from another
/// thread (a Ctrl-C in Python, say); the flag is this thread's again after `f` returns.
pub fn with_stop<R>(
    flag: std::sync::Arc<std::sync::atomic::AtomicBool>,
    f: impl FnOnce() -> R,
) -> R {
    let earlier = STOP.with(|s| s.replace(Some(flag)));
    let r = f();
    STOP.with(|s| *s.borrow_mut() = earlier);
    r
}

fn stop_requested() -> bool {
    STOP.with(|s| {
        s.borrow()
            .as_ref()
            .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
    })
}

/// The test protocol of the paper's authors: `steps` steps with the deterministic policy
/// pi(s) (no noise), starting from `env.reset(Some(seed))`; on a terminal state count a crash,
/// reset and go on. Memory does not grow with `steps`: the trajectory is decimated to at most
/// about [`TRAJECTORY_POINTS`](crate::TRAJECTORY_POINTS) positions (see [`TestResult::trajectory`]).
/// Under [`with_stop`], a set flag stops it ([`Error::Stopped`]).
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
        breaks: Vec::new(),
        coverage: 0,
    };
    let mut drive = Recorder::new();
    let mut cells = std::collections::HashSet::new();
    let mut visit = |drive: &mut Recorder, xy: (f64, f64)| {
        drive.push(xy);
        let cell = |v: f64| (v / COVERAGE_CELL).floor() as i64;
        cells.insert((cell(xy.0), cell(xy.1)));
    };
    if let Some(xy) = env.position() {
        visit(&mut drive, xy);
    }
    for step in 0..steps {
        if step % STOP_CHECK == 0 && step > 0 && stop_requested() {
            return Err(Error::Stopped { step });
        }
        policy.act(&obs, &mut a);
        let t = env.step(&a, &mut obs);
        r.reward += t.reward;
        if let Some(xy) = env.position() {
            visit(&mut drive, xy);
        }
        if t.terminated || t.truncated {
            if t.terminated {
                r.crashes += 1;
            }
            drive.cut(t.terminated);
            env.reset(None, &mut obs);
            if let Some(xy) = env.position() {
                visit(&mut drive, xy);
            }
        }
    }
    r.coverage = cells.len() as u64;
    let drive = drive.finish();
    r.trajectory = drive.trajectory;
    r.crash_indices = drive.crash_indices;
    r.breaks = drive.breaks;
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
    /// Commands the shield replaced so far (0 without `[shielded_training]`).
    pub interventions: u64,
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
    /// Called when a checkpoint should be written; the trainer is in a consistent state. Called
    /// every `checkpoint_interval` steps and when the run ends, once per step: a run that ends
    /// on a checkpoint step hands that checkpoint over once.
    fn checkpoint(&mut self, _c: &Checkpoint) -> Result<()> {
        Ok(())
    }
}

/// A borrowed observer observes as the observer it borrows, so that a wrapper (which owns its
/// inner observer) can wrap one the caller keeps.
impl<O: Observer + ?Sized> Observer for &mut O {
    fn progress(&mut self, p: &Progress) -> bool {
        (**self).progress(p)
    }
    fn episode(&mut self, e: &EpisodeRecord) {
        (**self).episode(e);
    }
    fn test(&mut self, t: &TestRecord) {
        (**self).test(t);
    }
    fn checkpoint(&mut self, c: &Checkpoint) -> Result<()> {
        (**self).checkpoint(c)
    }
}

/// An observer that does nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;
impl Observer for Silent {}

/// Everything a training run is apart from its environments: the config, the model, the step,
/// the exploration generator and noise process, the episode in progress, the Bellman-error
/// window, the test streak and the records so far. A [`Trainer`] holds one and a
/// [`Checkpoint`] saves one, so a resumed run continues bit for bit.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainerState {
    /// The config of the run (stored as TOML text: schedules are untagged, which bincode
    /// cannot decode).
    #[serde(with = "crate::config::as_toml")]
    pub config: TrainConfig,
    /// The model.
    pub model: Knaf,
    /// Steps done.
    pub step: u64,
    /// The exploration generator (seed, stream and word position).
    #[serde(with = "rng_state")]
    rng: ChaCha8Rng,
    /// The current observation.
    pub obs: Vec<f64>,
    /// The state of the exploration noise process (one value per action dimension).
    pub noise_state: Vec<f64>,
    /// Steps of the episode in progress.
    pub episode_steps: u64,
    /// Reward so far in the episode in progress.
    pub episode_reward: f64,
    /// Commands the shield replaced so far in the episode in progress.
    pub episode_interventions: u64,
    /// Commands the shield replaced in the whole run.
    pub interventions: u64,
    /// The ring of the last `bellman_window` values of 0.5 delta^2, indexed by step modulo
    /// the window.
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

impl TrainerState {
    /// The windowed Bellman error: the mean of 0.5 delta^2 over the last `bellman_window`
    /// steps (fewer at the start).
    pub fn bellman_error(&self) -> f64 {
        let n = self.step.min(self.bellman_ring.len() as u64).max(1);
        self.bellman_sum / n as f64
    }
}

/// Everything needed to continue a run exactly where it stopped: the trainer's state and the
/// training environment's.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The trainer's state.
    pub state: TrainerState,
    /// Environment state to restore (for `sim2d`: the pose x, y, yaw).
    pub env_state: Vec<f64>,
}

impl Checkpoint {
    /// Checks that the checkpoint is one to continue from: every weight, the observation, the
    /// noise state and the Bellman window finite, and no pi weight beyond [`PI_WEIGHT_BOUND`]
    /// (the weight checks of [`Trainer::run`]'s divergence test, which hands out only
    /// checkpoints that pass).
    ///
    /// # Errors
    /// The [`Divergence`] found.
    pub fn health(&self) -> std::result::Result<(), Divergence> {
        let st = &self.state;
        if let Some(d) = weight_runaway(&st.model) {
            return Err(d);
        }
        for (what, values) in [
            ("the observation", &st.obs[..]),
            ("the exploration noise state", &st.noise_state[..]),
            ("the Bellman-error window", &st.bellman_ring[..]),
            ("the environment state", &self.env_state[..]),
        ] {
            if let Some(&value) = values.iter().find(|v| !v.is_finite()) {
                return Err(Divergence::NonFinite {
                    what,
                    value,
                    suspect: None,
                });
            }
        }
        Ok(())
    }

    /// The checkpoint with its run's config replaced by `config`, to continue with other
    /// settings (smaller step sizes after a divergence, for example). The Bellman-error window
    /// is resized (keeping its latest values); the exploration generator, the noise state and
    /// the episode in progress carry on. The settings fixed in the model (`bandwidth`, `l0`,
    /// `density_tolerance`) cannot change.
    ///
    /// # Errors
    /// [`Error::FixedSetting`] naming a fixed setting that differs, or the config's own
    /// validation error.
    pub fn with_config(mut self, config: TrainConfig) -> Result<Checkpoint> {
        config.validate()?;
        let old = &self.state.config;
        let why = "it is fixed in the model";
        if config.bandwidth != old.bandwidth {
            return Err(Error::FixedSetting {
                field: "bandwidth",
                old: format!("{:?}", old.bandwidth),
                new: format!("{:?}", config.bandwidth),
                why,
            });
        }
        for (field, a, b) in [
            ("l0", old.l0, config.l0),
            (
                "density_tolerance",
                old.density_tolerance,
                config.density_tolerance,
            ),
        ] {
            if a.to_bits() != b.to_bits() {
                return Err(Error::FixedSetting {
                    field,
                    old: a.to_string(),
                    new: b.to_string(),
                    why,
                });
            }
        }
        let st = &mut self.state;
        let window = config.bellman_window as usize;
        if window != st.bellman_ring.len() {
            // Slot (t mod window) holds step t's value: carry over the latest steps that both
            // windows hold.
            let old_w = st.bellman_ring.len() as u64;
            let keep = st.step.min(old_w).min(window as u64);
            let mut ring = vec![0.0; window];
            for t in st.step - keep..st.step {
                ring[(t % window as u64) as usize] = st.bellman_ring[(t % old_w) as usize];
            }
            st.bellman_sum = ring.iter().sum();
            st.bellman_ring = ring;
        }
        st.config = config;
        Ok(self)
    }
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
    state: TrainerState,
    env: E,
    /// The environment of the periodic tests: never behind the guard, so that they test the
    /// policy alone.
    test_env: E,
    /// The shield in front of the training commands (`[shielded_training]`).
    guard: Option<Guard>,
    /// Scratch: the next observation, the action of the step in progress and the command the
    /// guard replaced.
    next_obs: Vec<f64>,
    action: Vec<f64>,
    proposed: Vec<f64>,
    /// The model order beyond which a runaway order is looked for (the starting order plus
    /// [`ORDER_BOUND`]).
    order_bound: usize,
}

/// Checks that `model` fits `env`'s state and action dimensions.
fn check_model<E: Environment>(model: &Knaf, env: &E, what: &'static str) -> Result<()> {
    let p = env.observation_dim();
    let q = env.action_bounds().0.len();
    if model.state_dim() != p || model.action_dim() != q {
        return Err(Error::Mismatch {
            what,
            expected: format!("({p}, {q})"),
            got: format!("({}, {})", model.state_dim(), model.action_dim()),
        });
    }
    Ok(())
}

impl<E: Resumable + Clone> Trainer<E> {
    /// A new run from the zero model (or from `init`, e.g. an existing or composed policy).
    /// With `[shielded_training]` in `cfg`, the training commands pass a shield built for
    /// `env`'s robot ([`Environment::robot`]); the tests run in an unshielded copy of `env`.
    ///
    /// # Errors
    /// The config's validation error; a model or `init` that does not fit `env`;
    /// [`Error::Config`] naming `shielded_training` if the config asks for a shield and `env`
    /// has no robot to shield.
    pub fn new(cfg: TrainConfig, env: E, init: Option<Knaf>) -> Result<Self> {
        cfg.validate()?;
        let guard = Guard::of(&cfg, &env)?;
        let p = env.observation_dim();
        let (low, high) = env.action_bounds();
        let model = match init {
            Some(m) => {
                check_model(&m, &env, "initial policy (state dim, action dim)")?;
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
        let q = model.action_dim();
        let state = TrainerState {
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            bellman_ring: vec![0.0; cfg.bellman_window as usize],
            config: cfg,
            model,
            step: 0,
            obs,
            noise_state: vec![0.0; q],
            episode_steps: 0,
            episode_reward: 0.0,
            episode_interventions: 0,
            interventions: 0,
            bellman_sum: 0.0,
            passes: 0,
            episodes: Vec::new(),
            tests: Vec::new(),
        };
        Ok(Self::from_parts(state, env, test_env, guard))
    }

    /// A trainer over `state`, with the model-order bound and the step buffers for its model.
    fn from_parts(state: TrainerState, env: E, test_env: E, guard: Option<Guard>) -> Self {
        let (p, q) = (state.model.state_dim(), state.model.action_dim());
        Trainer {
            order_bound: state.model.model_order() + ORDER_BOUND,
            state,
            env,
            test_env,
            guard,
            next_obs: vec![0.0; p],
            action: vec![0.0; q],
            proposed: vec![0.0; q],
        }
    }

    /// Continues a run from a checkpoint, in an environment built like the original (behind
    /// the shield again if the checkpoint's config has `[shielded_training]`).
    ///
    /// # Errors
    /// As [`Trainer::new`], and a checkpoint whose sizes or environment state do not fit.
    pub fn resume(ck: Checkpoint, env: E) -> Result<Self> {
        let Checkpoint { state, env_state } = ck;
        state.config.validate()?;
        let mut guard = Guard::of(&state.config, &env)?;
        if let Some(g) = &mut guard {
            // As the uninterrupted run restarted its scan when it handed this checkpoint over.
            g.restart(state.step);
        }
        check_model(
            &state.model,
            &env,
            "checkpoint's model (state dim, action dim)",
        )?;
        let (p, q) = (state.model.state_dim(), state.model.action_dim());
        let sizes = |s: &TrainerState| (s.obs.len(), s.noise_state.len(), s.bellman_ring.len());
        let expected = (p, q, state.config.bellman_window as usize);
        if sizes(&state) != expected {
            return Err(Error::Mismatch {
                what: "checkpoint sizes (observation, noise state, Bellman window)",
                expected: format!("{expected:?}"),
                got: format!("{:?}", sizes(&state)),
            });
        }
        // As a new run does: the test environment is the fresh one, and the training one is
        // reset with the run's seed before its saved state is put back.
        let mut env = env;
        let test_env = env.clone();
        env.reset(Some(state.config.seed), &mut vec![0.0; p]);
        env.restore_state(&env_state)?;
        Ok(Self::from_parts(state, env, test_env, guard))
    }

    /// A checkpoint of the current state.
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            state: self.state.clone(),
            env_state: self.env.save_state(),
        }
    }

    /// Sets how many atoms the run may add to its current model order before an order above
    /// half the steps run counts as runaway (default [`ORDER_BOUND`]).
    pub fn set_order_bound(&mut self, atoms: usize) {
        self.order_bound = self.state.model.model_order() + atoms;
    }

    /// Raises (or lowers) the step cap, so that [`Trainer::run`] can continue a finished run.
    pub fn set_max_steps(&mut self, max_steps: u64) {
        self.state.config.max_steps = max_steps;
    }

    /// The whole state of the run.
    pub fn state(&self) -> &TrainerState {
        &self.state
    }

    /// The model.
    pub fn model(&self) -> &Knaf {
        &self.state.model
    }

    /// The config.
    pub fn config(&self) -> &TrainConfig {
        &self.state.config
    }

    /// Steps done.
    pub fn step(&self) -> u64 {
        self.state.step
    }

    /// Finished episodes.
    pub fn episodes(&self) -> &[EpisodeRecord] {
        &self.state.episodes
    }

    /// Tests so far.
    pub fn tests(&self) -> &[TestRecord] {
        &self.state.tests
    }

    /// The windowed Bellman error (see [`TrainerState::bellman_error`]).
    pub fn bellman_error(&self) -> f64 {
        self.state.bellman_error()
    }

    /// Gives the model back.
    pub fn into_model(self) -> Knaf {
        self.state.model
    }

    /// Runs the deterministic test now.
    pub fn test_now(&mut self) -> Result<TestResult> {
        evaluate(
            &self.state.model,
            &mut self.test_env,
            self.state.config.test_steps,
            self.state.config.seed,
        )
    }

    /// Hands a checkpoint to the observer. The model's factorisations are first recomputed
    /// from scratch, exactly as loading the checkpoint recomputes them, and the shield's scan
    /// (if any) restarted as resuming restarts it, so that a resumed run continues bit for
    /// bit like the uninterrupted one.
    fn checkpoint_to(&mut self, observer: &mut dyn Observer) -> Result<()> {
        self.state.model.refresh()?;
        if let Some(g) = &mut self.guard {
            g.restart(self.state.step);
        }
        observer.checkpoint(&self.checkpoint())
    }

    /// Trains until solved or the step cap, reporting to `observer`.
    ///
    /// Each step acts with pi(s) plus exploration noise and learns (s, a, r, s'). Behind a
    /// shield (`[shielded_training]`) the environment executes the shield's command a_e
    /// instead of the proposal a_p; the model learns (s, a_e, r, s') and, when the shield
    /// replaced a_p, first the terminal transition (s, a_p, penalty) too. The Bellman-error
    /// window holds the executed transitions' errors.
    pub fn run(&mut self, observer: &mut dyn Observer) -> Result<Finish> {
        let q = self.state.model.action_dim();
        let (low, high) = {
            let (l, h) = self.state.model.action_bounds();
            (l.to_vec(), h.to_vec())
        };
        let window = self.state.bellman_ring.len() as u64;
        let rho = self.state.config.noise_correlation;
        let innovation = (1.0 - rho * rho).sqrt();
        // The step of the last checkpoint handed over, so that a run ending on a checkpoint
        // step hands that checkpoint over once, not twice.
        let mut handed = None;
        while self.state.step < self.state.config.max_steps {
            let st = &mut self.state;
            let t = st.step;
            let rates = st.config.rates(t);
            let sd = st.config.noise.at(t);
            st.model.act_into(&st.obs, &mut self.action);
            for i in 0..q {
                let z: f64 = StandardNormal.sample(&mut st.rng);
                // rho = 0: n = z exactly (white noise, the paper's exploration).
                let n = rho * st.noise_state[i] + innovation * z;
                st.noise_state[i] = n;
                self.action[i] = (self.action[i] + sd * n).clamp(low[i], high[i]);
            }
            let mut penalty = None;
            if let Some(g) = &mut self.guard {
                let v = g.filter(&self.env, self.action[0]);
                if v.overridden {
                    self.proposed.copy_from_slice(&self.action);
                    self.action[0] = v.action.clamp(low[0], high[0]);
                    penalty = Some(g.penalty());
                }
            }
            let tr = self.env.step(&self.action, &mut self.next_obs);
            let diverged = |e| match e {
                Error::NonFinite { what, value } => Error::Diverged {
                    step: t,
                    reason: suspect(
                        Divergence::NonFinite {
                            what,
                            value,
                            suspect: None,
                        },
                        &rates,
                        t,
                    ),
                },
                e => e,
            };
            if let Some(r) = penalty {
                // Before the executed transition: this update reuses the similarities of s
                // that acting cached, and the executed one then caches those of s' for the
                // next step.
                st.model
                    .update(&st.obs, &self.proposed, r, None, &rates)
                    .map_err(diverged)?;
                st.episode_interventions += 1;
                st.interventions += 1;
            }
            let s_next = (!tr.terminated).then_some(&self.next_obs[..]);
            let loss = st
                .model
                .update(&st.obs, &self.action, tr.reward, s_next, &rates)
                .map_err(diverged)?
                .loss;
            let order = st.model.model_order();
            let runaway = weight_runaway(&st.model)
                .map(|d| suspect(d, &rates, t))
                .or_else(|| {
                    (order > self.order_bound && 2 * order as u64 > t + 1).then_some(
                        Divergence::ModelOrder {
                            order,
                            steps: t + 1,
                            bound: self.order_bound,
                        },
                    )
                });
            if let Some(reason) = runaway {
                return Err(Error::Diverged { step: t, reason });
            }
            let slot = (t % window) as usize;
            st.bellman_sum += loss - st.bellman_ring[slot];
            st.bellman_ring[slot] = loss;
            if slot == 0 {
                // Re-sum once per window so rounding in the running sum cannot build up.
                st.bellman_sum = st.bellman_ring.iter().sum();
            }
            st.step += 1;
            st.episode_steps += 1;
            st.episode_reward += tr.reward;
            if tr.terminated || tr.truncated {
                let rec = EpisodeRecord {
                    step: st.step,
                    episode: st.episodes.len() as u64,
                    reward: st.episode_reward,
                    length: st.episode_steps,
                    bellman_error: st.bellman_error(),
                    model_order: st.model.model_order(),
                    density_order: st.model.density().len(),
                    interventions: st.episode_interventions,
                };
                st.episodes.push(rec);
                observer.episode(&rec);
                st.episode_steps = 0;
                st.episode_reward = 0.0;
                st.episode_interventions = 0;
                if let Some(g) = &mut self.guard {
                    g.new_episode();
                }
                self.env.reset(None, &mut st.obs);
            } else {
                std::mem::swap(&mut st.obs, &mut self.next_obs);
            }
            if st.step.is_multiple_of(2_000) {
                let p = Progress {
                    step: st.step,
                    max_steps: st.config.max_steps,
                    episodes: st.episodes.len() as u64,
                    last_reward: st.episodes.last().map_or(st.episode_reward, |e| e.reward),
                    bellman_error: st.bellman_error(),
                    model_order: st.model.model_order(),
                    last_test: st.tests.last().map(|t| t.reward),
                    interventions: st.interventions,
                };
                if !observer.progress(&p) {
                    return Err(Error::Stopped { step: st.step });
                }
            }
            if st.step.is_multiple_of(st.config.test_interval) {
                let r = self.test_now()?;
                let st = &mut self.state;
                let before: u64 = st.tests.iter().map(|t| t.interventions).sum();
                let rec = TestRecord {
                    step: st.step,
                    reward: r.reward,
                    crashes: r.crashes,
                    model_order: st.model.model_order(),
                    bellman_error: st.bellman_error(),
                    interventions: st.interventions - before,
                };
                st.tests.push(rec);
                observer.test(&rec);
                if r.crashes == 0 && r.reward >= st.config.test_steps as f64 {
                    st.passes += 1;
                } else {
                    st.passes = 0;
                }
                if st.config.tests_to_pass > 0 && st.passes >= st.config.tests_to_pass {
                    self.checkpoint_to(observer)?;
                    return Ok(Finish::Solved);
                }
            }
            if self
                .state
                .step
                .is_multiple_of(self.state.config.checkpoint_interval)
            {
                self.checkpoint_to(observer)?;
                handed = Some(self.state.step);
            }
        }
        if handed != Some(self.state.step) {
            self.checkpoint_to(observer)?;
        }
        Ok(Finish::StepCap)
    }
}

/// Version 3's checkpoint: [`Checkpoint`] before shielded training (no intervention counts),
/// still read so that a run checkpointed by an earlier build resumes.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
pub(crate) struct CheckpointV3 {
    state: TrainerStateV3,
    env_state: Vec<f64>,
}

/// Version 3's [`TrainerState`]: without `episode_interventions` and `interventions`.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct TrainerStateV3 {
    #[serde(with = "crate::config::as_toml")]
    config: TrainConfig,
    model: Knaf,
    step: u64,
    #[serde(with = "rng_state")]
    rng: ChaCha8Rng,
    obs: Vec<f64>,
    noise_state: Vec<f64>,
    episode_steps: u64,
    episode_reward: f64,
    bellman_ring: Vec<f64>,
    bellman_sum: f64,
    passes: u32,
    episodes: Vec<EpisodeRecordV3>,
    tests: Vec<TestRecordV3>,
}

/// Version 3's [`TestRecord`]: without `interventions`.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct TestRecordV3 {
    step: u64,
    reward: f64,
    crashes: u64,
    model_order: usize,
    bellman_error: f64,
}

/// Version 3's [`EpisodeRecord`]: without `interventions`.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct EpisodeRecordV3 {
    step: u64,
    episode: u64,
    reward: f64,
    length: u64,
    bellman_error: f64,
    model_order: usize,
    density_order: usize,
}

impl From<CheckpointV3> for Checkpoint {
    /// A version-3 run was never shielded: no command was replaced.
    fn from(c: CheckpointV3) -> Self {
        let v = c.state;
        let episodes = v
            .episodes
            .into_iter()
            .map(|e| EpisodeRecord {
                step: e.step,
                episode: e.episode,
                reward: e.reward,
                length: e.length,
                bellman_error: e.bellman_error,
                model_order: e.model_order,
                density_order: e.density_order,
                interventions: 0,
            })
            .collect();
        Checkpoint {
            state: TrainerState {
                config: v.config,
                model: v.model,
                step: v.step,
                rng: v.rng,
                obs: v.obs,
                noise_state: v.noise_state,
                episode_steps: v.episode_steps,
                episode_reward: v.episode_reward,
                episode_interventions: 0,
                interventions: 0,
                bellman_ring: v.bellman_ring,
                bellman_sum: v.bellman_sum,
                passes: v.passes,
                episodes,
                tests: v
                    .tests
                    .into_iter()
                    .map(|t| TestRecord {
                        step: t.step,
                        reward: t.reward,
                        crashes: t.crashes,
                        model_order: t.model_order,
                        bellman_error: t.bellman_error,
                        interventions: 0,
                    })
                    .collect(),
            },
            env_state: c.env_state,
        }
    }
}

/// Serde for the exploration generator: its seed, stream and word position.
mod rng_state {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(rng: &ChaCha8Rng, s: S) -> Result<S::Ok, S::Error> {
        (rng.get_seed(), rng.get_stream(), rng.get_word_pos()).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<ChaCha8Rng, D::Error> {
        let (seed, stream, word_pos) = <([u8; 32], u64, u128)>::deserialize(d)?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(stream);
        rng.set_word_pos(word_pos);
        Ok(rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `c` in version 3's layout (its intervention counts dropped).
    fn as_v3(c: &Checkpoint) -> CheckpointV3 {
        let s = c.state.clone();
        CheckpointV3 {
            state: TrainerStateV3 {
                config: s.config,
                model: s.model,
                step: s.step,
                rng: s.rng,
                obs: s.obs,
                noise_state: s.noise_state,
                episode_steps: s.episode_steps,
                episode_reward: s.episode_reward,
                bellman_ring: s.bellman_ring,
                bellman_sum: s.bellman_sum,
                passes: s.passes,
                episodes: s
                    .episodes
                    .iter()
                    .map(|e| EpisodeRecordV3 {
                        step: e.step,
                        episode: e.episode,
                        reward: e.reward,
                        length: e.length,
                        bellman_error: e.bellman_error,
                        model_order: e.model_order,
                        density_order: e.density_order,
                    })
                    .collect(),
                tests: s
                    .tests
                    .iter()
                    .map(|t| TestRecordV3 {
                        step: t.step,
                        reward: t.reward,
                        crashes: t.crashes,
                        model_order: t.model_order,
                        bellman_error: t.bellman_error,
                    })
                    .collect(),
            },
            env_state: c.env_state.clone(),
        }
    }

    /// A checkpoint written by a build before shielded training (payload version 3) still
    /// loads, with no command replaced, and resumes to the bytes of the uninterrupted run.
    #[test]
    fn version_3_checkpoints_still_load_and_resume() {
        let world =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds/round.toml");
        let env = || sim2d::Env::from_file(&world, sim2d::EnvParams::default()).unwrap();
        let cfg = TrainConfig {
            max_steps: 2_500,
            checkpoint_interval: 1_000,
            test_interval: 1_000,
            ..TrainConfig::default()
        };
        struct First(Option<Checkpoint>);
        impl Observer for First {
            fn checkpoint(&mut self, c: &Checkpoint) -> Result<()> {
                self.0.get_or_insert_with(|| c.clone());
                Ok(())
            }
        }
        let mut full = Trainer::new(cfg, env(), None).unwrap();
        let mut first = First(None);
        full.run(&mut first).unwrap();
        let ck = first.0.unwrap();
        assert!(!ck.state.episodes.is_empty());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v3.knaf");
        rkhs::file::save(&path, crate::CHECKPOINT_KIND, 3, &as_v3(&ck)).unwrap();
        let loaded = Checkpoint::load(&path).unwrap();
        assert_eq!(loaded.state.episodes, ck.state.episodes);
        assert_eq!(loaded.state.tests, ck.state.tests);
        assert!(!ck.state.tests.is_empty());
        assert_eq!(loaded.state.interventions, 0);
        let mut resumed = Trainer::resume(loaded, env()).unwrap();
        resumed.run(&mut Silent).unwrap();
        assert_eq!(resumed.episodes(), full.episodes());
        assert_eq!(
            resumed.model().expansion().expansion().weights(),
            full.model().expansion().expansion().weights()
        );
        // Version 2 is still refused, naming both versions.
        let path2 = dir.path().join("v2.knaf");
        rkhs::file::save(&path2, crate::CHECKPOINT_KIND, 2, &as_v3(&ck)).unwrap();
        let e = Checkpoint::load(&path2).unwrap_err().to_string();
        assert!(
            e.contains("version 2 predates this build's version 4"),
            "{e}"
        );
    }
}
