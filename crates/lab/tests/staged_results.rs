//! Results written as one (`lab::Staged`): the earlier results stay until all the new ones are
//! written; a commit that cannot place a file puts the earlier ones back; a suite's stale world
//! file is refused.

use std::path::{Path, PathBuf};

use lab::{RunDir, RunLock, Staged};

mod common;

fn scratch(name: &str) -> PathBuf {
    common::scratch("staged", name)
}

fn put(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

fn text(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap()
}

fn staging_dirs(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".staging-"))
        .collect()
}

#[test]
fn staged_results_replace_the_earlier_ones_only_on_commit() {
    let d = scratch("commit");
    put(&d.join("a.txt"), "old a");
    put(&d.join("pictures/b.svg"), "old b");
    put(&d.join("pictures/stale.svg"), "old stale");

    // Written but not committed (a run that fails or stops): nothing changes.
    let s = Staged::new(&d).unwrap();
    s.write(&d.join("a.txt"), b"new a").unwrap();
    s.write(&d.join("pictures/b.svg"), b"new b").unwrap();
    assert_eq!(text(&d.join("a.txt")), "old a");
    drop(s);
    assert_eq!(text(&d.join("a.txt")), "old a");
    assert_eq!(text(&d.join("pictures/b.svg")), "old b");
    assert!(staging_dirs(&d).is_empty());

    let s = Staged::new(&d).unwrap();
    s.write(&d.join("a.txt"), b"new a").unwrap();
    s.write(&d.join("pictures/b.svg"), b"new b").unwrap();
    s.write(&d.join("c/d.txt"), b"new d").unwrap();
    let outside = s.write(Path::new("/elsewhere/x.txt"), b"x").unwrap_err();
    assert!(outside.to_string().contains("not inside"), "{outside}");
    let placed = s.commit(&[d.join("pictures/stale.svg")]).unwrap();
    assert_eq!(placed.len(), 3);
    assert_eq!(text(&d.join("a.txt")), "new a");
    assert_eq!(text(&d.join("pictures/b.svg")), "new b");
    assert_eq!(text(&d.join("c/d.txt")), "new d");
    assert!(!d.join("pictures/stale.svg").exists());
    assert!(staging_dirs(&d).is_empty());
}

#[test]
fn a_commit_that_cannot_place_a_file_puts_the_earlier_ones_back() {
    let d = scratch("restore");
    put(&d.join("a.txt"), "old a");
    put(&d.join("b.txt"), "old b");
    // `z` is a file, so `z/c.txt` cannot be placed; it sorts after a.txt and b.txt, which are
    // placed first and must be taken out again.
    put(&d.join("z"), "a file");
    let s = Staged::new(&d).unwrap();
    for f in ["a.txt", "b.txt", "new.txt", "z/c.txt"] {
        s.write(&d.join(f), format!("new {f}").as_bytes()).unwrap();
    }
    let e = s.commit(&[]).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, lab::Error::Commit { restored: true, .. }),
        "{msg}"
    );
    assert!(msg.contains("z") && msg.contains("as they were"), "{msg}");
    assert_eq!(text(&d.join("a.txt")), "old a");
    assert_eq!(text(&d.join("b.txt")), "old b");
    assert!(!d.join("new.txt").exists());
    assert!(staging_dirs(&d).is_empty());

    // A directory where a result goes: refused before anything changes.
    std::fs::create_dir_all(d.join("dir.txt")).unwrap();
    let s = Staged::new(&d).unwrap();
    s.write(&d.join("a.txt"), b"new a").unwrap();
    s.write(&d.join("dir.txt"), b"new").unwrap();
    let e = s.commit(&[]).unwrap_err().to_string();
    assert!(e.contains("dir.txt") && e.contains("a directory"), "{e}");
    assert_eq!(text(&d.join("a.txt")), "old a");
}

#[test]
fn a_killed_runs_staging_directory_goes_with_the_next_lock() {
    let d = scratch("killed");
    let s = Staged::new(&d).unwrap();
    s.write(&d.join("a.txt"), b"half").unwrap();
    // As after kill -9: the value is never dropped.
    std::mem::forget(s);
    assert_eq!(staging_dirs(&d).len(), 1);
    let lock = RunLock::acquire(&RunDir::new(&d)).unwrap();
    assert!(staging_dirs(&d).is_empty());
    assert!(lock.removed().iter().any(|p| {
        p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with(".staging-"))
    }));
    assert!(!d.join("a.txt").exists());
}

