//! What the run tests share: the Round world, scratch directories, a short training config and
//! a job.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use std::collections::HashMap;

use knaf::{Silent, TrainConfig};
use lab::select::Selected;
use lab::{Reporter, RunDir, RunOutput, Start, TrainJob};

/// Writes each finished run's files, as the CLI does, without progress bars.
pub struct Files;

impl Reporter for Files {
    type Run = Silent;
    fn start(&self, _label: &str, _step: u64, _total: u64) -> Silent {
        Silent
    }
    fn finish(&self, out: &RunOutput, _run: Silent, _s: Option<&Selected>) -> lab::Result<()> {
        out.write_files(&HashMap::new())
    }
    fn note(&self, _line: &str) {}
}

/// The paper's Round world.
pub fn round() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds/round.toml")
}

/// An empty scratch path for test `name` of the file `tag` (removed if it exists).
pub fn scratch(tag: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lab-{tag}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// A run of `steps` steps with a test and a checkpoint every 1,000, never stopping early.
pub fn config(steps: u64) -> TrainConfig {
    TrainConfig {
        max_steps: steps,
        test_interval: 1_000,
        checkpoint_interval: 1_000,
        tests_to_pass: 0,
        seed: 5,
        ..TrainConfig::default()
    }
}

/// A job named `round` in `world`, writing into `dir`.
pub fn job(world: &Path, dir: &Path, config: TrainConfig, start: Start) -> TrainJob {
    TrainJob {
        world: world.to_path_buf(),
        name: "round".into(),
        config,
        dir: RunDir::new(dir),
        start,
    }
}
