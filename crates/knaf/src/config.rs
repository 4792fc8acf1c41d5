//! `TrainConfig`: every hyper-parameter of a training run, loadable from a TOML file.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, count, num};
use crate::model::{PiUpdate, Rates};
use crate::schedule::{Domain, Schedule};
use crate::sim::SimSettings;

/// The hyper-parameters of a KNAF training run.
///
/// Two named settings: [`TrainConfig::default`], what `cargo xtask train-all` and `reproduce`
/// train with (written out, key by key, in `configs/default.toml`), and
/// [`TrainConfig::paper`], the paper's robot values exactly (Fig. 3 caption and the authors'
/// robot config). They differ in three keys: `l0` (0.3 against 0.01), `pi_update`
/// (anti-windup against the paper's) and `noise_correlation` (0.9 against 0, white noise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Gaussian bandwidth sigma per state dimension (one value: the same for all), each in
    /// [`BANDWIDTH_RANGE`]. Default 0.75.
    pub bandwidth: Vec<f64>,
    /// Discount, in [0, 1). Default 0.99.
    pub gamma: f64,
    /// Hilbert-norm regulariser (shrink (1 - lambda) per step), in [0, 1). Default 1e-6.
    pub lambda: f64,
    /// L(s) = L_raw(s) + l0 I, finite and > 0 (at 0, L and so pi never move). Default 0.3; the
    /// paper's is 0.01.
    pub l0: f64,
    /// How pi is updated at the action bounds: `"anti-windup"` (the default) or `"paper"`
    /// (the paper's update exactly); see [`PiUpdate`].
    pub pi_update: PiUpdate,
    /// V step size, finite and >= 0 at every step. Default 0.25.
    pub alpha: Schedule,
    /// pi step size, finite and >= 0 at every step. Default 0.25.
    pub beta: Schedule,
    /// L step size, finite and >= 0 at every step. Default 0.001.
    pub zeta: Schedule,
    /// KOMP budget for [V, pi, L], finite and > 0 at every step (at 0 every sample is kept and
    /// the model order grows with the step count). Default 3.0.
    pub eps: Schedule,
    /// Standard deviation of the Gaussian exploration noise added to pi(s), finite and >= 0 at
    /// every step. Default 0.2.
    pub noise: Schedule,
    /// Correlation rho in [0, 1) of the exploration noise from one step to the next: the noise
    /// is the AR(1) process n_t = rho n_(t-1) + sqrt(1 - rho^2) z_t (z_t standard normal, n
    /// carried across episodes), so each step's noise is still N(0, noise^2) but it persists
    /// for about 1 / (1 - rho) steps (the Ornstein-Uhlenbeck exploration of NAF and DDPG).
    /// Default 0.9; 0 is white noise, the paper's a = pi(s) + N(0, noise^2) exactly.
    pub noise_correlation: f64,
    /// Tolerance of the learned density rho (see `Density`), in (0, 1]. Default 0.7.
    pub density_tolerance: f64,
    /// Step cap (any value; 0 runs no step). Default 700,000.
    pub max_steps: u64,
    /// Steps between periodic deterministic tests, >= 1. Default 10,000.
    pub test_interval: u64,
    /// Steps of each test, in [1, [`MAX_TEST_STEPS`]] (the paper's protocol: 1,000).
    pub test_steps: u64,
    /// Stop after this many consecutive perfect tests (reward = test_steps). Default 3; 0 never
    /// stops early.
    pub tests_to_pass: u32,
    /// Steps between checkpoints, >= 1. Default 50,000.
    pub checkpoint_interval: u64,
    /// Window (in steps) of the Bellman-error average, in [1, [`MAX_BELLMAN_WINDOW`]]. Default
    /// 1,000.
    pub bellman_window: u64,
    /// Seed of the run. Default 0.
    pub seed: u64,
    /// Training episodes are truncated after this many steps (>= 1), so that the next starts
    /// where `[sim] reset` puts the robot. Default: none (the paper's): an episode ends only in
    /// a crash. A policy that does not crash, as behind the shield in training, would
    /// otherwise drive one episode from one start for the whole run. Tests ignore it (the
    /// protocol's steps are the test). A config without it writes none, so it reads and
    /// hashes as before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub episode_steps: Option<u64>,
    /// How the simulator is built (the `[sim]` table; domains in [`SimSettings`]). Default: the
    /// paper's robot task.
    pub sim: SimSettings,
    /// The scan shield the policy runs behind when asked to (`cargo xtask eval --shield`,
    /// Python's `evaluate(shield=True)`): the `[shield]` table, every key of
    /// [`sim2d::ShieldParams`] optional. Default: none, and then the shield's defaults are
    /// used. A config without the table writes none, so it reads and hashes as before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shield: Option<sim2d::ShieldParams>,
    /// Training with the shield in the loop (the `[shielded_training]` table; see
    /// [`ShieldedTraining`]): the robot executes the commands of the shield of `[shield]` (or
    /// the shield's defaults), built for the run's robot, and the policy also learns a
    /// penalised transition for each command the shield replaced. Default: none, training
    /// unshielded. A config without the table writes none, so it reads and hashes as before.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shielded_training: Option<ShieldedTraining>,
}

