//! `SimSettings`: how a `sim2d` environment is built for a training run (the `[sim]` table of a
//! config file), so that sensor, crash rule and robot can be varied without code.

use std::path::Path;

use serde::{Deserialize, Serialize};
use sim2d::{CrashRule, SensorProfile};

use crate::error::Result;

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
    /// Crash rule and distance. Default [`CrashRule::Clearance`] at 0.2 m.
    pub crash: CrashRule,
    /// Forward speed, m/s. Default 0.15.
    pub speed: f64,
    /// Largest turn rate, rad/s. Default 0.3.
    pub max_turn_rate: f64,
    /// Step length, s. Default 0.1.
    pub dt: f64,
    /// Standard deviation of Gaussian range noise, m. Default 0 (none).
    pub range_noise: f64,
    /// The lidar's longest range, m: farther obstacles and misses read this (a real 2-D lidar
    /// saturates at a few metres). Default 20.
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
    /// The environment parameters; `seed` seeds resets and range noise.
    pub fn params(&self, seed: u64) -> Result<sim2d::EnvParams> {
        let mut b = sim2d::EnvParams::builder()
            .profile(self.profile)
            .crash(self.crash)
            .speed(self.speed)
            .max_turn_rate(self.max_turn_rate)
            .dt(self.dt)
            .max_range(self.max_range)
            .reset(self.reset)
            .seed(seed);
        if self.range_noise > 0.0 {
            b = b.range_noise(self.range_noise, seed);
        }
        Ok(b.build()?)
    }

    /// Loads `world` and builds the environment.
    pub fn env(&self, world: &Path, seed: u64) -> Result<sim2d::Env> {
        Ok(sim2d::Env::from_file(world, self.params(seed)?)?)
    }
}
