//! The versioned binary file format, the one place that knows about bincode.
//!
//! Layout (all integers little-endian):
//!
//! | bytes | field |
//! |---|---|
//! | 8 | magic tag `RKHSFILE` |
//! | 4 | container format version (1) |
//! | 8 | kind: what the payload is, ASCII, zero-padded (`EXPANSN`, `KNAF`, ...) |
//! | 4 | payload version, owned by whoever defines the kind |
//! | 8 | payload length in bytes |
//! | 8 | FNV-1a 64 checksum of the payload |
//! | n | payload: bincode 2 (standard configuration) of the serde representation |
//!
//! Reading checks each field before trusting the next, decodes with an allocation limit no
//! larger than the payload itself, and validates the decoded value (each type's `Deserialize`
//! checks its own invariants), so a wrong, truncated, corrupted or hostile file is an error,
//! never a panic or a huge allocation.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{Error, FileProblem, Result};

/// The magic tag at the start of every file.
pub const MAGIC: [u8; 8] = *b"RKHSFILE";
/// The container format version this build writes and reads.
pub const CONTAINER_VERSION: u32 = 1;
const HEADER_LEN: usize = 8 + 4 + 8 + 4 + 8 + 8;
/// Decoding never allocates more than this many bytes for one payload, whatever it claims.
const DECODE_LIMIT: usize = 1 << 30;

/// The kind tag of a payload: up to 8 ASCII bytes naming what the file holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kind(pub [u8; 8]);

impl Kind {
    /// A kind from an ASCII name of at most 8 bytes.
    pub const fn new(name: &str) -> Kind {
        let b = name.as_bytes();
        assert!(b.len() <= 8, "kind names have at most 8 bytes");
        let mut out = [0u8; 8];
        let mut i = 0;
        while i < b.len() {
            out[i] = b[i];
            i += 1;
        }
        Kind(out)
    }

    fn name(&self) -> String {
        let end = self.0.iter().position(|&b| b == 0).unwrap_or(8);
        String::from_utf8_lossy(&self.0[..end]).into_owned()
    }
}

/// The kind of a file holding one [`crate::Expansion`].
pub const EXPANSION_KIND: Kind = Kind::new("EXPANSN");
/// The payload version of [`EXPANSION_KIND`] files.
pub const EXPANSION_VERSION: u32 = 1;

fn config() -> impl bincode::config::Config {
    bincode::config::standard()
        .with_little_endian()
        .with_limit::<DECODE_LIMIT>()
}

/// FNV-1a, 64 bit: catches corruption (not tampering).
fn checksum(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Encodes `value` as a file of kind `kind` and payload version `version`.
pub fn encode<T: Serialize>(kind: Kind, version: u32, value: &T) -> Result<Vec<u8>> {
    let payload = bincode::serde::encode_to_vec(value, config()).map_err(|e| Error::BadFile {
        path: PathBuf::from("<memory>"),
        problem: FileProblem::Invalid(format!("cannot encode: {e}")),
    })?;
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&CONTAINER_VERSION.to_le_bytes());
    out.extend_from_slice(&kind.0);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&checksum(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// The header of a file, read without decoding the payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// What the file holds.
    pub kind: Kind,
    /// The payload version.
    pub version: u32,
    /// The payload length in bytes.
    pub payload_len: u64,
}

/// Reads and checks the header and checksum; returns the header and the payload bytes.
pub fn split(bytes: &[u8]) -> std::result::Result<(Header, &[u8]), FileProblem> {
    let available = bytes.len() as u64;
    if bytes.len() < 8 {
        return Err(if MAGIC.starts_with(bytes) {
            FileProblem::Truncated {
                needed: HEADER_LEN as u64,
                available,
            }
        } else {
            FileProblem::BadMagic
        });
    }
    if bytes[..8] != MAGIC {
        return Err(FileProblem::BadMagic);
    }
    if bytes.len() < HEADER_LEN {
        return Err(FileProblem::Truncated {
            needed: HEADER_LEN as u64,
            available,
        });
    }
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().expect("4 bytes"));
    let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
    let container = u32_at(8);
    if container != CONTAINER_VERSION {
        return Err(FileProblem::UnsupportedVersion {
            found: container,
            supported: CONTAINER_VERSION,
        });
    }
    let kind = Kind(bytes[12..20].try_into().expect("8 bytes"));
    let version = u32_at(20);
    let payload_len = u64_at(24);
    let sum = u64_at(32);
    let rest = &bytes[HEADER_LEN..];
    let needed = (HEADER_LEN as u64).saturating_add(payload_len);
    if (rest.len() as u64) < payload_len {
        return Err(FileProblem::Truncated { needed, available });
    }
    if rest.len() as u64 > payload_len {
        return Err(FileProblem::TrailingBytes(rest.len() as u64 - payload_len));
    }
    if checksum(rest) != sum {
        return Err(FileProblem::Checksum);
    }
    Ok((
        Header {
            kind,
            version,
            payload_len,
        },
        rest,
    ))
}

