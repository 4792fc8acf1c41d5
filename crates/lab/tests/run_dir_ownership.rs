//! Regression tests for run directories that could be mixed up: two runs into one directory
//! at once, `--resume` in another world or with other settings (silently ignored before),
//! temporary files left by a killed run, and a fresh run beside an earlier run's files.

use std::path::{Path, PathBuf};

use knaf::{PolicyFile, TrainConfig};
use lab::{Resume, RunDir, RunLock, RunRecord, Start};

mod common;
use common::{config, job, round};

fn scratch(name: &str) -> PathBuf {
    common::scratch("own", name)
}

fn resume(r: Resume) -> Start {
    Start::Resume(r)
}

#[test]
fn a_second_run_into_a_held_directory_is_refused_with_the_holder_named() {
    let d = scratch("lock");
    let held = RunLock::acquire(&RunDir::new(&d)).unwrap();
    let e = lab::train(
        job(&round(), &d, config(1_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, lab::Error::RunLocked { .. }), "{msg}");
    assert!(
        msg.contains("in use by another run")
            && msg.contains(&format!("pid {}", std::process::id()))
            && msg.contains("started ")
            && msg.contains("command "),
        "{msg}"
    );
    // Nothing of the refused run was written.
    assert!(!RunDir::new(&d).record().exists());
    // Released, the directory trains.
    drop(held);
    let out = lab::train(
        job(&round(), &d, config(1_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    // The output holds the lock while the caller writes the run's other files.
    assert!(RunLock::acquire(&RunDir::new(&d)).is_err());
    drop(out);
    assert!(RunLock::acquire(&RunDir::new(&d)).is_ok());
}

#[test]
fn stale_temporary_files_are_removed_when_the_lock_is_taken() {
    let d = scratch("stale");
    std::fs::create_dir_all(&d).unwrap();
    let stale = [
        ".checkpoint.knaf.Ab3xYz.tmp",
        ".policy.knaf.q1w2e3.tmp",
        ".metrics.csv.zzzzzz.tmp",
    ];
    let kept = [".notes.txt.abcdef.tmp", "checkpoint.knaf.tmp", "mine.txt"];
    for f in stale.iter().chain(&kept) {
        std::fs::write(d.join(f), b"x").unwrap();
    }
    // What a killed atomic write leaves now, and a folder of the user's that looks alike.
    std::fs::create_dir_all(d.join(".atomicwriteQ7xk2p")).unwrap();
    std::fs::write(d.join(".atomicwriteQ7xk2p/tmpfile.tmp"), b"x").unwrap();
    std::fs::create_dir_all(d.join(".atomicwrite-notes")).unwrap();
    std::fs::write(d.join(".atomicwrite-notes/mine.txt"), b"x").unwrap();
    let lock = RunLock::acquire(&RunDir::new(&d)).unwrap();
    let mut removed: Vec<String> = lock
        .removed()
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    removed.sort();
    let mut want: Vec<String> = stale.iter().map(|s| s.to_string()).collect();
    want.push(".atomicwriteQ7xk2p".into());
    want.sort();
    assert_eq!(removed, want);
    assert!(!d.join(".atomicwriteQ7xk2p").exists());
    assert!(d.join(".atomicwrite-notes/mine.txt").exists());
    for f in stale {
        assert!(!d.join(f).exists(), "{f}");
    }
    for f in kept {
        assert!(d.join(f).exists(), "{f}");
    }
}

#[test]
fn a_run_directory_records_what_it_is() {
    let d = scratch("record");
    let cfg = config(1_000);
    lab::train(
        job(&round(), &d, cfg.clone(), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    let r = RunRecord::load(&RunDir::new(&d).record()).unwrap();
    assert_eq!(r.world, round());
    assert_eq!(r.world_hash, lab::content_hash(&round()).unwrap());
    assert!(r.world_hash.starts_with("fnv1a64:") && r.world_hash.len() == 8 + 16);
    assert_eq!(r.config, cfg);
    assert_eq!(
        (r.seed, r.profile.as_str(), r.start.as_str()),
        (5, "paper", "fresh")
    );
    assert_eq!(r.policy_version, knaf::POLICY_VERSION);
    assert_eq!(r.checkpoint_version, knaf::CHECKPOINT_VERSION);
    assert!(r.changes.is_empty());
}

#[test]
fn a_fresh_run_sets_the_earlier_runs_files_aside_until_it_has_its_own() {
    let d = scratch("fresh");
    let dir = RunDir::new(&d);
    let previous = dir.previous();
    lab::train(
        job(&round(), &d, config(2_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    assert!(dir.checkpoint().exists() && dir.good_checkpoint().exists());
    std::fs::write(dir.metrics(), b"old").unwrap();
    let policy = std::fs::read(dir.policy()).unwrap();
    // A run that fails at once (before any checkpoint) mixes none of the old run's files with
    // its own: they are in previous/, as they were, and the error says so.
    let bad = TrainConfig {
        beta: 1e9.into(),
        ..config(2_000)
    };
    let e = lab::train(
        job(&round(), &d, bad.clone(), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("the run has no good checkpoint"), "{msg}");
    assert!(
        msg.contains(&format!(
            "earlier run's files are kept in {}",
            previous.dir().display()
        )),
        "{msg}"
    );
    for f in [
        dir.checkpoint(),
        dir.good_checkpoint(),
        dir.policy(),
        dir.metrics(),
    ] {
        assert!(!f.exists(), "{} survived", f.display());
    }
    assert!(dir.record().exists());
    assert_eq!(std::fs::read(previous.policy()).unwrap(), policy);
    assert_eq!(std::fs::read(previous.metrics()).unwrap(), b"old");
    assert!(previous.good_checkpoint().exists() && previous.record().exists());
    // As after a killed run: an unfinished run's files in the directory. The next fresh run
    // removes them and keeps the finished run in previous/ (it does not set the unfinished
    // one aside in its place), even when it fails too.
    std::fs::copy(previous.checkpoint(), dir.checkpoint()).unwrap();
    lab::train(job(&round(), &d, bad, Start::Fresh), &mut knaf::Silent).unwrap_err();
    assert!(!dir.checkpoint().exists());
    assert_eq!(std::fs::read(previous.policy()).unwrap(), policy);
    // A run that finishes replaces them: previous/ is gone.
    lab::train(
        job(&round(), &d, config(1_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    assert!(dir.policy().exists() && !previous.dir().exists());
    // A run that cannot start (no such world) leaves the earlier run's files alone.
    let missing = d.join("no-such-world.toml");
    assert!(
        lab::train(
            job(&missing, &d, config(1_000), Start::Fresh),
            &mut knaf::Silent
        )
        .is_err()
    );
    assert!(dir.policy().exists() && dir.checkpoint().exists() && !previous.dir().exists());
}

#[test]
fn resume_refuses_another_world_config_or_seed_naming_the_field() {
    let d = scratch("mismatch");
    let world = d.with_extension("round.toml");
    std::fs::copy(round(), &world).unwrap();
    lab::train(
        job(&world, &d, config(1_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    let refused = |world: &Path, r: Resume| {
        let e =
            lab::train(job(world, &d, config(1_000), resume(r)), &mut knaf::Silent).unwrap_err();
        assert!(matches!(e, lab::Error::ResumeMismatch { .. }), "{e}");
        e.to_string()
    };
    // Other settings.
    let beta = TrainConfig {
        beta: 0.1.into(),
        ..config(1_000)
    };
    let msg = refused(
        &world,
        Resume {
            config: Some(beta),
            max_steps: Some(2_000),
            ..Resume::default()
        },
    );
    assert!(msg.contains("beta is 0.25 in the run, 0.1 now"), "{msg}");
    assert!(
        msg.contains("run.toml") && msg.contains("allow the changes"),
        "{msg}"
    );
    let msg = refused(
        &world,
        Resume {
            seed: Some(6),
            ..Resume::default()
        },
    );
    assert!(msg.contains("seed is 5 in the run, 6 now"), "{msg}");
    let gym = TrainConfig {
        sim: knaf::SimSettings {
            profile: sim2d::SensorProfile::GymGazebo,
            ..knaf::SimSettings::default()
        },
        ..config(1_000)
    };
    let msg = refused(
        &world,
        Resume {
            config: Some(gym),
            ..Resume::default()
        },
    );
    assert!(msg.contains("sim.profile is \"paper\" in the run"), "{msg}");
    // Another world under the same name.
    let text = std::fs::read_to_string(&world).unwrap();
    std::fs::write(&world, text + "\n# edited\n").unwrap();
    let msg = refused(&world, Resume::default());
    assert!(
        msg.contains("world is ") && msg.contains("fnv1a64:"),
        "{msg}"
    );
    // The same world and settings resume; a new step cap is not a change.
    std::fs::copy(round(), &world).unwrap();
    let out = lab::train(
        job(
            &world,
            &d,
            config(1_000),
            resume(Resume {
                max_steps: Some(2_000),
                ..Resume::default()
            }),
        ),
        &mut knaf::Silent,
    )
    .unwrap();
    assert_eq!(out.summary.steps, 2_000);
    let p = PolicyFile::load(&RunDir::new(&d).policy()).unwrap();
    assert!(p.provenance.changes.is_empty());
}

#[test]
fn allowed_changes_on_resume_are_used_and_recorded_in_the_provenance() {
    let d = scratch("allowed");
    lab::train(
        job(&round(), &d, config(1_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    let smaller = TrainConfig {
        beta: 0.1.into(),
        ..config(1_000)
    };
    let out = lab::train(
        job(
            &round(),
            &d,
            config(1_000),
            resume(Resume {
                config: Some(smaller),
                seed: Some(6),
                max_steps: Some(2_000),
                allow_changes: true,
            }),
        ),
        &mut knaf::Silent,
    )
    .unwrap();
    assert_eq!(out.config.beta, 0.1.into());
    assert_eq!(out.config.seed, 6);
    let p = PolicyFile::load(&RunDir::new(&d).policy()).unwrap();
    let changes: Vec<String> = p.provenance.changes.iter().map(|c| c.to_string()).collect();
    assert_eq!(
        changes,
        [
            "beta changed from 0.25 to 0.1 at step 1000",
            "seed changed from 5 to 6 at step 1000",
        ]
    );
    assert_eq!(p.config().unwrap().beta, 0.1.into());
    let r = RunRecord::load(&RunDir::new(&d).record()).unwrap();
    assert_eq!(r.changes, p.provenance.changes);
    assert_eq!((r.seed, r.config.seed), (6, 6));
    drop(out);
    // A later resume with the new settings is no change, and keeps the record.
    lab::train(
        job(
            &round(),
            &d,
            config(1_000),
            resume(Resume {
                max_steps: Some(3_000),
                ..Resume::default()
            }),
        ),
        &mut knaf::Silent,
    )
    .unwrap();
    let p = PolicyFile::load(&RunDir::new(&d).policy()).unwrap();
    assert_eq!(p.provenance.changes.len(), 2);
    assert_eq!(p.provenance.steps, 3_000);
}
