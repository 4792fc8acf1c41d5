//! Training with the shield in the loop through lab (`[shielded_training]`): runs side by side
//! give the same bytes at 1 and 2 threads, a resumed run writes the uninterrupted run's files,
//! the domain-randomised baseline trains behind the shield too, and the shield's share is
//! reported.

use std::path::{Path, PathBuf};

use knaf::{ShieldedTraining, SimSettings, TrainConfig};
use lab::generalist::{GeneralistLayout, Plan};
use lab::select::{Selecting, Selection};
use lab::{Resume, RunDir, Start};

mod common;
use common::{config, round};

fn room() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds/examples/room.toml")
}

fn shielded(steps: u64) -> TrainConfig {
    TrainConfig {
        shielded_training: Some(ShieldedTraining::default()),
        ..config(steps)
    }
}

/// Two shielded runs in the small room trained side by side, each selecting its best
/// checkpoint (tests of the policy alone), on a pool of `threads` threads into `root`: every
/// run's policy and best checkpoint bytes, and its replaced commands.
fn train_two(root: &Path, threads: usize) -> Vec<(Vec<u8>, Vec<u8>, u64)> {
    let sel = Selection::new(&[room()], 2, 3, &SimSettings::default()).unwrap();
    let jobs: Vec<_> = [5, 6]
        .into_iter()
        .map(|seed| {
            let dir = root.join(format!("seed{seed}"));
            let cfg = TrainConfig {
                seed,
                ..shielded(3_000)
            };
            common::job(&room(), &dir, cfg, Start::Fresh)
        })
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        lab::train_many(jobs, |p| {
            Selecting::new(knaf::Silent, Some(&sel), &p.job().dir.best(), "room")
        })
    })
    .into_iter()
    .map(|r| {
        let (out, _) = r.unwrap();
        let dir = &out.job.dir;
        (
            std::fs::read(dir.policy()).unwrap(),
            std::fs::read(dir.best()).unwrap(),
            out.summary.interventions,
        )
    })
    .collect()
}

/// The sum of a CSV's last column over its rows (the header skipped).
fn last_column_sum(csv: &str) -> u64 {
    csv.lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse::<u64>().unwrap())
        .sum()
}

#[test]
fn shielded_runs_give_the_same_bytes_at_1_and_2_threads() {
    let d = common::scratch("shielded", "threads");
    let one = train_two(&d.join("1"), 1);
    let two = train_two(&d.join("2"), 2);
    assert_eq!(one.len(), 2);
    for ((p1, b1, n1), (p2, b2, n2)) in one.iter().zip(&two) {
        assert!(*n1 > 0, "the shield replaced nothing");
        assert_eq!(n1, n2);
        assert!(p1 == p2, "policy bytes differ between 1 and 2 threads");
        assert!(
            b1 == b2,
            "best checkpoint bytes differ between 1 and 2 threads"
        );
    }
    assert!(one[0].0 != one[1].0, "two seeds, one policy");
    let _ = std::fs::remove_dir_all(&d);
}

/// Resumed from the checkpoint a run wrote at its step cap (a multiple of the checkpoint
/// interval, as for unshielded runs: a run's last checkpoint elsewhere refreshes what the
/// uninterrupted run does not), to a higher cap.
#[test]
fn a_resumed_shielded_run_writes_the_uninterrupted_runs_policy_and_metrics() {
    let whole = common::scratch("shielded", "whole");
    let full = lab::train(
        common::job(&round(), &whole, shielded(4_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    let parts = common::scratch("shielded", "parts");
    lab::train(
        common::job(&round(), &parts, shielded(2_000), Start::Fresh),
        &mut knaf::Silent,
    )
    .unwrap();
    let resume = Start::Resume(Resume {
        max_steps: Some(4_000),
        ..Resume::default()
    });
    let resumed = lab::train(
        common::job(&round(), &parts, shielded(2_000), resume),
        &mut knaf::Silent,
    )
    .unwrap();
    let (a, b) = (RunDir::new(&whole), RunDir::new(&parts));
    assert!(std::fs::read(a.policy()).unwrap() == std::fs::read(b.policy()).unwrap());
    assert_eq!(resumed.episodes, full.episodes);
    assert!(full.summary.interventions > 0);
    assert_eq!(resumed.summary.interventions, full.summary.interventions);
    // metrics.csv ends each episode's row with its replaced commands.
    let rates = std::collections::HashMap::new();
    full.write_files(&rates).unwrap();
    let csv = std::fs::read_to_string(a.metrics()).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",interventions"));
    let replaced = last_column_sum(&csv);
    // (The shield keeps the robot from crashing, so the episode in progress may hold them all.)
    let finished: u64 = full.episodes.iter().map(|e| e.interventions).sum();
    assert_eq!(replaced, finished);
    assert!(finished <= full.summary.interventions);
    // tests.csv ends each test's row with the replaced commands since the previous test: in
    // all, the run's (its last test is at its last step).
    let csv = std::fs::read_to_string(a.tests()).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",interventions"));
    let replaced = last_column_sum(&csv);
    assert_eq!(replaced, full.summary.interventions);
    let shares = lab::report::intervention_shares(&full.tests, 4);
    assert_eq!(shares.len(), 4);
    assert!(
        shares
            .iter()
            .all(|s| s.is_some_and(|s| (0.0..=1.0).contains(&s)))
    );
    let steps_tested: u64 = full.tests.last().unwrap().step;
    let mean = shares.iter().flatten().sum::<f64>() / 4.0;
    assert!((mean * steps_tested as f64 - replaced as f64).abs() < 1e-6);
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&parts);
}

/// The domain-randomised baseline of `cargo xtask generalist` trains behind the shield when
/// the plan's config says so, and not otherwise.
#[test]
fn the_domain_randomised_baseline_trains_behind_the_shield_when_asked() {
    let d = common::scratch("shielded", "randomized");
    let plan = |config: TrainConfig| Plan {
        worlds: vec![("room".into(), room()), ("round".into(), round())],
        config,
        compose: compose::ComposeOptions::default(),
        select_starts: 0,
    };
    let run = |cfg: TrainConfig, sub: &str| {
        let layout = GeneralistLayout::new(d.join(sub));
        let (summary, _) =
            lab::generalist::train_randomized(&plan(cfg), 2_000, &layout, &mut knaf::Silent)
                .unwrap();
        let file = knaf::PolicyFile::load(&layout.randomized()).unwrap();
        (summary, file)
    };
    let (s, f) = run(shielded(1_000), "shielded");
    assert!(s.interventions > 0 && s.interventions < s.steps);
    assert!(f.config().unwrap().shielded_training.is_some());
    let (s, _) = run(config(1_000), "plain");
    assert_eq!(s.interventions, 0);
    let _ = std::fs::remove_dir_all(&d);
}