/// gen-suite writes its worlds as one result, and a suite whose world file is not what its
/// manifest generates is refused, naming the file.
#[test]
fn a_suite_is_written_as_one_and_a_stale_world_file_is_refused() {
    let d = scratch("suite");
    let manifest = d.join("manifest.toml");
    let entry = |name: &str, seed: u64| {
        format!("[[world]]\nname = \"{name}\"\nfamily = \"open-room\"\nseed = {seed}\n")
    };
    let first = format!("start_seed = 1\n{}{}", entry("a", 1), entry("b", 2));
    put(&manifest, &first);
    let mut lines = Vec::new();
    let w = lab::suite::write_suite(&manifest, &mut |l| lines.push(l.to_string())).unwrap();
    assert_eq!(w.worlds, vec![d.join("a.toml"), d.join("b.toml")]);
    assert_eq!(lines.len(), 2);
    assert!(lines[0].contains("a.toml"), "{lines:?}");
    let (a, b) = (text(&d.join("a.toml")), text(&d.join("b.toml")));
    let sheet = text(&d.join("contact-sheet.svg"));
    assert!(
        sheet.contains("</svg>") && sheet.contains("a"),
        "a contact sheet"
    );
    lab::suite::verify(&manifest).unwrap();

    // A new seed for a, but b.toml cannot be replaced: nothing changes.
    put(
        &manifest,
        &format!("start_seed = 1\n{}{}", entry("a", 3), entry("b", 2)),
    );
    std::fs::remove_file(d.join("b.toml")).unwrap();
    std::fs::create_dir_all(d.join("b.toml")).unwrap();
    let e = lab::suite::write_suite(&manifest, &mut |_| {}).unwrap_err();
    assert!(e.to_string().contains("b.toml"), "{e}");
    assert_eq!(text(&d.join("a.toml")), a);
    assert_eq!(text(&d.join("contact-sheet.svg")), sheet);

    // a.toml is now stale: the manifest says seed 3.
    std::fs::remove_dir_all(d.join("b.toml")).unwrap();
    put(&d.join("b.toml"), &b);
    let e = lab::suite::verify(&manifest).unwrap_err().to_string();
    assert!(
        e.contains("a.toml") && e.contains("not the world the manifest generates"),
        "{e}"
    );
    lab::suite::write_suite(&manifest, &mut |_| {}).unwrap();
    lab::suite::verify(&manifest).unwrap();
    assert_ne!(text(&d.join("a.toml")), a);
}

/// An output that is one of the inputs, however spelled, is refused; others pass.
#[test]
fn an_output_over_an_input_is_refused_however_spelled() {
    let d = scratch("inputs");
    put(&d.join("w/world.toml"), "a world");
    let world = d.join("w/world.toml");
    let spelled = d.join("w/../w/./world.toml");
    let e = lab::refuse_overwrite(&spelled, &[&world], "world")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("would replace the input world") && e.contains("world.toml"),
        "{e}"
    );
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(&world, d.join("link.toml")).unwrap();
        assert!(lab::refuse_overwrite(&d.join("link.toml"), &[&world], "world").is_err());
    }
    lab::refuse_overwrite(&d.join("w/picture.svg"), &[&world], "world").unwrap();
    lab::refuse_overwrite(&d.join("new/dir/x.svg"), &[&world], "world").unwrap();
    assert_eq!(text(&world), "a world");
}

/// `cargo xtask import-map`'s library call: the world and its picture written, the world
/// loading as any world file; never over the map's own YAML.
#[test]
fn an_imported_map_is_written_as_a_world_and_a_picture() {
    let d = scratch("import");
    std::fs::create_dir_all(&d).unwrap();
    let (w, h) = (10usize, 8usize);
    let mut px = vec![254u8; w * h];
    for y in 0..h {
        for x in 0..w {
            if x == 0 || y == 0 || x == w - 1 || y == h - 1 {
                px[y * w + x] = 0;
            }
        }
    }
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend(&px);
    std::fs::write(d.join("room.pgm"), pgm).unwrap();
    let yaml = d.join("room.yaml");
    put(
        &yaml,
        "image: room.pgm\nresolution: 0.2\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.2\n",
    );
    let args = lab::inspect::ImportMap {
        yaml: yaml.clone(),
        out: d.join("room.toml"),
        scale: None,
        spawn: None,
        unknown: "obstacle".into(),
    };
    let line = lab::inspect::import_map(&args).unwrap();
    assert!(
        line.contains("10 x 8 cells") && line.contains("room.svg"),
        "{line}"
    );
    let world = sim2d::World::load(d.join("room.toml")).unwrap();
    assert_eq!(world.name(), "room");
    assert!(text(&d.join("room.svg")).contains("<svg"));
    let over = lab::inspect::ImportMap {
        out: yaml.clone(),
        ..args.clone()
    };
    let e = lab::inspect::import_map(&over).unwrap_err().to_string();
    assert!(e.contains("would replace the input map"), "{e}");
    assert!(text(&yaml).starts_with("image: room.pgm"));
    let bad = lab::inspect::ImportMap {
        unknown: "maybe".into(),
        ..args
    };
    assert!(
        lab::inspect::import_map(&bad)
            .unwrap_err()
            .to_string()
            .contains("--unknown")
    );
}
