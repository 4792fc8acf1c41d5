//! The committed suites: generated from their manifests byte for byte, and the held-out suite
//! shares no world with the worlds settings are chosen on.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use lab::suite::{Manifest, ManifestEntry};

fn worlds() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds")
}

fn manifest(set: &str) -> Manifest {
    Manifest::load(&worlds().join(set).join("manifest.toml")).unwrap()
}

/// The committed world files are what their manifest generates (one world per family and
/// suite, to keep the test short).
#[test]
fn committed_worlds_match_their_manifests() {
    for set in ["heldout", "train", "validation", "validation-narrow"] {
        let m = manifest(set);
        let mut families = HashSet::new();
        for e in m.world.iter().filter(|e| families.insert(e.family.clone())) {
            let g = sim2d::generate(&e.name, &e.family_params().unwrap(), e.seed).unwrap();
            let path = worlds().join(set).join(format!("{}.toml", e.name));
            let committed = std::fs::read_to_string(&path).unwrap();
            assert_eq!(g.to_toml(), committed, "{}", path.display());
        }
    }
    assert!(manifest("heldout").world.len() >= 24);
}

#[test]
fn the_heldout_suite_shares_no_world_with_training_or_validation() {
    let key = |e: &ManifestEntry| (e.family.clone(), e.seed);
    let held: HashSet<_> = manifest("heldout").world.iter().map(key).collect();
    let families: HashSet<_> = held.iter().map(|(f, _)| f.clone()).collect();
    assert!(families.len() >= 6, "{families:?}");
    for set in ["train", "validation", "validation-narrow"] {
        for e in &manifest(set).world {
            assert!(
                !held.contains(&key(e)),
                "{set} uses held-out world {:?}",
                key(e)
            );
            assert!(!e.name.starts_with("corridor-loop-"), "{}", e.name);
        }
    }
}

#[test]
fn manifest_parameters_are_checked() {
    let entry = |params: &str| -> ManifestEntry {
        toml::from_str(&format!(
            "name = \"w\"\nfamily = \"open-room\"\nseed = 1\nparams = {params}\n"
        ))
        .unwrap()
    };
    assert!(entry("{ width = 5 }").family_params().is_ok());
    let e = entry("{ widht = 5 }")
        .family_params()
        .unwrap_err()
        .to_string();
    assert!(e.contains("widht"), "{e}");
    let e = entry("{ width = \"wide\" }")
        .family_params()
        .unwrap_err()
        .to_string();
    assert!(e.contains("must be a number"), "{e}");
    let e = entry("{}");
    let bad = ManifestEntry {
        family: "lava-lake".into(),
        ..e
    };
    let msg = bad.family_params().unwrap_err().to_string();
    assert!(msg.contains("lava-lake"), "{msg}");
}

/// The generalist's training path (its default config, shielded training included) trains and
/// selects checkpoints in worlds none of which is a held-out world, file for file, and draws its
/// selection starts with a seed apart from the held-out suite's. (The specialists train on
/// `plan.worlds`; the baseline and the composite's fine-tuning on all of them, selecting with
/// `plan.randomized_selection()`.)
#[test]
fn the_generalist_trains_and_selects_on_no_held_out_world() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let config = knaf::TrainConfig::load(&root.join("configs/generalist.toml")).unwrap();
    assert!(
        config.shielded_training.is_some(),
        "the default pipeline trains shielded"
    );
    let plan =
        lab::generalist::Plan::from_manifest(&worlds().join("train/manifest.toml"), config, 9)
            .unwrap();
    let held = manifest("heldout");
    let held_files: HashSet<String> = held
        .world
        .iter()
        .map(|e| {
            std::fs::read_to_string(worlds().join("heldout").join(format!("{}.toml", e.name)))
                .unwrap()
        })
        .collect();
    assert_eq!(plan.worlds.len(), 10);
    for (name, path) in &plan.worlds {
        let text = std::fs::read_to_string(path).unwrap();
        assert!(!held_files.contains(&text), "{name} is a held-out world");
        assert!(
            !path.starts_with(worlds().join("heldout")),
            "{}",
            path.display()
        );
    }
    assert_ne!(lab::generalist::SELECTION_SEED, held.start_seed);
    assert!(plan.randomized_selection().unwrap().is_some());
}

/// A world whose file would be the manifest itself is refused before anything is written.
#[test]
fn a_world_named_after_the_manifest_is_refused() {
    let dir = std::env::temp_dir().join(format!("lab-suite-manifest-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("manifest.toml");
    let text = "start_seed = 1\n[[world]]\nname = \"Manifest\"\nfamily = \"open-room\"\nseed = 1\n";
    std::fs::write(&path, text).unwrap();
    let e = lab::suite::generate_suite(&path).unwrap_err().to_string();
    assert!(e.contains("over the manifest itself"), "{e}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
    std::fs::write(&path, text.replace("Manifest", "room")).unwrap();
    assert!(lab::suite::generate_suite(&path).is_ok());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Any world files make a suite: each from its spawn and the asked number of viable starts,
/// the same ones every time; two files of one name, or none, are refused.
#[test]
fn world_files_make_a_suite_with_their_own_starts() {
    let files = vec![
        worlds().join("examples/room.toml"),
        worlds().join("validation/val-loop.toml"),
    ];
    let suite = lab::suite::from_files(&files, 2, 0).unwrap();
    assert_eq!(suite.len(), 2);
    assert_eq!(suite[0].name, "room");
    assert!(
        suite
            .iter()
            .all(|w| w.family == "file" && w.starts.len() == 3)
    );
    let again = lab::suite::from_files(&files, 2, 0).unwrap();
    assert_eq!(suite[1].starts, again[1].starts);
    let twice = vec![files[0].clone(), files[0].clone()];
    let e = lab::suite::from_files(&twice, 2, 0)
        .unwrap_err()
        .to_string();
    assert!(e.contains("two world files named \"room\""), "{e}");
    assert!(lab::suite::from_files(&[], 2, 0).is_err());
}
