//! The crate's error type.

/// Why policies could not be composed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// No policies were given.
    #[error("no policies to compose")]
    Empty,
    /// Weights of [`crate::compose_weighted`] that do not fit the policies or the method.
    #[error("composition weights: {message}")]
    InvalidWeights {
        /// What is wrong.
        message: String,
    },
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
    /// The temperature of the shares was not > 0 (or infinite).
    #[error("temperature must be > 0 (or infinite), got {value}")]
    InvalidTemperature {
        /// The offending value.
        value: f64,
    },
    /// The KOMP budget was not finite and >= 0.
    #[error("eps (the KOMP budget) must be finite and >= 0, got {value}")]
    InvalidEps {
        /// The offending value.
        value: f64,
    },
    /// The ridge was not finite and >= 0.
    #[error("ridge must be finite and >= 0, got {value}")]
    InvalidRidge {
        /// The offending value.
        value: f64,
    },
    /// [`Resolution::Nearest`](crate::Resolution::Nearest) was asked of [`compose`](crate::compose).
    #[error(
        "resolution Nearest cannot resolve conflicts at pooled atoms (each atom is its own \
         nearest atom); use it with the Switching or Mixture controllers, and Dictionary, \
         Learned or Normalized to compose"
    )]
    NearestAtPooledAtoms,
    /// The ridged Gram matrix of the atoms to solve at was not numerically positive definite
    /// (atoms that coincide, at a ridge too small to separate them).
    #[error(
        "the Gram matrix of {atoms} pooled atoms plus ridge {ridge} is not positive definite; \
         increase the ridge"
    )]
    NotPositiveDefinite {
        /// How many atoms were solved at.
        atoms: usize,
        /// The ridge that was added.
        ridge: f64,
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
