//! The crate's error type.

/// Why policies could not be composed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// No policies were given.
    #[error("no policies to compose")]
    Empty,
    /// Two policies disagree on something that must be shared.
    #[error("policy {index} differs from policy 0 in {what}: {first} vs {other}")]
    Mismatch {
        /// The index of the offending policy.
        index: usize,
        /// What differs (kernel, bandwidths, state dimension, action dimension, action bounds).
        what: &'static str,
        /// Policy 0's value.
        first: String,
        /// The other policy's value.
        other: String,
    },
    /// A composition parameter was rejected.
    #[error("{what}: {message}")]
    Parameter {
        /// The parameter.
        what: &'static str,
        /// Why.
        message: String,
    },
    /// An error from the kernel library.
    #[error(transparent)]
    Rkhs(#[from] rkhs::Error),
    /// An error from the learning crate.
    #[error(transparent)]
    Knaf(#[from] knaf::Error),
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
