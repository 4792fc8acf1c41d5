//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong in training, evaluation and policy files.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration value was rejected.
    #[error("config: {what}: {message}")]
    Config {
        /// Which setting.
        what: &'static str,
        /// Why.
        message: String,
    },
    /// A config file could not be parsed.
    #[error("{path}: {message}")]
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// Sizes that must agree did not (policy vs environment, for example).
    #[error("{what}: expected {expected}, got {got}")]
    Mismatch {
        /// What was compared.
        what: &'static str,
        /// What was required.
        expected: String,
        /// What was found.
        got: String,
    },
    /// A model update met a non-finite number (raised by [`crate::Knaf::update`], which then
    /// appends nothing).
    #[error("{what} is not finite ({value})")]
    NonFinite {
        /// What was not finite.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// Training diverged: an update at training step `step` met a non-finite number (raised
    /// by [`crate::Trainer::run`]).
    #[error("diverged at step {step}: {what} is not finite ({value})")]
    Diverged {
        /// The training step.
        step: u64,
        /// What diverged.
        what: &'static str,
        /// Its value.
        value: f64,
    },
    /// The observer asked to stop.
    #[error("stopped by the observer at step {step}")]
    Stopped {
        /// The step at which the run stopped.
        step: u64,
    },
    /// An error from the kernel library (including bad policy files).
    #[error(transparent)]
    Rkhs(#[from] rkhs::Error),
    /// An error from the simulator.
    #[error(transparent)]
    Sim(#[from] sim2d::Error),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
