//! `write_atomic`: errors name the path, failures leave no temporary files, an existing file
//! is replaced whole.

use sim2d::write_atomic;

/// The names in a directory, sorted.
fn entries(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn a_write_into_a_missing_directory_names_the_path_and_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("missing").join("world.toml");
    let err = write_atomic(&path, b"x").unwrap_err();
    match &err {
        sim2d::Error::Io { path: p, .. } => assert_eq!(p, &path.display().to_string()),
        other => panic!("expected Io, got {other:?}"),
    }
    assert!(
        err.to_string().contains(&path.display().to_string()),
        "{err}"
    );
    assert!(entries(tmp.path()).is_empty(), "{:?}", entries(tmp.path()));
}

#[test]
fn a_write_that_fails_at_the_rename_removes_its_temporary_file() {
    // The target is a non-empty directory: the temporary file is written, the rename fails.
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("taken");
    std::fs::create_dir(&path).unwrap();
    std::fs::write(path.join("inside"), b"x").unwrap();
    let err = write_atomic(&path, b"new contents").unwrap_err();
    assert!(
        matches!(&err, sim2d::Error::Io { path: p, .. } if p == &path.display().to_string()),
        "{err:?}"
    );
    assert_eq!(entries(tmp.path()), ["taken"]);
    assert_eq!(entries(&path), ["inside"]);
}

#[test]
fn an_existing_file_is_replaced_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("picture.svg");
    write_atomic(&path, &[b'a'; 10_000]).unwrap();
    write_atomic(&path, b"short").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"short");
    assert_eq!(entries(tmp.path()), ["picture.svg"]);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        // The permissions of a newly created file, not a temporary file's 0o600.
        let plain = tmp.path().join("plain");
        std::fs::File::create(&plain).unwrap();
        let mode = |p: &std::path::Path| std::fs::metadata(p).unwrap().permissions().mode();
        assert_eq!(mode(&path), mode(&plain));
    }
}