/// Decodes bytes written by [`encode`], checking the kind and that the payload version is at
/// most `max_version`. Returns the value and the payload version found.
pub fn decode<T: DeserializeOwned>(
    bytes: &[u8],
    kind: Kind,
    max_version: u32,
) -> std::result::Result<(T, u32), FileProblem> {
    let (header, payload) = split(bytes)?;
    if header.kind != kind {
        return Err(FileProblem::WrongKind {
            expected: kind.name(),
            found: header.kind.name(),
        });
    }
    if header.version > max_version || header.version == 0 {
        return Err(FileProblem::UnsupportedVersion {
            found: header.version,
            supported: max_version,
        });
    }
    let (value, used) = bincode::serde::decode_from_slice::<T, _>(payload, config())
        .map_err(|e| FileProblem::Invalid(e.to_string()))?;
    if used != payload.len() {
        return Err(FileProblem::TrailingBytes((payload.len() - used) as u64));
    }
    Ok((value, header.version))
}

/// Writes `bytes` to `path` atomically, through the `atomicwrites` crate: the bytes go to a
/// temporary file in a fresh hidden directory (`.atomicwrite<random>`) inside `path`'s own
/// directory, so concurrent writers never collide and the rename stays on one file system; the
/// file is flushed to disk, renamed over `path`, and then (on Unix) both directories are
/// flushed too, so that the rename itself survives a crash. A reader sees the old file or the
/// new one, never part of one, and a failure (the rename's too) removes the temporary
/// directory and file. The new file gets the permissions of a newly created file (0o666 less
/// the umask on Unix), not a temporary file's 0o600.
///
/// # Errors
/// [`Error::Io`] naming `path` (`InvalidInput` when it names no file, such as `/` or `a/..`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let written = match path.file_name() {
        // `atomicwrites` would panic at the rename on a path that names no file.
        None => Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a file path",
        )),
        Some(_) => atomicwrites::AtomicFile::new(path, atomicwrites::AllowOverwrite)
            .write(|f| f.write_all(bytes))
            .map_err(std::io::Error::from),
    };
    written.map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Encodes `value` and writes it to `path` atomically.
pub fn save<T: Serialize>(path: &Path, kind: Kind, version: u32, value: &T) -> Result<()> {
    let bytes = encode(kind, version, value).map_err(|e| match e {
        Error::BadFile { problem, .. } => Error::BadFile {
            path: path.to_path_buf(),
            problem,
        },
        other => other,
    })?;
    write_atomic(path, &bytes)
}

/// Reads and decodes the file at `path`. Errors name the file.
pub fn load<T: DeserializeOwned>(path: &Path, kind: Kind, max_version: u32) -> Result<(T, u32)> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode(&bytes, kind, max_version).map_err(|problem| Error::BadFile {
        path: path.to_path_buf(),
        problem,
    })
}

impl<K: crate::Kernel + Serialize + DeserializeOwned> crate::Expansion<K> {
    /// Saves the expansion to `path` (atomically) in the versioned binary format.
    pub fn save(&self, path: &Path) -> Result<()> {
        save(path, EXPANSION_KIND, EXPANSION_VERSION, self)
    }

    /// Loads an expansion saved by [`crate::Expansion::save`].
    pub fn load(path: &Path) -> Result<Self> {
        load(path, EXPANSION_KIND, EXPANSION_VERSION).map(|(v, _)| v)
    }
}
