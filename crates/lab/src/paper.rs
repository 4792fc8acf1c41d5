//! The paper's four worlds and its published tables, and the test protocol.

use std::path::{Path, PathBuf};

use knaf::{SimSettings, TrainConfig};

/// The paper's four worlds, in its policy numbering (1 Round, 2 Maze, 3 Circuit 2, 4 Circuit 1).
pub const WORLDS: [&str; 4] = ["round", "maze", "circuit2", "circuit1"];

/// The world file of `name` in `worlds_dir` (`worlds/` in the repository).
pub fn world_file(worlds_dir: &Path, name: &str) -> PathBuf {
    worlds_dir.join(format!("{name}.toml"))
}

/// Table I of the paper for `world`: (steps, model order, loss); `None` for other worlds.
pub fn table1(world: &str) -> Option<(u64, usize, f64)> {
    match world {
        "round" => Some((230_000, 224, 2.24)),
        "maze" => Some((630_000, 779, 16.04)),
        "circuit2" => Some((280_000, 467, 36.40)),
        "circuit1" => Some((500_000, 578, 47.97)),
        _ => None,
    }
}

/// Table II of the paper, rows in its order, columns Round, Maze, Circuit 2, Circuit 1.
pub const TABLE2: [(&str, [i64; 4]); 15] = [
    ("1", [1000, -11663, -608, -608]),
    ("2", [1000, 1000, -5, -407]),
    ("3", [1000, -11663, 1000, 196]),
    ("4", [1000, -11462, -407, 1000]),
    ("1/2", [1000, 1000, -5, -206]),
    ("1/3", [1000, -11663, 799, -206]),
    ("1/4", [1000, -11261, -206, 799]),
    ("2/3", [1000, 1000, 1000, -5]),
    ("2/4", [1000, 1000, -5, 799]),
    ("3/4", [1000, -11462, 397, 397]),
    ("1/2/3", [1000, 1000, 799, 196]),
    ("1/2/4", [1000, 1000, -5, 1000]),
    ("1/3/4", [1000, -11663, 397, 799]),
    ("2/3/4", [1000, 1000, 799, -206]),
    ("1/2/3/4", [1000, 1000, 1000, 598]),
];

/// The authors' test protocol: `steps` steps of the deterministic policy from the world's
/// spawn (`env.reset(Some(seed))`), counting a crash and resetting to the spawn on each
/// terminal state, whatever resets the policy was trained with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Protocol {
    /// Steps of the test (the paper: 1,000).
    pub steps: u64,
    /// Seed of the test's reset and noise.
    pub seed: u64,
}

impl Protocol {
    /// The protocol of a training config: its `test_steps`, seed 0.
    pub fn of(config: &TrainConfig) -> Self {
        Protocol {
            steps: config.test_steps,
            seed: 0,
        }
    }
}

impl Protocol {
    /// `sim` as the protocol tests with it: resets to the spawn.
    pub fn test_settings(&self, sim: &SimSettings) -> SimSettings {
        SimSettings {
            reset: sim2d::ResetMode::Spawn,
            ..sim.clone()
        }
    }
}

impl Default for Protocol {
    fn default() -> Self {
        Protocol::of(&TrainConfig::default())
    }
}

/// Builds the environment of `world` as `sim` says; `seed` seeds resets and noise.
pub fn env(world: &Path, sim: &SimSettings, seed: u64) -> crate::Result<sim2d::Env> {
    Ok(sim.env(world, seed)?)
}

/// The training environment of `world` for `config`: its `[sim]` settings and seed, and its
/// episodes truncated after [`TrainConfig::episode_steps`] when set.
pub fn train_env(world: &Path, config: &TrainConfig) -> crate::Result<sim2d::Env> {
    Ok(config
        .sim
        .env_with_limit(world, config.seed, config.episode_steps)?)
}
