//! The error type of the experiments.

use std::path::PathBuf;

/// Everything an experiment can fail with.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Training, testing or a policy file.
    #[error(transparent)]
    Knaf(#[from] knaf::Error),
    /// Composition.
    #[error(transparent)]
    Compose(#[from] compose::Error),
    /// A world file or the simulator.
    #[error(transparent)]
    Sim(#[from] sim2d::Error),
    /// A file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// An input the experiment needs is missing.
    #[error("{}: {problem}", path.display())]
    Missing {
        /// The path that was looked for.
        path: PathBuf,
        /// What it is and how to make it.
        problem: String,
    },
    /// A caller's parameter is out of its domain.
    #[error("{what}: {message}")]
    Invalid {
        /// The parameter.
        what: &'static str,
        /// What was wrong.
        message: String,
    },
    /// A training run failed; its files are in `dir`.
    #[error("training in {} failed: {source}{}", world.display(), checkpoint_note(checkpoint))]
    Training {
        /// The world file.
        world: PathBuf,
        /// The last checkpoint this run wrote, if any.
        checkpoint: Option<PathBuf>,
        /// The cause.
        source: Box<knaf::Error>,
    },
}

fn checkpoint_note(c: &Option<PathBuf>) -> String {
    match c {
        Some(p) => format!(" (the run's last checkpoint is {})", p.display()),
        None => " (the run wrote no checkpoint)".into(),
    }
}

/// The `lab` result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
