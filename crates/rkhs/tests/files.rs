//! File round trips and every kind of bad file: wrong, truncated, corrupted, hostile.

mod common;

use common::*;
use rkhs::file::{self, EXPANSION_KIND, EXPANSION_VERSION, Kind};
use rkhs::{Error, Expansion, FileProblem, KompParams, SparseExpansion};

fn sample() -> Expansion {
    random_expansion(21, 17, 5, 3, 0.75, 2.0)
}

fn dir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("rkhs-files-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn expansion_round_trips_bit_for_bit() {
    let f = sample();
    let path = dir().join("f.rkhs");
    f.save(&path).unwrap();
    let g = Expansion::load(&path).unwrap();
    assert_eq!(f, g);
    // Saving again gives the same bytes.
    let a = std::fs::read(&path).unwrap();
    g.save(&path).unwrap();
    assert_eq!(a, std::fs::read(&path).unwrap());
}

#[test]
fn sparse_expansion_round_trips_with_its_inverse_rebuilt() {
    let f = sample();
    let s = SparseExpansion::from_expansion(f, KompParams::default()).unwrap();
    let bytes = file::encode(Kind::new("SPARSE"), 1, &s).unwrap();
    let (t, v): (SparseExpansion, u32) = file::decode(&bytes, Kind::new("SPARSE"), 1).unwrap();
    assert_eq!(v, 1);
    assert_eq!(s.expansion(), t.expansion());
    let diff = frobenius(&(&s.inverse_gram() - &t.inverse_gram()));
    assert!(diff < 1e-9 * frobenius(&s.inverse_gram()));
}

fn decode(bytes: &[u8]) -> Result<Expansion, FileProblem> {
    file::decode(bytes, EXPANSION_KIND, EXPANSION_VERSION).map(|(v, _)| v)
}

#[test]
fn every_truncation_is_an_error() {
    let bytes = file::encode(EXPANSION_KIND, EXPANSION_VERSION, &sample()).unwrap();
    for len in 0..bytes.len() {
        let e = decode(&bytes[..len]).unwrap_err();
        assert!(
            matches!(e, FileProblem::Truncated { .. }),
            "length {len}: {e:?}"
        );
    }
}

#[test]
fn every_flipped_byte_is_an_error() {
    let bytes = file::encode(EXPANSION_KIND, EXPANSION_VERSION, &sample()).unwrap();
    for i in 0..bytes.len() {
        let mut b = bytes.clone();
        b[i] ^= 0x5a;
        assert!(decode(&b).is_err(), "flipping byte {i} went unnoticed");
    }
    let mut b = bytes.clone();
    let last = b.len() - 1;
    b[last] ^= 1;
    assert_eq!(decode(&b).unwrap_err(), FileProblem::Checksum);
}

