//! The Gymnasium-style environment: parameters and their builder, `reset`/`step`, and the
//! allocation-free `reset_into`/`step_into` tier for hot loops.

use std::path::Path;
use std::sync::Arc;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, ParamProblem, Result, WorldProblem, finite, positive};
use crate::lidar::{Lidar, LidarParams, SensorProfile};
use crate::pose::Pose;
use crate::robot::RobotParams;
use crate::world::{SPAWN_REGION_TRIES, World};

/// When a step counts as a crash.
///
/// In serde formats (config files) a rule is a table of its name and distance, for example
/// `crash = { rule = "clearance", distance = 0.2 }` or `crash = { rule = "scan-below" }`
/// (`distance` defaults to [`DEFAULT_CRASH_DISTANCE`](crate::world::DEFAULT_CRASH_DISTANCE)); the
/// distance is checked when the environment parameters are built.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(from = "CrashRuleRepr", into = "CrashRuleRepr")]
pub enum CrashRule {
    /// The distance from the robot's centre to the nearest obstacle surface, in any
    /// direction, is below `distance` (default 0.2 m). The default rule.
    Clearance {
        /// Metres.
        distance: f64,
    },
    /// Upstream gym-gazebo's rule: any range `r` of the full scan has `0 < r < distance`. It
    /// misses walls behind the robot and between beams; meant for the `gym-gazebo` profile
    /// (with noise, the noisy ranges are tested, as upstream reads the sensor).
    ScanBelow {
        /// Metres.
        distance: f64,
    },
}

impl CrashRule {
    /// The rules' names, as config files (`crash = { rule = "..." }`) and the command line
    /// spell them; `scan` is accepted for `scan-below` too.
    pub const NAMES: [&'static str; 2] = ["clearance", "scan-below"];

    /// The rule of this name (one of [`CrashRule::NAMES`] or the alias `scan`, exactly as
    /// serde reads the `rule` key) at the default distance,
    /// [`DEFAULT_CRASH_DISTANCE`](crate::world::DEFAULT_CRASH_DISTANCE); `None` for anything else.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Self> {
        use serde::de::IntoDeserializer as _;
        let de: serde::de::value::StrDeserializer<'_, serde::de::value::Error> =
            name.into_deserializer();
        let rule = CrashRuleName::deserialize(de).ok()?;
        Some(
            CrashRuleRepr {
                rule,
                distance: default_crash_distance(),
            }
            .into(),
        )
    }

    /// The rule's name, one of [`CrashRule::NAMES`].
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Clearance { .. } => Self::NAMES[0],
            Self::ScanBelow { .. } => Self::NAMES[1],
        }
    }

    /// The rule's distance, metres.
    #[must_use]
    pub fn distance(self) -> f64 {
        match self {
            Self::Clearance { distance } | Self::ScanBelow { distance } => distance,
        }
    }
}

impl Default for CrashRule {
    fn default() -> Self {
        Self::Clearance {
            distance: crate::world::DEFAULT_CRASH_DISTANCE,
        }
    }
}

impl std::str::FromStr for CrashRule {
    type Err = crate::error::ParseProblem;

    /// [`CrashRule::from_name`], with an error that lists every rule's name.
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        Self::from_name(s).ok_or_else(|| crate::error::ParseProblem::UnknownName {
            what: "crash rule",
            name: s.to_owned(),
            known: crate::error::or_list(&Self::NAMES),
        })
    }
}

/// The serde form of [`CrashRule`]: a plain struct (rather than an internally tagged enum) so
/// that binary formats such as bincode, which cannot decode tagged enums, read it too.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CrashRuleRepr {
    rule: CrashRuleName,
    #[serde(default = "default_crash_distance")]
    distance: f64,
}

#[derive(Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum CrashRuleName {
    Clearance,
    #[serde(alias = "scan")]
    ScanBelow,
}

