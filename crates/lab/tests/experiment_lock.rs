//! Experiment-level ownership: `train-all`, `crossval` and `generalist` take the lock of
//! their output directory before any work, so that a second run at once is refused at the
//! start, naming the holder, and leaves nothing of its own behind.

use std::path::{Path, PathBuf};

use knaf::TrainConfig;
use lab::{CombineSpec, RunDir, RunLayout, RunLock};

mod common;
use common::Files;

fn worlds() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds")
}

/// Everything under `dir` but its lock file.
fn written(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "run.lock")
        .collect();
    names.sort();
    names
}

fn refused(e: lab::Error) {
    let msg = e.to_string();
    assert!(matches!(e, lab::Error::RunLocked { .. }), "{msg}");
    assert!(
        msg.contains(&format!("pid {}", std::process::id())),
        "{msg}"
    );
}

#[test]
fn a_second_train_all_or_crossval_into_a_held_directory_is_refused_before_any_work() {
    let dir = common::scratch("experiment-lock", "train-all");
    let layout = RunLayout::new(&dir, 1);
    let held = RunLock::acquire(&RunDir::new(&dir)).unwrap();
    refused(lab::train::train_all(&layout, &worlds(), Some(50), &Files).unwrap_err());
    // Not the "needs trained policies" error: the lock is taken first.
    refused(
        lab::crossval::run_seeds(&layout, &worlds(), &CombineSpec::default().combine())
            .unwrap_err(),
    );
    assert!(written(&dir).is_empty(), "{:?}", written(&dir));
    drop(held);
    // Released, it runs (and holds the directory only while it does).
    lab::train::train_all(&layout, &worlds(), Some(50), &Files).unwrap();
    assert!(!written(&dir).is_empty());
    assert!(RunLock::acquire(&RunDir::new(&dir)).is_ok());
}

#[test]
fn a_second_generalist_into_a_held_directory_is_refused_before_any_training() {
    let dir = common::scratch("experiment-lock", "generalist");
    let config = TrainConfig {
        max_steps: 500,
        ..TrainConfig::default()
    };
    let options = lab::generalist::Options {
        plan: lab::generalist::Plan::from_manifest(
            &worlds().join("train/manifest.toml"),
            config,
            0,
        )
        .unwrap(),
        benchmark: lab::heldout::Benchmark::load(&worlds().join("validation/manifest.toml"), None)
            .unwrap(),
        paper_worlds: worlds(),
        layout: lab::generalist::GeneralistLayout::new(&dir),
        baseline: true,
        finetune_steps: 0,
    };
    let _held = RunLock::acquire(&RunDir::new(&dir)).unwrap();
    refused(lab::generalist::run(&options, &Files).unwrap_err());
    // Nothing trained: no specialist's or baseline's directory.
    assert!(written(&dir).is_empty(), "{:?}", written(&dir));
}
