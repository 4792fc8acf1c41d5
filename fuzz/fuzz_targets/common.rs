//! Shared by the targets: a scratch file per process, and files whose payload is the input
//! (with a valid header and checksum, so the fuzzer reaches the payload decoder).
#![allow(dead_code)] // each target uses part of it

use std::path::PathBuf;

/// A file in /dev/shm (or the temporary directory) private to this process.
pub fn scratch(name: &str) -> PathBuf {
    let dir = if std::path::Path::new("/dev/shm").is_dir() {
        PathBuf::from("/dev/shm")
    } else {
        std::env::temp_dir()
    };
    dir.join(format!("kfuzz-{}-{name}", std::process::id()))
}

/// `bytes` written to the scratch file `name`; returns its path.
pub fn scratch_file(name: &str, bytes: &[u8]) -> PathBuf {
    let path = scratch(name);
    std::fs::write(&path, bytes).expect("scratch file");
    path
}

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The input as a whole file (first byte even), or as the payload of a file of `kind` and
/// `version` (first byte odd).
pub fn file_bytes(data: &[u8], kind: rkhs::file::Kind, version: u32) -> Vec<u8> {
    let Some((&mode, rest)) = data.split_first() else {
        return Vec::new();
    };
    if mode % 2 == 0 {
        return rest.to_vec();
    }
    // A valid header for an empty payload, then the payload's length and checksum patched in.
    let mut out = rkhs::file::encode(kind, version, &()).expect("the unit value encodes");
    let header = out.len();
    out[header - 16..header - 8].copy_from_slice(&(rest.len() as u64).to_le_bytes());
    out[header - 8..header].copy_from_slice(&fnv1a(rest).to_le_bytes());
    out.extend_from_slice(rest);
    out
}