fn default_crash_distance() -> f64 {
    crate::world::DEFAULT_CRASH_DISTANCE
}

impl From<CrashRuleRepr> for CrashRule {
    fn from(r: CrashRuleRepr) -> Self {
        match r.rule {
            CrashRuleName::Clearance => Self::Clearance {
                distance: r.distance,
            },
            CrashRuleName::ScanBelow => Self::ScanBelow {
                distance: r.distance,
            },
        }
    }
}

impl From<CrashRule> for CrashRuleRepr {
    fn from(c: CrashRule) -> Self {
        let rule = match c {
            CrashRule::Clearance { .. } => CrashRuleName::Clearance,
            CrashRule::ScanBelow { .. } => CrashRuleName::ScanBelow,
        };
        Self {
            rule,
            distance: c.distance(),
        }
    }
}

/// Where `reset` puts the robot. In serde formats: `"spawn"`, `"spawn-region"` or `"viable"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ResetMode {
    /// The world's spawn pose (the paper's setup). The default.
    #[default]
    Spawn,
    /// A uniformly random pose of the world's `[spawn_region]` that passes the crash check,
    /// drawn from the reset generator (rejection sampling). The region only bounds where the
    /// robot may be put: a pose that passes the crash check may still face a wall too close to
    /// turn away, or lie outside the world's walls; see [`ResetMode::Viable`].
    SpawnRegion,
    /// A uniformly random pose of the world's viability kernel (see [`crate::Drivability`]):
    /// in the free region connected to the spawn, from where this robot can drive forever.
    /// The kernel is computed once, when the environment is built (tens to hundreds of
    /// milliseconds), and shared by its clones.
    Viable,
}

/// Environment parameters, validated by [`EnvParamsBuilder::build`]. Defaults: the paper's
/// task (see [`RobotParams`], [`SensorProfile::Paper`], [`CrashRule::Clearance`] at 0.2 m,
/// reward +1 per step and -200 on a crash, no step limit, reset to spawn, seed 0).
#[derive(Clone, Debug)]
pub struct EnvParams {
    robot: RobotParams,
    lidar: Lidar,
    crash: CrashRule,
    step_reward: f64,
    crash_reward: f64,
    max_steps: Option<u64>,
    reset: ResetMode,
    seed: u64,
}

impl Default for EnvParams {
    fn default() -> Self {
        EnvParamsBuilder::default()
            .build()
            .expect("the defaults are valid")
    }
}

impl EnvParams {
    /// A builder starting from the defaults.
    pub fn builder() -> EnvParamsBuilder {
        EnvParamsBuilder::default()
    }

    /// The robot parameters.
    #[must_use]
    pub fn robot(&self) -> &RobotParams {
        &self.robot
    }

    /// The validated lidar.
    #[must_use]
    pub fn lidar(&self) -> &Lidar {
        &self.lidar
    }

    /// The crash rule.
    #[must_use]
    pub fn crash(&self) -> CrashRule {
        self.crash
    }

    /// `(per step, on crash)` rewards.
    #[must_use]
    pub fn rewards(&self) -> (f64, f64) {
        (self.step_reward, self.crash_reward)
    }

    /// The step limit after which an episode is truncated, if any.
    #[must_use]
    pub fn max_steps(&self) -> Option<u64> {
        self.max_steps
    }

    /// The reset mode.
    #[must_use]
    pub fn reset_mode(&self) -> ResetMode {
        self.reset
    }

    /// The seed of the reset generator used until `reset(Some(seed))` replaces it.
    #[must_use]
    pub fn seed(&self) -> u64 {
        self.seed
    }
}

/// Builder for [`EnvParams`]; every setter has the documented default of [`EnvParams`].
#[derive(Clone, Debug)]
#[must_use]
pub struct EnvParamsBuilder {
    robot: RobotParams,
    lidar: LidarParams,
    crash: CrashRule,
    step_reward: f64,
    crash_reward: f64,
    max_steps: Option<u64>,
    reset: ResetMode,
    seed: u64,
}

