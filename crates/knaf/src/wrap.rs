//! Environment wrappers over [`Environment`], beside the `sim2d` glue in `env.rs`: actuation
//! noise, and the scan shield in front of a robot's commands.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use sim2d::{Pose, Shield, ShieldScan, World};

use crate::env::{Environment, Transition};
use crate::error::{Error, Result};

/// An environment whose actions get Gaussian noise before they are applied.
#[derive(Debug, Clone)]
pub struct ActuationNoise<E> {
    inner: E,
    normal: Normal<f64>,
    rng: ChaCha8Rng,
    noisy: Vec<f64>,
}

impl<E> ActuationNoise<E> {
    /// Wraps `inner`, adding N(0, `sigma`^2) to every action component; `seed` seeds the noise.
    ///
    /// # Errors
    /// [`Error::Config`] naming `turn_noise` if `sigma` is negative or not finite.
    pub fn new(inner: E, sigma: f64, seed: u64) -> Result<Self> {
        let normal = Normal::new(0.0, sigma).map_err(|e| Error::Config {
            what: "turn_noise",
            message: format!("must be a finite standard deviation >= 0, got {sigma}: {e}"),
        })?;
        Ok(ActuationNoise {
            inner,
            normal,
            rng: ChaCha8Rng::seed_from_u64(seed),
            noisy: Vec::new(),
        })
    }
}

impl<E: Environment> Environment for ActuationNoise<E> {
    fn observation_dim(&self) -> usize {
        self.inner.observation_dim()
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.inner.action_bounds()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        self.inner.reset(seed, obs);
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Transition {
        self.noisy.clear();
        for a in action {
            self.noisy.push(a + self.normal.sample(&mut self.rng));
        }
        self.inner.step(&self.noisy, obs)
    }
    fn position(&self) -> Option<(f64, f64)> {
        self.inner.position()
    }
    fn robot(&self) -> Option<&dyn Robot> {
        self.inner.robot()
    }
}

/// An environment with a robot in a world: what [`Shielded`] and the trainer's shield
/// ([`crate::ShieldedTraining`]) scan.
pub trait Robot: Environment {
    /// The world.
    fn world(&self) -> &World;
    /// The robot's pose.
    fn pose(&self) -> Pose;
    /// The environment's parameters (the robot, crash rule and lidar a shield is built for).
    fn params(&self) -> &sim2d::EnvParams;
}

impl Robot for sim2d::Env {
    fn world(&self) -> &World {
        sim2d::Env::world(self)
    }
    fn pose(&self) -> Pose {
        sim2d::Env::pose(self)
    }
    fn params(&self) -> &sim2d::EnvParams {
        sim2d::Env::params(self)
    }
}

impl<E: Robot> Robot for ActuationNoise<E> {
    fn world(&self) -> &World {
        self.inner.world()
    }
    fn pose(&self) -> Pose {
        self.inner.pose()
    }
    fn params(&self) -> &sim2d::EnvParams {
        self.inner.params()
    }
}

/// An environment whose commands pass a [`Shield`] first: before each step the shield's own
/// lidar scans the world at the robot's pose (with the same range noise as the robot's, when
/// there is any) and the filter may replace the command.
#[derive(Debug, Clone)]
pub struct Shielded<'s, E> {
    inner: E,
    shield: &'s Shield,
    scan: ShieldScan,
    overridden: u64,
    steps: u64,
}

impl<'s, E: Robot> Shielded<'s, E> {
    /// Wraps `inner`, built with `env`, in `shield`; `range_noise` (m) and `seed` set the
    /// noise of the shield's scan.
    ///
    /// # Errors
    /// If the shield was built for another robot or crash distance than `env`'s, or the noise
    /// is out of its domain.
    pub fn new(
        inner: E,
        shield: &'s Shield,
        env: &sim2d::EnvParams,
        range_noise: f64,
        seed: u64,
    ) -> Result<Self> {
        shield.check_env(env)?;
        Ok(Shielded {
            inner,
            scan: ShieldScan::new(shield, range_noise, seed)?,
            shield,
            overridden: 0,
            steps: 0,
        })
    }

    /// Steps whose command the shield replaced, and steps in all.
    pub fn overrides(&self) -> (u64, u64) {
        (self.overridden, self.steps)
    }
}

impl<E: Robot> Environment for Shielded<'_, E> {
    fn observation_dim(&self) -> usize {
        self.inner.observation_dim()
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.inner.action_bounds()
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        self.scan.reset();
        if let Some(s) = seed {
            // As the robot's own noise: a seeded reset restarts the stream.
            self.scan.reseed(s);
        }
        self.inner.reset(seed, obs);
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Transition {
        let v = self.scan.filter(
            self.shield,
            self.inner.world(),
            self.inner.pose(),
            action[0],
        );
        self.overridden += u64::from(v.overridden);
        self.steps += 1;
        let t = self.inner.step(&[v.action], obs);
        if t.terminated || t.truncated {
            self.scan.reset();
        }
        t
    }
    fn position(&self) -> Option<(f64, f64)> {
        self.inner.position()
    }
    fn robot(&self) -> Option<&dyn Robot> {
        self.inner.robot()
    }
}
