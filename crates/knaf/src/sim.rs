//! `SimSettings`: how a `sim2d` environment is built for a training run (the `[sim]` table of a
//! config file), so that sensor, crash rule and robot can be varied without code.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::Result;

/// The sensor profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Profile {
    /// 5 beams at -68, -34, 0, 34, 68 degrees (the paper's text).
    #[default]
    Paper,
    /// The upstream gym-gazebo laser: 20 interpolated ranges over +-135 degrees, beams 0, 4, 8,
    /// 12, 16 observed.
    GymGazebo,
}

/// The crash rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Crash {
    /// Distance from the robot centre to the nearest obstacle, in any direction, below 0.2 m.
    #[default]
    Clearance,
    /// Any range of the full scan below 0.2 m (upstream gym-gazebo; misses what the scan
    /// cannot see).
    Scan,
}

/// The simulator settings of a run. Defaults: the paper's robot task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSettings {
    /// Sensor profile. Default `paper`.
    pub profile: Profile,
    /// Crash rule. Default `clearance`.
    pub crash: Crash,
    /// Crash distance in metres. Default 0.2.
    pub crash_distance: f64,
    /// Forward speed, m/s. Default 0.15.
    pub speed: f64,
    /// Largest turn rate, rad/s. Default 0.3.
    pub max_turn_rate: f64,
    /// Step length, s. Default 0.1.
    pub dt: f64,
    /// Standard deviation of Gaussian range noise, m. Default 0 (none).
    pub range_noise: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        SimSettings {
            profile: Profile::Paper,
            crash: Crash::Clearance,
            crash_distance: 0.2,
            speed: 0.15,
            max_turn_rate: 0.3,
            dt: 0.1,
            range_noise: 0.0,
        }
    }
}

impl SimSettings {
    /// The environment parameters; `seed` seeds resets and range noise.
    pub fn params(&self, seed: u64) -> Result<sim2d::EnvParams> {
        let profile = match self.profile {
            Profile::Paper => sim2d::SensorProfile::Paper,
            Profile::GymGazebo => sim2d::SensorProfile::GymGazebo,
        };
        let crash = match self.crash {
            Crash::Clearance => sim2d::CrashRule::Clearance {
                distance: self.crash_distance,
            },
            Crash::Scan => sim2d::CrashRule::ScanBelow {
                distance: self.crash_distance,
            },
        };
        let mut b = sim2d::EnvParams::builder()
            .profile(profile)
            .crash(crash)
            .speed(self.speed)
            .max_turn_rate(self.max_turn_rate)
            .dt(self.dt)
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