impl Default for EnvParamsBuilder {
    fn default() -> Self {
        Self {
            robot: RobotParams::default(),
            lidar: LidarParams::paper(),
            crash: CrashRule::default(),
            step_reward: 1.0,
            crash_reward: -200.0,
            max_steps: None,
            reset: ResetMode::Spawn,
            seed: 0,
        }
    }
}

/// One builder setter per [`RobotParams`] field, each setting that field alone.
macro_rules! robot_setters {
    ($( #[doc = $doc:literal] $field:ident, )*) => {
        $(
            #[doc = $doc]
            pub fn $field(mut self, value: f64) -> Self {
                self.robot.$field = value;
                self
            }
        )*
    };
}

impl EnvParamsBuilder {
    /// All robot parameters at once.
    pub fn robot(mut self, robot: RobotParams) -> Self {
        self.robot = robot;
        self
    }
    robot_setters! {
        /// Forward speed, m/s.
        speed,
        /// Turn-rate clip, rad/s.
        max_turn_rate,
        /// Seconds per step.
        dt,
        /// Body radius, metres.
        radius,
    }
    /// Use a sensor profile (replaces any lidar settings made so far).
    pub fn profile(mut self, profile: SensorProfile) -> Self {
        self.lidar = LidarParams::profile(profile);
        self
    }
    /// Use custom lidar parameters.
    pub fn lidar(mut self, lidar: LidarParams) -> Self {
        self.lidar = lidar;
        self
    }
    /// Lidar maximum range, metres.
    pub fn max_range(mut self, r: f64) -> Self {
        self.lidar.max_range = r;
        self
    }
    /// Gaussian range noise: standard deviation (metres) and seed.
    pub fn range_noise(mut self, std: f64, seed: u64) -> Self {
        self.lidar.noise_std = std;
        self.lidar.noise_seed = seed;
        self
    }
    /// The crash rule.
    pub fn crash(mut self, rule: CrashRule) -> Self {
        self.crash = rule;
        self
    }
    /// Rewards per surviving step and on a crash.
    pub fn rewards(mut self, step: f64, crash: f64) -> Self {
        self.step_reward = step;
        self.crash_reward = crash;
        self
    }
    /// Truncate episodes after this many steps (`None`: never, the paper's setup).
    pub fn max_steps(mut self, limit: Option<u64>) -> Self {
        self.max_steps = limit;
        self
    }
    /// Where `reset` puts the robot.
    pub fn reset(mut self, mode: ResetMode) -> Self {
        self.reset = mode;
        self
    }
    /// Seed of the reset generator.
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Validates and builds.
    ///
    /// # Errors
    /// [`Error::InvalidParam`] naming the first bad parameter.
    pub fn build(self) -> Result<EnvParams> {
        self.robot.validate()?;
        positive("crash distance", self.crash.distance())?;
        finite("step reward", self.step_reward)?;
        finite("crash reward", self.crash_reward)?;
        if self.max_steps == Some(0) {
            return Err(ParamProblem::ZeroStepLimit.into());
        }
        Ok(EnvParams {
            robot: self.robot,
            lidar: Lidar::new(self.lidar)?,
            crash: self.crash,
            step_reward: self.step_reward,
            crash_reward: self.crash_reward,
            max_steps: self.max_steps,
            reset: self.reset,
            seed: self.seed,
        })
    }
}

/// A box `[low, high]` per dimension (Gymnasium's `Box` space).
#[derive(Clone, Debug, PartialEq)]
pub struct Bounds {
    /// Lower bounds.
    pub low: Vec<f64>,
    /// Upper bounds.
    pub high: Vec<f64>,
}

/// What [`Env::step`] returns.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub observation: Vec<f64>,
    /// +1 (default) for a safe step, -200 (default) for a crash.
    pub reward: f64,
    /// The robot crashed; the episode is over.
    pub terminated: bool,
    /// The step limit was reached without a crash; the episode is over.
    pub truncated: bool,
}

