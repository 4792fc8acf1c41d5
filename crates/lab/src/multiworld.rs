//! Domain randomisation: one environment over several worlds, a world drawn per episode.

use knaf::{Environment, Resumable, Transition};

use crate::error::{Error, Result};

/// Several worlds behind one [`Environment`]: each episode runs in one of them, drawn from the
/// seed and the episode's number (so a run is a pure function of its seed, and a checkpoint
/// that saves the episode number resumes it exactly). Resets within a world follow that
/// world's own reset mode, seeded the same way.
#[derive(Debug, Clone)]
pub struct MultiWorld {
    envs: Vec<sim2d::Env>,
    current: usize,
    episode: u64,
    seed: u64,
}

/// SplitMix64: a well-mixed 64-bit hash of `x`.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

impl MultiWorld {
    /// One environment per world; they must agree on observation and action shapes.
    pub fn new(envs: Vec<sim2d::Env>, seed: u64) -> Result<Self> {
        let Some(first) = envs.first() else {
            return Err(Error::Invalid {
                what: "worlds",
                message: "domain randomisation needs at least one world".into(),
            });
        };
        let (p, q) = (first.observation_dim(), first.action_dim());
        if let Some(bad) = envs
            .iter()
            .find(|e| e.observation_dim() != p || e.action_dim() != q)
        {
            return Err(Error::Invalid {
                what: "worlds",
                message: format!(
                    "world {} has observation/action dimensions {}/{}, the first has {p}/{q}",
                    bad.world().name(),
                    bad.observation_dim(),
                    bad.action_dim()
                ),
            });
        }
        Ok(MultiWorld {
            envs,
            current: 0,
            episode: 0,
            seed,
        })
    }

    /// The world of the episode in progress.
    pub fn current(&self) -> &sim2d::Env {
        &self.envs[self.current]
    }

    fn start_episode(&mut self, obs: &mut [f64]) {
        let h = mix(mix(self.seed) ^ self.episode);
        self.current = (h % self.envs.len() as u64) as usize;
        self.envs[self.current].reset_into(Some(mix(h)), obs);
    }
}

impl Environment for MultiWorld {
    fn observation_dim(&self) -> usize {
        self.envs[0].observation_dim()
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        Environment::action_bounds(&self.envs[0])
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        match seed {
            Some(s) => {
                self.seed = s;
                self.episode = 0;
            }
            None => self.episode += 1,
        }
        self.start_episode(obs);
    }
    fn step(&mut self, action: &[f64], obs: &mut [f64]) -> Transition {
        Environment::step(&mut self.envs[self.current], action, obs)
    }
    fn position(&self) -> Option<(f64, f64)> {
        Environment::position(&self.envs[self.current])
    }
    /// The robot of the episode's world (what a shield in front of the training commands
    /// scans).
    fn robot(&self) -> Option<&dyn knaf::Robot> {
        Some(&self.envs[self.current])
    }
}

impl Resumable for MultiWorld {
    fn save_state(&self) -> Vec<f64> {
        // Every number below 2^53 is exact in an f64: the seed is saved as two 32-bit halves.
        let mut s = vec![
            self.current as f64,
            self.episode as f64,
            (self.seed >> 32) as f64,
            (self.seed & 0xFFFF_FFFF) as f64,
        ];
        s.extend(self.envs[self.current].save_state());
        s
    }
    fn restore_state(&mut self, s: &[f64]) -> knaf::Result<()> {
        let ok = s.len() == 7 && (s[0] as usize) < self.envs.len() && s[1] >= 0.0;
        if !ok {
            return Err(knaf::Error::Mismatch {
                what: "multi-world checkpoint state (world, episode, seed high, seed low, x, y, yaw)",
                expected: format!("7 numbers, world below {}", self.envs.len()),
                got: format!("{s:?}"),
            });
        }
        self.current = s[0] as usize;
        self.episode = s[1] as u64;
        self.seed = ((s[2] as u64) << 32) | s[3] as u64;
        self.envs[self.current].restore_state(&s[4..])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(name: &str) -> sim2d::Env {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds");
        sim2d::Env::from_file(
            dir.join(format!("{name}.toml")),
            sim2d::EnvParams::default(),
        )
        .unwrap()
    }

    #[test]
    fn episodes_visit_every_world_and_the_draw_is_a_function_of_the_seed() {
        let names = ["round", "maze", "circuit2"];
        let make = || MultiWorld::new(names.iter().map(|n| env(n)).collect(), 0).unwrap();
        let draws = |m: &mut MultiWorld, seed| {
            let mut obs = vec![0.0; 5];
            m.reset(Some(seed), &mut obs);
            let mut seen = vec![m.current().world().name().to_string()];
            for _ in 0..29 {
                m.reset(None, &mut obs);
                seen.push(m.current().world().name().to_string());
            }
            seen
        };
        let (mut a, mut b) = (make(), make());
        let first = draws(&mut a, 7);
        assert_eq!(first, draws(&mut b, 7));
        assert_ne!(first, draws(&mut b, 8));
        for n in names {
            assert!(first.iter().any(|w| w == n), "{n} never drawn in {first:?}");
        }
    }
}