/// Training with the shield in the loop, as intervention-based safe RL does: at every
/// training step the trainer's own shield ([`sim2d::Shield`], built for the environment's
/// robot from the config's `[shield]` table) filters the exploring command a_p; the
/// environment executes what the shield returns, a_e, and the model learns (s, a_e, r, s') as
/// usual. When the shield replaced the command it also learns (s, a_p, `penalty`) as a
/// terminal transition (nothing bootstrapped), so that Q falls where the policy's own
/// commands are unsafe without the robot having to crash there.
///
/// The periodic tests (and lab's checkpoint selection) test the policy alone, unshielded: the
/// aim is a policy that drives without the shield.
///
/// As a table (every key optional):
///
/// ```toml
/// [shielded_training]
/// penalty = -200.0
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShieldedTraining {
    /// Reward of the penalised transition of a replaced command, finite and <= 0. Default
    /// -200, a crash's reward in the paper's task: the shield replaces a command when no
    /// manoeuvre from where it leads stays clear for the shield's horizon, that is when the
    /// command leads to a crash as far as the shield can tell, and the unshielded tests count
    /// it as one.
    pub penalty: f64,
}

impl Default for ShieldedTraining {
    fn default() -> Self {
        ShieldedTraining { penalty: -200.0 }
    }
}

impl Default for TrainConfig {
    /// The settings `cargo xtask train-all` and `reproduce` use: the paper's, except
    /// `l0 = 0.3`, [`PiUpdate::AntiWindup`] and `noise_correlation = 0.9` (see
    /// [`TrainConfig::paper`]).
    fn default() -> Self {
        TrainConfig {
            bandwidth: vec![0.75],
            gamma: 0.99,
            lambda: 1e-6,
            l0: 0.3,
            pi_update: PiUpdate::AntiWindup,
            alpha: 0.25.into(),
            beta: 0.25.into(),
            zeta: 0.001.into(),
            eps: 3.0.into(),
            noise: 0.2.into(),
            noise_correlation: 0.9,
            density_tolerance: 0.7,
            max_steps: 700_000,
            test_interval: 10_000,
            test_steps: 1_000,
            tests_to_pass: 3,
            checkpoint_interval: 50_000,
            bellman_window: 1_000,
            seed: 0,
            episode_steps: None,
            sim: SimSettings::default(),
            shield: None,
            shielded_training: None,
        }
    }
}

impl TrainConfig {
    /// The paper's robot settings exactly: [`TrainConfig::default`] with `l0 = 0.01`, the
    /// paper's pi update ([`PiUpdate::Paper`], no anti-windup) and white exploration noise
    /// (`noise_correlation = 0`).
    #[must_use]
    pub fn paper() -> Self {
        TrainConfig {
            l0: 0.01,
            pi_update: PiUpdate::Paper,
            noise_correlation: 0.0,
            ..TrainConfig::default()
        }
    }

