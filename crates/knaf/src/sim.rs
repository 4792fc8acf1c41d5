//! `SimSettings`: how a `sim2d` environment is built for a training run (the `[sim]` table of a
//! config file), so that sensor, crash rule and robot can be varied without code.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sim2d::{CrashRule, SensorProfile};

use crate::error::{Error, Result, num};

/// The simulator settings of a run. Defaults: the paper's robot task.
///
/// As a `[sim]` table:
///
/// ```toml
/// [sim]
/// profile = "paper"                              # or "gym-gazebo", "sector-min"
/// crash = { rule = "clearance", distance = 0.2 } # or rule = "scan-below"
/// speed = 0.15
/// max_turn_rate = 0.3
/// dt = 0.1
/// range_noise = 0.0
/// max_range = 20.0
/// reset = "spawn"                                # or "spawn-region"
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSettings {
    /// Sensor profile. Default [`SensorProfile::Paper`].
    pub profile: SensorProfile,
    /// Crash rule and distance (finite and > 0). Default [`CrashRule::Clearance`] at 0.2 m.
    pub crash: CrashRule,
    /// Forward speed, m/s, finite and >= 0. Default 0.15.
    pub speed: f64,
    /// Largest turn rate, rad/s, finite and > 0. Default 0.3.
    pub max_turn_rate: f64,
    /// Step length, s, finite and > 0. Default 0.1.
    pub dt: f64,
    /// Standard deviation of Gaussian range noise, m, finite and >= 0. Default 0 (none).
    pub range_noise: f64,
    /// The lidar's longest range, m: farther obstacles and misses read this (a real 2-D lidar
    /// saturates at a few metres); finite and > 0. Default 20.
    pub max_range: f64,
    /// Where a reset puts the robot: the world's spawn (default) or a random pose of its
    /// `[spawn_region]` (randomised resets, for training across a world).
    pub reset: sim2d::ResetMode,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            profile: SensorProfile::Paper,
            crash: CrashRule::default(),
            speed: 0.15,
            max_turn_rate: 0.3,
            dt: 0.1,
            range_noise: 0.0,
            max_range: 20.0,
            reset: sim2d::ResetMode::Spawn,
        }
    }
}

impl SimSettings {
    /// Checks every value against its domain (listed on each field).
    ///
    /// # Errors
    /// [`Error::ConfigValue`] naming the field by its path in a config file
    /// (`sim.range_noise`, `sim.crash.distance`).
    pub fn validate(&self) -> Result<()> {
        self.params(0).map(drop)
    }

    fn check_fields(&self) -> Result<()> {
        let check = |field: &str, v: f64, zero_ok: bool| {
            let ok = v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0));
            if ok {
                Ok(())
            } else {
                Err(Error::ConfigValue {
                    field: format!("sim.{field}"),
                    message: format!(
                        "must be finite and {} 0, got {}",
                        if zero_ok { ">=" } else { ">" },
                        num(v)
                    ),
                })
            }
        };
        check("speed", self.speed, true)?;
        check("max_turn_rate", self.max_turn_rate, false)?;
        check("dt", self.dt, false)?;
        check("range_noise", self.range_noise, true)?;
        check("max_range", self.max_range, false)?;
        check("crash.distance", self.crash.distance(), false)
    }

    /// The environment parameters; `seed` seeds resets and range noise.
    ///
    /// # Errors
    /// [`Error::ConfigValue`] for a value out of its domain (see [`SimSettings::validate`]),
    /// [`Error::Sim`] for what the simulator rejects.
    pub fn params(&self, seed: u64) -> Result<sim2d::EnvParams> {
        self.params_with_limit(seed, None)
    }

    /// [`SimSettings::params`] with episodes truncated after `episode_steps` steps (`None`:
    /// never), as [`crate::TrainConfig::episode_steps`] has training episodes.
    ///
    /// # Errors
    /// As [`SimSettings::params`]; a limit of 0 is [`Error::Sim`].
    pub fn params_with_limit(
        &self,
        seed: u64,
        episode_steps: Option<u64>,
    ) -> Result<sim2d::EnvParams> {
        self.check_fields()?;
        let mut b = sim2d::EnvParams::builder()
            .profile(self.profile)
            .crash(self.crash)
            .speed(self.speed)
            .max_turn_rate(self.max_turn_rate)
            .dt(self.dt)
            .max_range(self.max_range)
            .reset(self.reset)
            .max_steps(episode_steps)
            .seed(seed);
        if self.range_noise > 0.0 {
            b = b.range_noise(self.range_noise, seed);
        }
        Ok(b.build()?)
    }

    /// Loads `world` and builds the environment.
    pub fn env(&self, world: &Path, seed: u64) -> Result<sim2d::Env> {
        self.env_with_limit(world, seed, None)
    }

    /// [`SimSettings::env`] with episodes truncated after `episode_steps` steps (`None`:
    /// never).
    pub fn env_with_limit(
        &self,
        world: &Path,
        seed: u64,
        episode_steps: Option<u64>,
    ) -> Result<sim2d::Env> {
        Ok(sim2d::Env::from_file(
            world,
            self.params_with_limit(seed, episode_steps)?,
        )?)
    }
}