/// What [`Env::step_into`] returns: a [`Step`] without the observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// The reward.
    pub reward: f64,
    /// The robot crashed.
    pub terminated: bool,
    /// The step limit was reached.
    pub truncated: bool,
}

impl StepOutcome {
    /// `terminated || truncated`: call `reset` before stepping again.
    #[must_use]
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// The lidar robot task in one world.
///
/// Action: the turn rate `w` (rad/s), clipped to `[-max_turn_rate, max_turn_rate]`; the robot
/// drives at the constant forward speed along the exact arc for `dt`. Observation: the lidar's
/// observed beams (5 for both profiles). Deterministic given the seeds; `Send + Sync`, and
/// cheap to `clone` (the world is shared through an [`Arc`]), so many copies run in parallel.
#[derive(Clone, Debug)]
pub struct Env {
    world: Arc<World>,
    params: EnvParams,
    pose: Pose,
    scratch: Vec<f64>,
    scan: Vec<f64>,
    steps: u64,
    done: bool,
    /// A lower bound on the clearance at `pose` (the clearance is 1-Lipschitz in position, so
    /// after moving `d` metres it drops by at most `d`); the exact query runs only when the
    /// bound falls below the crash distance. `-inf` = unknown.
    clearance_lb: f64,
    reset_rng: ChaCha8Rng,
    noise_rng: ChaCha8Rng,
    /// The viability kernel's poses, for [`ResetMode::Viable`].
    viable: Option<crate::drivability::ViableSampler>,
}

/// How far the exact clearance query in `step_into` looks (metres): farther obstacles only
/// make the lower bound `CLEARANCE_CAP`, which still skips the next `(CAP - 0.2) / 0.015` = 53
/// queries at the default speed.
const CLEARANCE_CAP: f64 = 1.0;

fn noise_rng(noise_seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(noise_seed);
    rng.set_stream(stream);
    rng
}

/// The rays of the full scan [`Env::new`] casts from the spawn pose.
pub const SPAWN_SCAN_RAYS: usize = 360;

impl Env {
    /// An environment in `world`, placed at the spawn pose (call [`Env::reset`] to start).
    ///
    /// # Errors
    /// [`Error::InvalidWorld`] when the spawn pose is closer to an obstacle than the crash
    /// distance, or random resets are asked for and the world has no usable spawn region.
    pub fn new(world: impl Into<Arc<World>>, params: EnvParams) -> Result<Self> {
        let world = world.into();
        let invalid = |problem| Error::InvalidWorld {
            path: world.origin().to_owned(),
            problem,
        };
        if params.reset == ResetMode::SpawnRegion && world.spawn_region().is_none() {
            return Err(invalid(WorldProblem::NoSpawnRegion));
        }
        world
            .check_clearance(params.crash.distance())
            .map_err(invalid)?;
        // A full scan from the spawn must see something: a robot outside every wall reads its
        // maximum range on every beam and can never crash.
        let range = params.lidar().params().max_range;
        let spawn = world.spawn();
        let sees = (0..SPAWN_SCAN_RAYS).any(|k| {
            let a = std::f64::consts::TAU * k as f64 / SPAWN_SCAN_RAYS as f64;
            world
                .cast_ray(spawn.x, spawn.y, a.cos(), a.sin(), range)
                .is_some()
        });
        if !sees {
            return Err(invalid(WorldProblem::SpawnSeesNothing {
                x: spawn.x,
                y: spawn.y,
                range,
            }));
        }
        let viable = if params.reset == ResetMode::Viable {
            let lattice = crate::LatticeParams {
                robot: params.robot,
                crash_distance: params.crash.distance(),
                ..crate::LatticeParams::default()
            };
            let sampler = crate::Drivability::check(&world, &lattice)?.sampler();
            if sampler.is_empty() {
                return Err(invalid(WorldProblem::NoViablePose));
            }
            Some(sampler)
        } else {
            None
        };
        let lidar = params.lidar();
        let mut env = Self {
            viable,
            pose: world.spawn(),
            scratch: vec![0.0; lidar.scratch_len()],
            scan: vec![0.0; lidar.scan_len()],
            steps: 0,
            done: false,
            clearance_lb: f64::NEG_INFINITY,
            reset_rng: ChaCha8Rng::seed_from_u64(params.seed),
            noise_rng: noise_rng(lidar.params().noise_seed, params.seed),
            world,
            params,
        };
        env.update_scan();
        Ok(env)
    }