    /// Reads a TOML config file; missing keys take their defaults, unknown keys are errors.
    ///
    /// # Errors
    /// [`Error::Io`] if unreadable; [`Error::ConfigFile`] naming the file for bad TOML, an
    /// unknown key, or a value outside its domain (then with the field's dotted path, as
    /// [`TrainConfig::validate`]: `cfg.toml: alpha.floor: must be finite and >= 0, got NaN`).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let cfg: TrainConfig = toml::from_str(&text).map_err(|e| Error::ConfigFile {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|e| Error::ConfigFile {
            path: path.to_path_buf(),
            message: match e {
                Error::ConfigValue { field, message } => format!("{field}: {message}"),
                e => e.to_string(),
            },
        })?;
        Ok(cfg)
    }

    /// The config as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config always serialises")
    }

    /// Checks every value against its domain (listed on each field), so a config built in code
    /// gets the same checks as one loaded from a file. [`TrainConfig::load`] and
    /// [`crate::Trainer`] call it.
    ///
    /// # Errors
    /// [`Error::ConfigValue`] naming the first field out of its domain by its dotted path
    /// (`alpha.floor`, `sim.range_noise`, `bandwidth[0]`), with the domain and the value.
    pub fn validate(&self) -> Result<()> {
        if self.episode_steps == Some(0) {
            return Err(invalid(
                "episode_steps",
                "must be >= 1 (leave it out for episodes that end only in a crash)".into(),
            ));
        }
        if self.bandwidth.is_empty() {
            return Err(invalid("bandwidth", "needs at least one value".into()));
        }
        for (i, &s) in self.bandwidth.iter().enumerate() {
            let [lo, hi] = BANDWIDTH_RANGE;
            if !(lo..=hi).contains(&s) {
                return Err(invalid(
                    format!("bandwidth[{i}]"),
                    format!(
                        "must be in [{}, {}] (outside it the kernel is 0 or 1 at every pair of \
                         states), got {}",
                        num(lo),
                        num(hi),
                        num(s)
                    ),
                ));
            }
        }
        unit_interval("gamma", self.gamma)?;
        unit_interval("lambda", self.lambda)?;
        if !(self.l0.is_finite() && self.l0 > 0.0) {
            return Err(invalid(
                "l0",
                format!("must be finite and > 0, got {}", num(self.l0)),
            ));
        }
        for (field, s, domain) in [
            ("alpha", &self.alpha, Domain::NonNegative),
            ("beta", &self.beta, Domain::NonNegative),
            ("zeta", &self.zeta, Domain::NonNegative),
            ("eps", &self.eps, Domain::Positive),
            ("noise", &self.noise, Domain::NonNegative),
        ] {
            s.validate(field, domain)?;
        }
        unit_interval("noise_correlation", self.noise_correlation)?;
        if !(self.density_tolerance > 0.0 && self.density_tolerance <= 1.0) {
            return Err(invalid(
                "density_tolerance",
                format!("must be in (0, 1], got {}", num(self.density_tolerance)),
            ));
        }
        steps("test_interval", self.test_interval, u64::MAX, "")?;
        steps(
            "test_steps",
            self.test_steps,
            MAX_TEST_STEPS,
            " (every periodic test runs this many steps)",
        )?;
        steps(
            "checkpoint_interval",
            self.checkpoint_interval,
            u64::MAX,
            "",
        )?;
        steps(
            "bellman_window",
            self.bellman_window,
            MAX_BELLMAN_WINDOW,
            " (the window is kept in memory, 8 bytes a step)",
        )?;
        if let Some(shield) = &self.shield {
            shield.validate()?;
        }
        if let Some(st) = &self.shielded_training
            && !(st.penalty.is_finite() && st.penalty <= 0.0)
        {
            return Err(invalid(
                "shielded_training.penalty",
                format!(
                    "must be finite and <= 0 (the reward learned for a command the shield \
                     replaced), got {}",
                    num(st.penalty)
                ),
            ));
        }
        self.sim.validate()
    }

    /// The settings of the shield this config's policy runs behind: the `[shield]` table, or
    /// the shield's defaults.
    pub fn shield_params(&self) -> sim2d::ShieldParams {
        self.shield.clone().unwrap_or_default()
    }

    /// The bandwidths for a state of dimension `p` (a single value is repeated).
    pub fn bandwidths(&self, p: usize) -> Result<Vec<f64>> {
        match self.bandwidth.len() {
            1 => Ok(vec![self.bandwidth[0]; p]),
            n if n == p => Ok(self.bandwidth.clone()),
            n => Err(Error::Mismatch {
                what: "bandwidth entries (state dimension)",
                expected: p.to_string(),
                got: n.to_string(),
            }),
        }
    }

    /// The rates at step `t`.
    pub fn rates(&self, t: u64) -> Rates {
        Rates {
            gamma: self.gamma,
            lambda: self.lambda,
            alpha: self.alpha.at(t),
            beta: self.beta.at(t),
            zeta: self.zeta.at(t),
            eps: self.eps.at(t),
            pi_update: self.pi_update,
        }
    }
}

