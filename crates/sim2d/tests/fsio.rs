//! `write_atomic` wraps the `atomicwrites` crate (whose every promise rkhs's `tests/files.rs`
//! checks on rkhs's wrapper of it, a failed rename's cleanup included): here, that a failure is
//! sim2d's `Error::Io` naming the path and leaves nothing behind, and that a path naming no
//! file is refused.

use sim2d::fsio::write_atomic;

#[test]
fn a_failed_write_names_the_path_and_leaves_nothing_behind() {
    // The target's folder does not exist: the write fails before any temporary file (the
    // cleanup after a failed rename is the crate's, checked through rkhs's wrapper).
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("missing").join("world.toml");
    let err = write_atomic(&path, b"new contents").unwrap_err();
    let shown = path.display().to_string();
    assert!(
        matches!(&err, sim2d::Error::Io { path: p, .. } if *p == shown),
        "{err:?}"
    );
    assert!(err.to_string().contains(&shown), "{err}");
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
}

#[test]
fn a_path_naming_no_file_is_an_error_not_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let err = write_atomic(tmp.path().join(".."), b"x").unwrap_err();
    assert!(
        matches!(&err, sim2d::Error::Io { source, .. } if source.kind() == std::io::ErrorKind::Other),
        "{err:?}"
    );
}
