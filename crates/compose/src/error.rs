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
    /// The merge tolerance was not in [0, 1).
    #[error(
        "merge (the tolerance 1 - similarity within which pooled atoms are merged) must be in [0, 1), got {value}"
    )]
    InvalidMerge {
        /// The offending value.
        value: f64,
    },
    /// [`Solve::Blocked`](crate::Solve::Blocked) was asked of a method other than the blend.
    #[error(
        "the blocked solve is a partition of unity of the blend's shares: only the blend \
         method can use it (use the exact solve, or the blend)"
    )]
    BlockedNeedsBlend,
    /// [`Solve::Blocked`](crate::Solve::Blocked) was asked for blocks of 0 atoms.
    #[error("the blocked solve's blocks must hold at least 1 atom")]
    InvalidBlock,
    /// A solve would take more memory than [`ComposeOptions::memory_limit`](crate::ComposeOptions::memory_limit).
    #[error(
        "{what} over {atoms} pooled atoms would take up to {mib} MiB, above the memory limit of \
         {limit_mib} MiB; {hint}",
        what = if *blocked { "the largest block's solve" } else { "an exact solve" },
        mib = bytes.div_ceil(1 << 20),
        limit_mib = limit / (1 << 20),
        hint = if *blocked {
            "one policy has that many atoms: raise the limit, or compress it first (a larger eps)"
        } else {
            "use the blend with the blocked solve (the default for a blend this large), or raise the limit"
        }
    )]
    TooLarge {
        /// Atoms in the solve.
        atoms: usize,
        /// The memory it could take.
        bytes: u64,
        /// The limit.
        limit: u64,
        /// Whether it is one block of a blocked solve.
        blocked: bool,
    },
    /// The observer of [`compose_observed`](crate::compose_observed) stopped it.
    #[error("composition cancelled")]
    Cancelled,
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
