//! `write_atomic` wraps the `atomicwrites` crate (whose every promise rkhs's `tests/files.rs`
//! checks on rkhs's wrapper of it): here, that a failure is sim2d's `Error::Io` naming the
//! path and leaves no temporary file behind, and that a path naming no file is refused.

use sim2d::write_atomic;

#[test]
fn a_failed_write_names_the_path_and_leaves_no_temporary_file() {
    // The target is a non-empty directory: the temporary file is written, the rename fails.
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("taken");
    std::fs::create_dir(&path).unwrap();
    std::fs::write(path.join("inside"), b"x").unwrap();
    let err = write_atomic(&path, b"new contents").unwrap_err();
    let shown = path.display().to_string();
    assert!(
        matches!(&err, sim2d::Error::Io { path: p, .. } if *p == shown),
        "{err:?}"
    );
    assert!(err.to_string().contains(&shown), "{err}");
    let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "{left:?}");
    assert_eq!(std::fs::read_dir(&path).unwrap().count(), 1);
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
