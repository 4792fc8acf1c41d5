//! [`Guard`]: the scan shield a [`crate::Trainer`] puts in front of its training commands when
//! the config has `[shielded_training]` ([`crate::ShieldedTraining`]).

use sim2d::{Shield, ShieldScan, Verdict};

use crate::config::TrainConfig;
use crate::env::Environment;
use crate::error::{Error, Result};

/// The trainer's shield: the filter built for the training environment's robot and its scan
/// (buffers, the manoeuvre under way, the noise stream), with the penalty of a replaced
/// command. The trainer's test environment has none: tests run the policy alone.
#[derive(Debug, Clone)]
pub(crate) struct Guard {
    shield: Shield,
    scan: ShieldScan,
    seed: u64,
    penalty: f64,
}

/// Mixed with the step into the seed of the scan's noise stream restarted at a checkpoint.
const RESTART_MIX: u64 = 0x9E37_79B9_7F4A_7C15;

impl Guard {
    /// The guard `cfg` asks for in front of `env`'s commands (`None` without
    /// `[shielded_training]`): the shield of `cfg`'s `[shield]` table (or the defaults) for
    /// `env`'s robot, its scan with the robot's own range noise, seeded with `cfg.seed`.
    ///
    /// # Errors
    /// [`Error::Config`] naming `shielded_training` if `env` has no robot in a world or more
    /// than one action dimension (the shield filters a turn rate); what building the shield
    /// returns.
    pub(crate) fn of<E: Environment + ?Sized>(cfg: &TrainConfig, env: &E) -> Result<Option<Self>> {
        let Some(st) = &cfg.shielded_training else {
            return Ok(None);
        };
        let Some(robot) = env.robot() else {
            return Err(Error::Config {
                what: "shielded_training",
                message: "the shield needs an environment with a robot in a world to scan (a \
                          sim2d::Env or a wrapper of one); this environment has none"
                    .into(),
            });
        };
        let q = env.action_bounds().0.len();
        if q != 1 {
            return Err(Error::Config {
                what: "shielded_training",
                message: format!(
                    "the shield filters one turn rate; the environment has {q} action dimensions"
                ),
            });
        }
        let params = robot.params();
        let shield = Shield::for_env(&cfg.shield_params(), params)?;
        let noise = params.lidar().params().noise_std;
        Ok(Some(Guard {
            scan: ShieldScan::new(&shield, noise, cfg.seed)?,
            shield,
            seed: cfg.seed,
            penalty: st.penalty,
        }))
    }

    /// The reward learned for a replaced command.
    pub(crate) fn penalty(&self) -> f64 {
        self.penalty
    }

    /// Scans `env`'s world at the robot's pose and filters the turn rate `action`.
    ///
    /// # Panics
    /// If `env` has no robot (the guard was built for one that has).
    pub(crate) fn filter<E: Environment + ?Sized>(&mut self, env: &E, action: f64) -> Verdict {
        let robot = env
            .robot()
            .expect("the guard's environment has a robot (checked when it was built)");
        self.scan
            .filter(&self.shield, robot.world(), robot.pose(), action)
    }

    /// An episode starts: the manoeuvre under way is forgotten.
    pub(crate) fn new_episode(&mut self) {
        self.scan.reset();
    }

    /// The scan as a run resumed at `step` starts it: no manoeuvre under way, the noise
    /// stream restarted from the seed and `step`. The trainer calls it at every checkpoint, so
    /// that a resumed run continues bit for bit like the uninterrupted one (the scan's state
    /// is not saved).
    pub(crate) fn restart(&mut self, step: u64) {
        self.scan.reset();
        self.scan
            .reseed(self.seed ^ step.wrapping_add(1).wrapping_mul(RESTART_MIX));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ShieldedTraining;

    /// A guard restarted mid-episode (a manoeuvre under way, its noise stream advanced)
    /// filters exactly as a freshly built one restarted at the same step: what resuming a
    /// shielded run relies on, since the scan's state is not saved.
    #[test]
    fn a_restarted_guard_filters_as_a_new_one() {
        let world =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds/round.toml");
        let params = sim2d::EnvParams::builder()
            .range_noise(0.05, 1)
            .build()
            .unwrap();
        let mut env = sim2d::Env::from_file(world, params).unwrap();
        let cfg = TrainConfig {
            seed: 3,
            shielded_training: Some(ShieldedTraining::default()),
            ..TrainConfig::default()
        };
        let mut obs = vec![0.0; env.observation_dim()];
        env.reset_into(Some(3), &mut obs);
        // Straight ahead, into the wall, whatever the shield says.
        let mut drive = |env: &mut sim2d::Env, guards: &mut [&mut Guard]| {
            let v: Vec<Verdict> = guards.iter_mut().map(|g| g.filter(&*env, 0.0)).collect();
            let o = env.step_into(v[0].action, &mut obs);
            if o.terminated {
                env.reset_into(None, &mut obs);
                for g in guards.iter_mut() {
                    g.new_episode();
                }
            }
            v
        };
        let mut a = Guard::of(&cfg, &env).unwrap().unwrap();
        let mut replaced = 0;
        for _ in 0..400 {
            replaced += u32::from(drive(&mut env, &mut [&mut a])[0].overridden);
        }
        assert!(replaced > 0, "the first stretch never met the shield");
        let mut kept = a.clone();
        a.restart(400);
        let mut b = Guard::of(&cfg, &env).unwrap().unwrap();
        b.restart(400);
        let (mut replaced, mut apart) = (0, 0);
        for _ in 0..400 {
            let v = drive(&mut env, &mut [&mut a, &mut b, &mut kept]);
            assert_eq!(v[0], v[1]);
            replaced += u32::from(v[0].overridden);
            apart += u32::from(v[0] != v[2]);
        }
        assert!(replaced > 0, "the second stretch never met the shield");
        assert!(
            apart > 0,
            "restarting changed nothing: the test tells nothing apart"
        );
    }
}