#[test]
fn wrong_files_are_named_errors() {
    let bytes = file::encode(EXPANSION_KIND, EXPANSION_VERSION, &sample()).unwrap();
    assert_eq!(
        decode(b"hello world, not ours at all.....................").unwrap_err(),
        FileProblem::BadMagic
    );
    let other = file::encode(Kind::new("OTHER"), 1, &sample()).unwrap();
    assert!(matches!(
        decode(&other).unwrap_err(),
        FileProblem::WrongKind { .. }
    ));
    let newer = file::encode(EXPANSION_KIND, EXPANSION_VERSION + 1, &sample()).unwrap();
    assert!(matches!(
        decode(&newer).unwrap_err(),
        FileProblem::UnsupportedVersion { .. }
    ));
    let mut trailing = bytes.clone();
    trailing.push(0);
    assert!(matches!(
        decode(&trailing).unwrap_err(),
        FileProblem::TrailingBytes(1)
    ));
    // A missing file names the file.
    let e =
        Expansion::<rkhs::Gaussian>::load(std::path::Path::new("/nonexistent/f.rkhs")).unwrap_err();
    assert!(matches!(e, Error::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/f.rkhs"));
    // A bad file names the file too.
    let path = dir().join("bad.rkhs");
    std::fs::write(&path, &bytes[..40]).unwrap();
    let e = Expansion::<rkhs::Gaussian>::load(&path).unwrap_err();
    assert!(
        e.to_string().contains("bad.rkhs") && e.to_string().contains("truncated"),
        "{e}"
    );
}

/// Payloads with a valid header and checksum but hostile contents.
#[test]
fn hostile_payloads_are_rejected_without_huge_allocations() {
    #[derive(serde::Serialize)]
    struct Repr {
        kernel: Kern,
        outputs: u64,
        points: Vec<f64>,
        weights: Vec<f64>,
    }
    #[derive(serde::Serialize)]
    struct Kern {
        bandwidths: Vec<f64>,
    }
    let enc = |r: &Repr| file::encode(EXPANSION_KIND, EXPANSION_VERSION, r).unwrap();
    // A payload from its bandwidths, output count, points and weights.
    let repr = |bandwidths: Vec<f64>, outputs: u64, points: Vec<f64>, weights: Vec<f64>| Repr {
        kernel: Kern { bandwidths },
        outputs,
        points,
        weights,
    };
    let ok = repr(vec![1.0; 2], 1, vec![0.0; 4], vec![1.0; 2]);
    assert!(decode(&enc(&ok)).is_ok());
    let cases = [
        repr(vec![-1.0, 1.0], 1, vec![0.0; 4], vec![1.0; 2]),
        repr(vec![], 1, vec![], vec![]),
        repr(vec![1.0; 2], 0, vec![], vec![]),
        repr(vec![1.0; 2], 1, vec![0.0; 3], vec![1.0; 2]),
        repr(vec![1.0; 2], 2, vec![0.0; 4], vec![1.0; 2]),
        repr(vec![1.0; 2], 1, vec![0.0, f64::NAN, 0.0, 0.0], vec![1.0; 2]),
        repr(vec![1.0; 2], u64::MAX, vec![], vec![]),
    ];
    for (i, c) in cases.iter().enumerate() {
        let e = decode(&enc(c)).unwrap_err();
        assert!(matches!(e, FileProblem::Invalid(_)), "case {i}: {e:?}");
    }
    // A length prefix claiming 2^61 weights, with a correct checksum: rejected, not allocated.
    let mut payload = Vec::new();
    payload.push(1u8); // bandwidths: length 1 (varint)
    payload.extend_from_slice(&1.0f64.to_le_bytes());
    payload.push(1u8); // outputs
    payload.push(0u8); // points: empty
    payload.push(0xfd); // weights: u64 length follows
    payload.extend_from_slice(&(1u64 << 61).to_le_bytes());
    let mut bytes = file::encode(EXPANSION_KIND, EXPANSION_VERSION, &ok).unwrap();
    bytes.truncate(40);
    bytes[24..32].copy_from_slice(&(payload.len() as u64).to_le_bytes());
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in &payload {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    bytes[32..40].copy_from_slice(&h.to_le_bytes());
    bytes.extend_from_slice(&payload);
    let e = decode(&bytes).unwrap_err();
    assert!(matches!(e, FileProblem::Invalid(_)), "{e:?}");
}

#[test]
fn atomic_write_leaves_no_temporary_files() {
    let d = dir().join("atomic");
    std::fs::create_dir_all(&d).unwrap();
    let path = d.join("x.rkhs");
    sample().save(&path).unwrap();
    sample().save(&path).unwrap();
    let names: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");
}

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
fn atomic_write_into_a_missing_directory_names_the_path_and_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("missing").join("f.rkhs");
    let err = sample().save(&path).unwrap_err();
    match &err {
        Error::Io { path: p, .. } => assert_eq!(p, &path),
        other => panic!("expected Io, got {other:?}"),
    }
    assert!(err.to_string().contains(&*path.to_string_lossy()), "{err}");
    assert!(entries(tmp.path()).is_empty(), "{:?}", entries(tmp.path()));
}

#[test]
fn atomic_write_that_fails_at_the_rename_removes_its_temporary_file() {
    // The target is a non-empty directory: the temporary file is written, the rename fails.
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("taken");
    std::fs::create_dir(&path).unwrap();
    std::fs::write(path.join("inside"), b"x").unwrap();
    let err = file::write_atomic(&path, b"new contents").unwrap_err();
    assert!(
        matches!(&err, Error::Io { path: p, .. } if p == &path),
        "{err:?}"
    );
    assert_eq!(entries(tmp.path()), ["taken"]);
    assert_eq!(entries(&path), ["inside"]);
}

#[test]
fn atomic_write_replaces_an_existing_file_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("f.bin");
    file::write_atomic(&path, &[7u8; 10_000]).unwrap();
    file::write_atomic(&path, b"short").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"short");
    assert_eq!(entries(tmp.path()), ["f.bin"]);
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

#[test]
fn atomic_write_to_a_path_naming_no_file_is_an_error_not_a_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("..");
    let err = file::write_atomic(&path, b"x").unwrap_err();
    assert!(
        matches!(&err, Error::Io { path: p, source } if p == &path && source.kind() == std::io::ErrorKind::InvalidInput),
        "{err:?}"
    );
    assert!(entries(tmp.path()).is_empty());
}
