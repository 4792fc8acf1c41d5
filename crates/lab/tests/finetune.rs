//! Fine-tuning a policy on all of a plan's worlds ([`lab::generalist::finetune`]): the file's
//! provenance names the policy it started from, a run is the same bytes twice, it starts from
//! the init and not from zero, and an init made for another sensor profile is refused.

use std::path::{Path, PathBuf};

use knaf::{Controller, PolicyFile, ShieldedTraining, SimSettings, TrainConfig};
use lab::generalist::{GeneralistLayout, Plan, finetune, train_randomized};

mod common;
use common::{config, round};

fn room() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds/examples/room.toml")
}

/// Two small worlds, shielded training, checkpoints selected by tests from 1 random start
/// beside each spawn.
fn plan() -> Plan {
    Plan {
        worlds: vec![("room".into(), room()), ("round".into(), round())],
        config: TrainConfig {
            shielded_training: Some(ShieldedTraining::default()),
            ..config(1_000)
        },
        compose: compose::ComposeOptions::default(),
        select_starts: 1,
    }
}

/// The policy fine-tuned from `init` for `steps` steps into `root`, and its bytes.
fn tuned(init: &PolicyFile, root: &Path, steps: u64) -> (PolicyFile, Vec<u8>) {
    let layout = GeneralistLayout::new(root);
    let (summary, selected) = finetune(
        &plan(),
        init,
        "init.knaf",
        steps,
        &layout,
        &mut knaf::Silent,
    )
    .unwrap();
    assert_eq!(summary.steps, steps);
    assert!(summary.interventions > 0, "the shield was not in the loop");
    assert!(selected.is_some(), "the plan selects, nothing was selected");
    let bytes = std::fs::read(layout.finetuned()).unwrap();
    (PolicyFile::load(&layout.finetuned()).unwrap(), bytes)
}

/// The policy's commands at a few observations.
fn commands(p: &PolicyFile) -> Vec<f64> {
    let mut out = Vec::new();
    for r in [0.3, 0.8, 1.5, 3.0] {
        let s: Vec<f64> = (0..p.model.state_dim())
            .map(|i| r + 0.1 * i as f64)
            .collect();
        let mut a = vec![0.0; p.model.action_dim()];
        p.model.act(&s, &mut a);
        out.extend(a);
    }
    out
}

#[test]
fn a_finetuned_policy_names_its_init_and_is_the_same_bytes_twice() {
    let d = common::scratch("finetune", "bytes");
    let base = GeneralistLayout::new(d.join("init"));
    train_randomized(&plan(), 2_000, &base, &mut knaf::Silent).unwrap();
    let init = PolicyFile::load(&base.randomized()).unwrap();

    let (a, bytes_a) = tuned(&init, &d.join("a"), 4_000);
    let (_, bytes_b) = tuned(&init, &d.join("b"), 4_000);
    assert!(bytes_a == bytes_b, "two fine-tunings, two policies");

    let source = &a.provenance.source;
    assert!(source.starts_with("fine-tuning of init.knaf ("), "{source}");
    assert!(source.contains(&init.provenance.source), "{source}");
    assert!(source.contains("best checkpoint"), "{source}");
    assert!(a.provenance.steps > 0 && a.provenance.steps <= 4_000);
    let cfg = a.config().unwrap();
    assert!(cfg.shielded_training.is_some());
    // Checkpoints as many times further apart as there are worlds, as the baseline's.
    assert_eq!(cfg.checkpoint_interval, 2_000);

    // From zero, the same run is another policy: the init is where it starts.
    let zero = GeneralistLayout::new(d.join("zero"));
    train_randomized(&plan(), 4_000, &zero, &mut knaf::Silent).unwrap();
    let z = PolicyFile::load(&zero.randomized()).unwrap();
    assert!(commands(&z) != commands(&a), "fine-tuning ignored its init");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn an_init_for_another_sensor_profile_is_refused() {
    let d = common::scratch("finetune", "profile");
    let base = GeneralistLayout::new(d.join("init"));
    train_randomized(&plan(), 1_000, &base, &mut knaf::Silent).unwrap();
    let mut init = PolicyFile::load(&base.randomized()).unwrap();
    init.provenance.sim = SimSettings {
        profile: sim2d::SensorProfile::SectorMin,
        ..SimSettings::default()
    };
    let layout = GeneralistLayout::new(d.join("out"));
    let err = finetune(
        &plan(),
        &init,
        "init.knaf",
        1_000,
        &layout,
        &mut knaf::Silent,
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("init.knaf") && err.contains("simulator settings"),
        "{err}"
    );
    assert!(!layout.finetuned().exists());
    let _ = std::fs::remove_dir_all(&d);
}