    /// Loads a world file and builds an environment in it.
    ///
    /// # Errors
    /// As [`World::load`] and [`Env::new`].
    pub fn from_file(path: impl AsRef<Path>, params: EnvParams) -> Result<Self> {
        Self::new(World::load(path)?, params)
    }

    /// The world.
    #[must_use]
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The shared world, for building more environments in it.
    #[must_use]
    pub fn world_arc(&self) -> &Arc<World> {
        &self.world
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &EnvParams {
        &self.params
    }

    /// Length of an observation.
    #[must_use]
    pub fn observation_dim(&self) -> usize {
        self.params.lidar.observation_len()
    }

    /// Length of an action (1: the turn rate).
    #[must_use]
    pub fn action_dim(&self) -> usize {
        1
    }

    /// Observation bounds: each beam in `[0, max_range]` (or up to `inf_value` with
    /// [`crate::lidar::MissReading::Infinity`]).
    #[must_use]
    pub fn observation_bounds(&self) -> Bounds {
        let n = self.observation_dim();
        Bounds {
            low: vec![0.0; n],
            high: vec![self.params.lidar.observation_high(); n],
        }
    }

    /// Action bounds: `[-max_turn_rate, max_turn_rate]`.
    #[must_use]
    pub fn action_bounds(&self) -> Bounds {
        let w = self.params.robot.max_turn_rate;
        Bounds {
            low: vec![-w],
            high: vec![w],
        }
    }

    /// The robot's pose.
    #[must_use]
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// The full scan at the current pose (all ranges, with noise if configured).
    #[must_use]
    pub fn scan(&self) -> &[f64] {
        &self.scan
    }

    /// The current observation (allocating).
    #[must_use]
    pub fn observation(&self) -> Vec<f64> {
        let mut obs = vec![0.0; self.observation_dim()];
        self.observe_into(&mut obs);
        obs
    }

    /// The current observation into `obs` (length [`Env::observation_dim`]).
    #[track_caller]
    pub fn observe_into(&self, obs: &mut [f64]) {
        self.params.lidar.observe_into(&self.scan, obs);
    }

    /// Steps taken in the current episode.
    #[must_use]
    pub fn episode_steps(&self) -> u64 {
        self.steps
    }

    /// `true` once the episode has terminated or been truncated.
    #[must_use]
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Distance from the robot's centre to the nearest obstacle surface.
    #[must_use]
    pub fn clearance(&self) -> f64 {
        self.world.clearance(self.pose.x, self.pose.y)
    }

    /// Whether the crash rule fires at the current pose and scan.
    #[must_use]
    pub fn is_crashed(&self) -> bool {
        match self.params.crash {
            CrashRule::Clearance { distance } => {
                self.world.is_within(self.pose.x, self.pose.y, distance)
            }
            CrashRule::ScanBelow { distance } => self.scan.iter().any(|&r| r > 0.0 && r < distance),
        }
    }

    /// Moves the robot to `pose` and rescans, without touching the episode state (for
    /// inspecting a world by hand, and tests).
    pub fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
        self.clearance_lb = f64::NEG_INFINITY;
        self.update_scan();
    }

