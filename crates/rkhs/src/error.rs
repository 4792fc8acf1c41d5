//! The crate's error type: everything that can go wrong with input from outside.

use std::path::PathBuf;

/// What can go wrong when building kernels and expansions from user input, or reading files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A kernel bandwidth was not finite and positive.
    #[error("bandwidth {index} must be finite and > 0, got {value}")]
    InvalidBandwidth {
        /// Which input dimension.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A kernel needs at least one input dimension.
    #[error("a kernel needs at least one input dimension")]
    ZeroDimension,
    /// Two sizes that must agree did not.
    #[error("{what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was being checked.
        what: &'static str,
        /// The size that was required.
        expected: usize,
        /// The size that was given.
        got: usize,
    },
    /// A number that must be finite was not.
    #[error("{what} must be finite, got {value}")]
    NonFinite {
        /// What was being checked.
        what: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A parameter was outside its allowed range.
    #[error("{what}: {message}")]
    InvalidParameter {
        /// The parameter.
        what: &'static str,
        /// Why it was rejected.
        message: String,
    },
    /// The jittered Gram matrix G = K + jitter I of a dictionary was not numerically positive
    /// definite: its Cholesky factorisation met a pivot that was not positive. This happens
    /// when atoms (nearly) coincide and the jitter is too small to tell them apart.
    #[error(
        "the jittered Gram matrix of {atoms} atoms is not numerically positive definite \
         (Cholesky pivot {pivot} is not positive); increase the jitter (now {jitter})"
    )]
    NotPositiveDefinite {
        /// The number of atoms N (the order of G).
        atoms: usize,
        /// The index of the first pivot that was not positive (an atom index).
        pivot: usize,
        /// The jitter that was added to the diagonal.
        jitter: f64,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file's contents were not what was expected.
    #[error("{path}: {problem}")]
    BadFile {
        /// The file (or `<memory>` for a byte buffer).
        path: PathBuf,
        /// What was wrong.
        problem: FileProblem,
    },
}

/// Why the bytes of a file were rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FileProblem {
    /// The file is shorter than its header or than the payload its header announces.
    #[error("truncated: {needed} bytes needed, {available} available")]
    Truncated {
        /// Bytes the header says should be there.
        needed: u64,
        /// Bytes that are there.
        available: u64,
    },
    /// The file does not start with the magic tag: it is not one of our files.
    #[error("not an rkhs file (bad magic tag)")]
    BadMagic,
    /// The file holds a different kind of object than the one asked for.
    #[error("holds a {found:?} object, expected {expected:?}")]
    WrongKind {
        /// The kind asked for.
        expected: String,
        /// The kind in the file.
        found: String,
    },
    /// The file was written by a newer (or unknown) version of the format.
    #[error("format version {found} is not supported (this build reads up to {supported})")]
    UnsupportedVersion {
        /// Version in the file.
        found: u32,
        /// Highest version this build reads.
        supported: u32,
    },
    /// The payload's checksum does not match: the file is corrupted.
    #[error("checksum mismatch: the file is corrupted")]
    Checksum,
    /// Extra bytes follow the payload.
    #[error("{0} unexpected trailing bytes")]
    TrailingBytes(u64),
    /// The payload could not be decoded or failed validation.
    #[error("invalid contents: {0}")]
    Invalid(String),
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A parameter that must be finite and > 0: otherwise [`Error::InvalidParameter`] naming it.
pub(crate) fn check_positive(what: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        return Ok(());
    }
    Err(Error::InvalidParameter {
        what,
        message: format!("must be finite and > 0, got {value}"),
    })
}

/// A parameter that must be finite and >= 0: otherwise [`Error::InvalidParameter`] naming it.
pub(crate) fn check_non_negative(what: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        return Ok(());
    }
    Err(Error::InvalidParameter {
        what,
        message: format!("must be finite and >= 0, got {value}"),
    })
}
