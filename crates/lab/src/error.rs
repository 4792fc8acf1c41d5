//! The error type of the experiments.

use std::path::{Path, PathBuf};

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
    /// A file the experiment reads does not hold what it should.
    #[error("{}: {message}", path.display())]
    BadFile {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
    /// A step an experiment needs before it can start failed.
    #[error("{what} failed: {message}")]
    Setup {
        /// The step.
        what: String,
        /// What went wrong.
        message: String,
    },
    /// A caller's parameter is out of its domain.
    #[error("{what}: {message}")]
    Invalid {
        /// The parameter.
        what: &'static str,
        /// What was wrong.
        message: String,
    },
    /// A training run failed.
    #[error(
        "training in {} failed: {source}{}{}",
        world.display(),
        checkpoint_note(good_checkpoint),
        earlier_note(earlier)
    )]
    Training {
        /// The world file.
        world: PathBuf,
        /// The run's last good checkpoint and its step, if this run has one.
        good_checkpoint: Option<(PathBuf, u64)>,
        /// Where the files of the finished run this one was to replace are (the run
        /// directory's `previous/`), if there was one.
        earlier: Option<PathBuf>,
        /// The cause.
        source: Box<knaf::Error>,
    },
    /// Staged results could not all be put in place ([`crate::Staged::commit`]).
    #[error(
        "{}: could not put the new result in place: {source}; {}",
        path.display(),
        match (restored, staged) {
            (true, _) => "the earlier results are as they were".to_string(),
            (false, Some(dir)) => format!(
                "the earlier results could not all be restored: they are in {}, the new \
                 ones in {}",
                dir.join(".previous").display(),
                dir.display()
            ),
            (false, None) => "the earlier results could not all be restored".to_string(),
        }
    )]
    Commit {
        /// The final place that could not be written.
        path: PathBuf,
        /// The cause.
        source: Box<Error>,
        /// Whether the earlier results were put back.
        restored: bool,
        /// The staging directory, kept when they were not.
        staged: Option<PathBuf>,
    },
    /// Another process holds the run directory.
    #[error(
        "{}: the run directory is in use by another run ({holder}); wait for it to finish or \
         write elsewhere",
        dir.display()
    )]
    RunLocked {
        /// The directory.
        dir: PathBuf,
        /// Who holds it, from its lock file.
        holder: String,
    },
    /// Resuming with settings other than the run's, without allowing changes.
    #[error(
        "{}: resuming with other settings than the run's: {}; allow the changes explicitly to \
         continue with the new settings (the policy's provenance records them)",
        record.display(),
        differences_note(differences)
    )]
    ResumeMismatch {
        /// The run's record (`run.toml`).
        record: PathBuf,
        /// Each field that differs: (field, the run's value, the new value).
        differences: Vec<(String, String, String)>,
    },
    /// The policies of a set disagree on simulator settings, which the set's composite,
    /// run-time controller or shield needs one of.
    #[error(
        "the policies of a set must share their simulator settings, but {other} differs from \
         {first}: {fields}"
    )]
    SimMismatch {
        /// The set's first policy.
        first: String,
        /// The first policy that differs from it.
        other: String,
        /// The `[sim]` keys that differ, with both values.
        fields: String,
    },
    /// A run record (`run.toml`) or a checkpoint does not match its run.
    #[error("{}: {message}", path.display())]
    BadRunRecord {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
}

impl Error {
    /// [`Error::Io`] naming `path`, for `map_err`.
    pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error {
        let path = path.to_path_buf();
        move |source| Error::Io { path, source }
    }
    /// How to go on, as the CLI says it: for a divergence, how to continue from the run's last
    /// good checkpoint; for a resume with other settings, how to allow them.
    pub fn hint(&self) -> Option<String> {
        match self {
            Error::Training {
                world,
                good_checkpoint: Some((path, _)),
                source,
                ..
            } if matches!(**source, knaf::Error::Diverged { .. }) => {
                let dir = path.parent().unwrap_or(std::path::Path::new("."));
                Some(format!(
                    "to continue from the last good checkpoint with smaller step sizes: cargo \
                     xtask train --world {} --out {} --resume --allow-changes --config \
                     SMALLER.toml",
                    world.display(),
                    dir.display()
                ))
            }
            Error::ResumeMismatch { .. } => {
                Some("to continue with the new settings: add --allow-changes to --resume".into())
            }
            _ => None,
        }
    }
}

fn earlier_note(earlier: &Option<PathBuf>) -> String {
    match earlier {
        Some(p) => format!("; the earlier run's files are kept in {}", p.display()),
        None => String::new(),
    }
}

fn checkpoint_note(c: &Option<(PathBuf, u64)>) -> String {
    match c {
        Some((p, step)) => format!(
            " (the run's last good checkpoint is {}, at step {step})",
            p.display()
        ),
        None => " (the run has no good checkpoint)".into(),
    }
}

fn differences_note(d: &[(String, String, String)]) -> String {
    d.iter()
        .map(|(field, old, new)| format!("{field} is {old} in the run, {new} now"))
        .collect::<Vec<_>>()
        .join("; ")
}

/// The `lab` result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
