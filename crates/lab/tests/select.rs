//! Checkpoint selection: a run keeps the checkpoint that scored best in its selection tests,
//! writes it as `best.knaf`, and a resumed run selects what the uninterrupted run selects.

use std::path::{Path, PathBuf};

use knaf::{PolicyFile, SimSettings, TrainConfig};
use lab::select::{Score, Selecting, Selection};
use lab::{Resume, RunDir, Start, TrainJob};

mod common;
use common::{config, round};

fn scratch(name: &str) -> PathBuf {
    common::scratch("select", name)
}

fn job(dir: &Path, config: TrainConfig, start: Start) -> TrainJob {
    common::job(&round(), dir, config, start)
}

fn selection() -> Selection {
    Selection::new(&[round()], 2, 11, &SimSettings::default()).unwrap()
}

#[test]
fn a_score_counts_driven_tests_and_a_tie_goes_to_the_later_checkpoint() {
    let s = Score::of(&[1000.0, 799.0, 798.0, -200.0], 799.0);
    assert_eq!((s.driven, s.tests), (2, 4));
    assert!((s.mean - 599.25).abs() < 1e-12);
    let more_driven = Score::of(&[1000.0, 1000.0, 1000.0, -5000.0], 799.0);
    assert!(more_driven.at_least(&s) && !s.at_least(&more_driven));
    let same_driven_lower_mean = Score::of(&[1000.0, 799.0, 0.0, -200.0], 799.0);
    assert!(s.at_least(&same_driven_lower_mean) && !same_driven_lower_mean.at_least(&s));
    assert!(s.at_least(&s), "a tie must replace the earlier best");
    assert_eq!(Score::of(&[], 799.0).tests, 0);
}

#[test]
fn a_run_keeps_its_best_checkpoint_and_writes_it() {
    let d = scratch("best");
    let dir = RunDir::new(&d);
    let sel = selection();
    assert_eq!(sel.len(), 3, "the spawn and 2 random starts");
    let mut obs = Selecting::new(knaf::Silent, Some(&sel), &dir.best(), "round");
    // Seed 5 in Round: 2 of 3 tests driven at 17,000 and 18,000 steps, none at 19,000.
    lab::train(job(&d, config(19_000), Start::Fresh), &mut obs).unwrap();
    let history = obs.history().to_vec();
    assert!(history.len() >= 6, "one score per checkpoint: {history:?}");
    let best = obs.best().expect("a selection keeps a best").clone();
    // What this test tells apart: the last checkpoint is not the best, and two tie for best.
    let last = history.last().unwrap().1;
    assert!(
        !last.at_least(&best.score),
        "the run must end worse: {history:?}"
    );
    let ties = history
        .iter()
        .filter(|(_, s)| s.at_least(&best.score))
        .count();
    assert!(ties >= 2, "two checkpoints must tie for best: {history:?}");
    // The best is at least as good as every checkpoint, and the latest of those it ties.
    for (step, score) in &history {
        assert!(
            best.score.at_least(score),
            "{step}: {score:?} beats {best:?}"
        );
        if score.at_least(&best.score) {
            assert!(*step <= best.step);
        }
    }
    // The file is that checkpoint: the same score again, its step in the provenance.
    let file = PolicyFile::load(&dir.best()).unwrap();
    assert_eq!(file.provenance.steps, best.step);
    assert!(file.provenance.source.contains("best checkpoint"));
    assert_eq!(sel.score(&file.model).unwrap(), best.score);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_resumed_run_selects_what_the_uninterrupted_run_selects() {
    let sel = selection();
    let whole = scratch("whole");
    let whole_dir = RunDir::new(&whole);
    let mut obs = Selecting::new(knaf::Silent, Some(&sel), &whole_dir.best(), "round");
    lab::train(job(&whole, config(6_000), Start::Fresh), &mut obs).unwrap();
    let (_, whole_best) = obs.into_parts();
    let whole_best = whole_best.unwrap();

    let parts = scratch("parts");
    let parts_dir = RunDir::new(&parts);
    let mut first = Selecting::new(knaf::Silent, Some(&sel), &parts_dir.best(), "round");
    lab::train(job(&parts, config(3_000), Start::Fresh), &mut first).unwrap();
    let mut second = Selecting::new(knaf::Silent, Some(&sel), &parts_dir.best(), "round");
    let resume = Start::Resume(Resume {
        max_steps: Some(6_000),
        ..Resume::default()
    });
    lab::train(job(&parts, config(3_000), resume), &mut second).unwrap();
    let (_, parts_best) = second.into_parts();
    let parts_best = parts_best.unwrap();
    assert_eq!(
        (parts_best.step, parts_best.score),
        (whole_best.step, whole_best.score)
    );
    assert_eq!(
        std::fs::read(whole_dir.best()).unwrap(),
        std::fs::read(parts_dir.best()).unwrap()
    );
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&parts);
}

#[test]
fn a_fresh_run_replaces_an_earlier_runs_best() {
    let d = scratch("stale");
    std::fs::create_dir_all(&d).unwrap();
    let dir = RunDir::new(&d);
    std::fs::write(dir.best(), b"not a policy").unwrap();
    let sel = selection();
    let mut obs = Selecting::new(knaf::Silent, Some(&sel), &dir.best(), "round");
    lab::train(job(&d, config(2_000), Start::Fresh), &mut obs).unwrap();
    assert!(PolicyFile::load(&dir.best()).is_ok());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn without_a_selection_nothing_is_scored_or_written() {
    let d = scratch("none");
    let dir = RunDir::new(&d);
    let mut obs = Selecting::new(knaf::Silent, None, &dir.best(), "round");
    lab::train(job(&d, config(2_000), Start::Fresh), &mut obs).unwrap();
    assert!(obs.history().is_empty() && obs.best().is_none());
    assert!(!dir.best().exists());
    let _ = std::fs::remove_dir_all(&d);
}