    fn update_scan(&mut self) {
        let lidar = &self.params.lidar;
        lidar.scan_into(&self.world, self.pose, &mut self.scratch, &mut self.scan);
        lidar.add_noise(&mut self.noise_rng, &mut self.scan);
    }

    /// Starts an episode and returns its first observation.
    ///
    /// `seed: Some(s)` reseeds the reset generator with `s` and restarts the noise generator
    /// on stream `s` of its own seed, so the same `s` gives the same episode; `None` continues
    /// the generators. With [`ResetMode::SpawnRegion`] the pose is drawn from the region (at
    /// most 10,000 draws; if none passes the crash check, which validation makes practically
    /// impossible, the spawn pose is used).
    pub fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        let mut obs = vec![0.0; self.observation_dim()];
        self.reset_into(seed, &mut obs);
        obs
    }

    /// [`Env::reset`] writing the observation into `obs` (no allocation).
    #[track_caller]
    pub fn reset_into(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        if let Some(s) = seed {
            self.reset_rng = ChaCha8Rng::seed_from_u64(s);
            self.noise_rng = noise_rng(self.params.lidar.params().noise_seed, s);
        }
        self.pose = match self.params.reset {
            ResetMode::Spawn => self.world.spawn(),
            ResetMode::SpawnRegion => self
                .world
                .sample_free_pose(
                    &mut self.reset_rng,
                    self.params.crash.distance(),
                    SPAWN_REGION_TRIES,
                )
                .unwrap_or_else(|| self.world.spawn()),
            ResetMode::Viable => self
                .viable
                .as_ref()
                .and_then(|v| v.sample(&mut self.reset_rng))
                .unwrap_or_else(|| self.world.spawn()),
        };
        self.steps = 0;
        self.done = false;
        self.clearance_lb = f64::NEG_INFINITY;
        self.update_scan();
        self.observe_into(obs);
    }

    /// One control step with turn rate `action` (rad/s, clipped).
    ///
    /// # Panics
    /// If the episode is over (call [`Env::reset`]) or `action` is NaN.
    #[track_caller]
    pub fn step(&mut self, action: f64) -> Step {
        let mut observation = vec![0.0; self.observation_dim()];
        let StepOutcome {
            reward,
            terminated,
            truncated,
        } = self.step_into(action, &mut observation);
        Step {
            observation,
            reward,
            terminated,
            truncated,
        }
    }

    /// [`Env::step`] writing the observation into `obs` (length [`Env::observation_dim`]):
    /// no allocation, for hot loops.
    ///
    /// # Panics
    /// If the episode is over, `action` is NaN or `obs` has the wrong length.
    #[track_caller]
    #[inline]
    pub fn step_into(&mut self, action: f64, obs: &mut [f64]) -> StepOutcome {
        assert!(
            !self.done,
            "Env::step after the episode ended; call reset first"
        );
        assert!(!action.is_nan(), "Env::step: action is NaN");
        let robot = &self.params.robot;
        self.pose = robot.step(self.pose, robot.clip(action));
        // The arc is at least as long as the displacement.
        self.clearance_lb -= robot.step_length();
        self.update_scan();
        self.observe_into(obs);
        self.steps += 1;
        let terminated = match self.params.crash {
            CrashRule::Clearance { distance } => {
                if self.clearance_lb < distance {
                    self.clearance_lb = self.world.clearance_capped(
                        self.pose.x,
                        self.pose.y,
                        CLEARANCE_CAP.max(distance),
                    );
                }
                self.clearance_lb < distance
            }
            CrashRule::ScanBelow { .. } => self.is_crashed(),
        };
        let truncated = !terminated && self.params.max_steps.is_some_and(|m| self.steps >= m);
        self.done = terminated || truncated;
        StepOutcome {
            reward: if terminated {
                self.params.crash_reward
            } else {
                self.params.step_reward
            },
            terminated,
            truncated,
        }
    }
}
