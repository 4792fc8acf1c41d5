//! Cross-validation end to end: the paper's four worlds trained for a few steps (as
//! `cargo xtask train-all --max-steps 3000` does), then `crossval::run_seeds` writes its tables,
//! every composite as a policy file and the pictures; then the run-time mixture.

mod common;

use std::collections::HashMap;
use std::path::Path;

use common::Files;
use knaf::{PolicyFile, TrainConfig};
use lab::{CombineSpec, MethodName, RunLayout, paper};

#[test]
fn crossval_writes_its_tables_composites_and_pictures() {
    let dir = common::scratch("crossval", "e2e");
    let worlds = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds");
    let layout = RunLayout::new(&dir, 1);
    let mut jobs = lab::paper_jobs(&worlds, |_| Ok(TrainConfig::default()), &layout).unwrap();
    for j in &mut jobs {
        j.config.max_steps = 3000;
    }
    lab::train_jobs(jobs, &HashMap::new(), &Files).unwrap();
    let spec = |method| CombineSpec {
        method,
        ..CombineSpec::default()
    };
    let md =
        lab::crossval::run_seeds(&layout, &worlds, &spec(MethodName::Blend).combine()).unwrap();
    assert!(md.contains("1/2/3/4"), "{md}");
    let csv = std::fs::read_to_string(dir.join("crossval.csv")).unwrap();
    let labels: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    let want: Vec<&str> = paper::TABLE2.iter().map(|(l, _)| *l).collect();
    assert_eq!(labels, want);
    for (lab, _) in paper::TABLE2.iter().filter(|(l, _)| l.contains('/')) {
        let p = PolicyFile::load(&layout.composite(0, lab)).unwrap();
        assert_eq!(p.provenance.source, format!("composite {lab}"));
    }
    for pic in [
        "atoms-1-2-3-4.svg",
        "shares-1-2-3-4.svg",
        "composite-1-2-3-4-maze.svg",
    ] {
        let svg = std::fs::read_to_string(layout.pictures().join(pic)).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{pic}"
        );
    }
    for w in paper::WORLDS {
        let run = layout.run(w, 0);
        for f in [run.metrics(), run.tests(), run.curves(), run.trajectory()] {
            assert!(f.exists(), "{}", f.display());
        }
    }
    lab::crossval::run_seeds(&layout, &worlds, &spec(MethodName::Mixture).combine()).unwrap();
    assert!(layout.pictures().join("mixture-1-2-3-4-round.svg").exists());
    // A set whose policy is missing names it.
    std::fs::remove_file(layout.run("maze", 0).policy()).unwrap();
    let e = lab::crossval::run_seeds(&layout, &worlds, &spec(MethodName::Blend).combine())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("maze") && e.contains("crossval needs trained policies"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
