//! Regression tests for divergence leaving nothing usable: the error named "the last
//! checkpoint" whether or not this run had one, `--resume` diverged again at the same step
//! with no way to change the step sizes, and `--init` refused checkpoints.

use std::path::{Path, PathBuf};

use knaf::{PolicyFile, Schedule, Shape, TrainConfig};
use lab::{Resume, RunDir, Start, TrainJob};

mod common;
use common::round;

fn scratch(name: &str) -> PathBuf {
    common::scratch("div", name)
}

/// beta = 0.25 until step 2,000, then a ramp to 1e6 by step 2,100: diverges after the
/// checkpoint at 2,000.
fn diverging() -> TrainConfig {
    TrainConfig {
        beta: Schedule::Shaped(Shape::Linear {
            initial: 0.25,
            final_value: 1e6,
            start: 2_000,
            stop: 2_100,
        }),
        max_steps: 4_000,
        test_interval: 1_000,
        checkpoint_interval: 1_000,
        tests_to_pass: 0,
        seed: 3,
        ..TrainConfig::default()
    }
}

fn job(dir: &Path, config: TrainConfig, start: Start) -> TrainJob {
    common::job(&round(), dir, config, start)
}

#[test]
fn a_divergence_names_the_good_checkpoint_and_resuming_with_a_smaller_beta_finishes() {
    let d = scratch("resume");
    let dir = RunDir::new(&d);
    let e = lab::train(job(&d, diverging(), Start::Fresh), &mut knaf::Silent).unwrap_err();
    match &e {
        lab::Error::Training {
            good_checkpoint: Some((path, step)),
            source,
            ..
        } => {
            assert_eq!(path, &dir.good_checkpoint());
            assert_eq!(*step, 2_000);
            assert!(matches!(**source, knaf::Error::Diverged { .. }), "{source}");
        }
        other => panic!("expected a divergence with a good checkpoint, got {other}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("diverged at step")
            && msg.contains("the run's last good checkpoint is")
            && msg.contains("checkpoint.good.knaf, at step 2000"),
        "{msg}"
    );
    assert!(!dir.policy().exists());
    // Resumed as it was, it diverges again.
    let e = lab::train(
        job(&d, diverging(), Start::Resume(Resume::default())),
        &mut knaf::Silent,
    )
    .unwrap_err();
    assert!(e.to_string().contains("diverged"), "{e}");
    // With beta = 0.1, allowed explicitly, it finishes.
    let smaller = TrainConfig {
        beta: 0.1.into(),
        ..diverging()
    };
    let out = lab::train(
        job(
            &d,
            diverging(),
            Start::Resume(Resume {
                config: Some(smaller),
                allow_changes: true,
                ..Resume::default()
            }),
        ),
        &mut knaf::Silent,
    )
    .unwrap();
    assert_eq!(out.summary.steps, 4_000);
    let p = PolicyFile::load(&dir.policy()).unwrap();
    assert_eq!(p.provenance.changes.len(), 1);
    let c = &p.provenance.changes[0];
    assert_eq!(
        (c.field.as_str(), c.step, c.new.as_str()),
        ("beta", 2_000, "0.1")
    );
    assert!(
        c.old.contains("linear") && c.old.contains("1000000"),
        "{}",
        c.old
    );
}

#[test]
fn init_starts_a_new_run_from_a_checkpoints_model() {
    let d = scratch("init");
    lab::train(job(&d, diverging(), Start::Fresh), &mut knaf::Silent).unwrap_err();
    let good = RunDir::new(&d).good_checkpoint();
    let model = knaf::load_model(&good).unwrap();
    assert!(model.model_order() > 0);
    let again = d.join("again");
    let smaller = TrainConfig {
        beta: 0.1.into(),
        max_steps: 1_000,
        ..diverging()
    };
    let out = lab::train(
        job(&again, smaller, Start::Init(Box::new(model))),
        &mut knaf::Silent,
    )
    .unwrap();
    assert_eq!(out.summary.steps, 1_000);
    let r = lab::RunRecord::load(&RunDir::new(&again).record()).unwrap();
    assert_eq!(r.start, "init");
    // A file that is neither is still refused, naming it.
    let junk = d.join("junk.knaf");
    std::fs::write(&junk, b"not a model").unwrap();
    let e = knaf::load_model(&junk).unwrap_err().to_string();
    assert!(e.contains("junk.knaf"), "{e}");
}