/// The domain of every `bandwidth` entry, `[lo, hi]`.
pub const BANDWIDTH_RANGE: [f64; 2] = [1e-6, 1e6];

/// The largest `test_steps`: a periodic test runs this many steps at every `test_interval`.
pub const MAX_TEST_STEPS: u64 = 100_000_000;

/// The largest `bellman_window`: the trainer keeps the window in memory (8 bytes a step, so
/// at most 8 MB).
pub const MAX_BELLMAN_WINDOW: u64 = 1_000_000;

fn invalid(field: impl Into<String>, message: String) -> Error {
    Error::ConfigValue {
        field: field.into(),
        message,
    }
}

/// Checks `v` is in [0, 1).
fn unit_interval(field: &str, v: f64) -> Result<()> {
    if (0.0..1.0).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, format!("must be in [0, 1), got {}", num(v))))
    }
}

/// Checks a step count is in [1, max]; `why` explains the upper bound.
fn steps(field: &str, v: u64, max: u64, why: &str) -> Result<()> {
    if (1..=max).contains(&v) {
        Ok(())
    } else if max == u64::MAX {
        Err(invalid(field, format!("must be >= 1, got {v}")))
    } else {
        Err(invalid(
            field,
            format!("must be in [1, {}]{why}, got {}", count(max), count(v)),
        ))
    }
}

/// Serde for a [`TrainConfig`] field as TOML text, for binary formats: the schedules are
/// untagged, which bincode cannot decode. Reading validates the config.
pub(crate) mod as_toml {
    use serde::{Deserialize, Deserializer, Serializer};

    use super::TrainConfig;

    pub fn serialize<S: Serializer>(c: &TrainConfig, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&c.to_toml())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<TrainConfig, D::Error> {
        parse(&String::deserialize(d)?).map_err(serde::de::Error::custom)
    }

    pub(super) fn parse(text: &str) -> Result<TrainConfig, String> {
        let c: TrainConfig = toml::from_str(text).map_err(|e| e.to_string())?;
        c.validate().map_err(|e| e.to_string())?;
        Ok(c)
    }
}

/// [`as_toml`] for an optional config.
pub(crate) mod option_as_toml {
    use serde::{Deserialize, Deserializer, Serializer};

    use super::TrainConfig;

    pub fn serialize<S: Serializer>(c: &Option<TrainConfig>, s: S) -> Result<S::Ok, S::Error> {
        match c {
            Some(c) => s.serialize_some(&c.to_toml()),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<TrainConfig>, D::Error> {
        Option::<String>::deserialize(d)?
            .map(|text| super::as_toml::parse(&text).map_err(serde::de::Error::custom))
            .transpose()
    }
}
