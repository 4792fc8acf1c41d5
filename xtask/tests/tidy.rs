//! Keeps docs/ARCHITECTURE.md's code map true, the way rust-analyzer's `tidy.rs` keeps its docs:
//! every crate of the workspace has a paragraph, every paragraph names a crate that exists, and
//! every file a paragraph names exists.
//!
//! The code map's convention: the section headed `## Code map` has one paragraph per crate,
//! starting with the crate's folder in bold code, relative to the repository root
//! (`**`crates/rkhs`**`, `**`xtask`**`). A paragraph names files in code spans, `kernel.rs` or a
//! folder `generate/`, relative to the crate's `src/` (or to the crate's folder, for
//! `python/kernelnav/envs.py` or `tests/…`).

use std::fs;
use std::path::{Path, PathBuf};

/// The repository root: the parent of xtask/.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The crate folders of the workspace (`crates/*`, `xtask`, `benches` with a Cargo.toml),
/// relative to the root, sorted.
fn workspace_crates(root: &Path) -> Vec<String> {
    let mut crates: Vec<String> = fs::read_dir(root.join("crates"))
        .expect("reading crates/")
        .map(|e| format!("crates/{}", e.unwrap().file_name().to_string_lossy()))
        .chain(["xtask".to_string(), "benches".to_string()])
        .filter(|dir| root.join(dir).join("Cargo.toml").is_file())
        .collect();
    crates.sort();
    crates
}

/// The code map's crate paragraphs: the crate folder each starts with, and its text.
fn code_map(root: &Path) -> Vec<(String, String)> {
    let text = fs::read_to_string(root.join("docs/ARCHITECTURE.md"))
        .expect("reading docs/ARCHITECTURE.md");
    let start = text
        .find("\n## Code map\n")
        .expect("docs/ARCHITECTURE.md has no `## Code map` section");
    let section = &text[start + "\n## Code map\n".len()..];
    let section = &section[..section.find("\n## ").unwrap_or(section.len())];
    section
        .split("\n\n")
        .filter_map(|p| {
            let rest = p.trim().strip_prefix("**`")?;
            let (name, _) = rest.split_once("`**")?;
            Some((name.to_string(), p.to_string()))
        })
        .collect()
}

/// The files and folders a paragraph names: code spans ending in `.rs`, `.py`, `.pyi` or `/`.
fn named_files(paragraph: &str) -> Vec<&str> {
    paragraph
        .split('`')
        .skip(1)
        .step_by(2)
        .filter(|span| !span.contains(char::is_whitespace))
        .filter(|span| {
            [".rs", ".py", ".pyi", "/"]
                .iter()
                .any(|end| span.ends_with(end))
        })
        .collect()
}

#[test]
fn every_crate_has_a_code_map_paragraph() {
    let root = root();
    let described: Vec<String> = code_map(&root).into_iter().map(|(name, _)| name).collect();
    let missing: Vec<String> = workspace_crates(&root)
        .into_iter()
        .filter(|c| !described.contains(c))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/ARCHITECTURE.md's code map has no paragraph starting with **`NAME`** for {missing:?}"
    );
}

#[test]
fn every_crate_in_the_code_map_exists() {
    let root = root();
    let crates = workspace_crates(&root);
    let unknown: Vec<String> = code_map(&root)
        .into_iter()
        .map(|(name, _)| name)
        .filter(|n| !crates.contains(n))
        .collect();
    assert!(
        unknown.is_empty(),
        "docs/ARCHITECTURE.md's code map describes {unknown:?}, which are not crates of the \
         workspace (no NAME/Cargo.toml; the crates are {crates:?})"
    );
}

#[test]
fn every_file_in_the_code_map_exists() {
    let root = root();
    let mut missing = Vec::new();
    for (name, paragraph) in code_map(&root) {
        let dir = root.join(&name);
        for file in named_files(&paragraph) {
            if !dir.join("src").join(file).exists() && !dir.join(file).exists() {
                missing.push(format!("{name}/src/{file}"));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "docs/ARCHITECTURE.md's code map names files found neither in the crate's src/ nor in its \
         folder: {missing:?}"
    );
}
