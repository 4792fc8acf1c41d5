//! Where an experiment's files live: [`RunLayout`] for a directory of many runs (train-all,
//! crossval, figures), [`RunDir`] for one training run. Every path an experiment writes or
//! reads is built here and nowhere else.

use std::path::{Path, PathBuf};

/// `name: "file"` with its docs: a public `fn name(&self) -> PathBuf` for `dir/file`.
macro_rules! run_files {
    ($($(#[$doc:meta])* $name:ident: $file:literal,)*) => {
        $(
            $(#[$doc])*
            pub fn $name(&self) -> PathBuf {
                self.dir.join($file)
            }
        )*
    };
}

/// The files of one training run, all in one directory.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    dir: PathBuf,
}

impl RunDir {
    /// A run writing into `dir`.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        RunDir { dir: dir.into() }
    }
    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
    run_files! {
        /// The trained policy.
        policy: "policy.knaf",
        /// The latest checkpoint.
        checkpoint: "checkpoint.knaf",
        /// The latest checkpoint that passed [`knaf::Checkpoint::health`], kept under its own
        /// name so that no later write can replace it with a diverged one.
        good_checkpoint: "checkpoint.good.knaf",
        /// The best checkpoint's policy, when the run selects one
        /// ([`Selecting`](crate::select::Selecting)).
        best: "best.knaf",
        /// What the run is ([`crate::RunRecord`]).
        record: "run.toml",
        /// The lock file ([`crate::RunLock`]).
        lock: "run.lock",
        /// One row per training episode.
        metrics: "metrics.csv",
        /// One row per periodic test.
        tests: "tests.csv",
        /// Reward, Bellman error and model order against steps.
        curves: "curves.svg",
        /// The final test drive.
        trajectory: "trajectory.svg",
    }
    /// Where a fresh run moves the files of the finished run it replaces until it has its own
    /// policy (`previous/`, itself a run directory).
    pub fn previous(&self) -> RunDir {
        RunDir::new(self.dir.join("previous"))
    }
    /// Every file a run writes, the lock aside: what a new run in the directory replaces.
    pub fn files(&self) -> [PathBuf; 9] {
        [
            self.record(),
            self.checkpoint(),
            self.good_checkpoint(),
            self.policy(),
            self.best(),
            self.metrics(),
            self.tests(),
            self.curves(),
            self.trajectory(),
        ]
    }
}

/// A directory of runs: one policy set per seed, each set holding one run per world, plus the
/// cross-validation of every set.
///
/// With one seed, runs live in `<root>/<world>/` and the set's composites in
/// `<root>/composites/`; with several, in `<root>/<world>/seed<k>/` and
/// `<root>/seed<k>/composites/`. Tables are at the root.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunLayout {
    root: PathBuf,
    seeds: u64,
}

impl RunLayout {
    /// A layout of `seeds` policy sets under `root`.
    pub fn new(root: impl Into<PathBuf>, seeds: u64) -> Self {
        RunLayout {
            root: root.into(),
            seeds,
        }
    }
    /// The root directory.
    pub fn root(&self) -> &Path {
        &self.root
    }
    /// The number of policy sets.
    pub fn seeds(&self) -> u64 {
        self.seeds
    }
    /// The run of `world` with seed `seed`.
    pub fn run(&self, world: &str, seed: u64) -> RunDir {
        let dir = self.root.join(world);
        RunDir::new(if self.seeds == 1 {
            dir
        } else {
            dir.join(format!("seed{seed}"))
        })
    }
    /// The directory of policy set `seed`'s cross-validation outputs.
    pub fn set_dir(&self, seed: u64) -> PathBuf {
        if self.seeds == 1 {
            self.root.clone()
        } else {
            self.root.join(format!("seed{seed}"))
        }
    }
    /// Where set `seed`'s composite of the policies in `label` (such as `1/2/4`) is written.
    pub fn composite(&self, seed: u64, label: &str) -> PathBuf {
        self.set_dir(seed)
            .join("composites")
            .join(format!("{}.knaf", label.replace('/', "-")))
    }
    /// Pictures of the first set's full composite.
    pub fn pictures(&self) -> PathBuf {
        self.root.join("pictures")
    }
    /// The paper's Fig. 3.
    pub fn figures(&self) -> PathBuf {
        self.root.join("figures")
    }
    /// Table I as Markdown and CSV.
    pub fn train_all(&self) -> (PathBuf, PathBuf) {
        (
            self.root.join("train-all.md"),
            self.root.join("train-all.csv"),
        )
    }
    /// Table II as Markdown and CSV, and every set's cells as CSV.
    pub fn crossval(&self) -> (PathBuf, PathBuf, PathBuf) {
        (
            self.root.join("crossval.md"),
            self.root.join("crossval.csv"),
            self.root.join("crossval-sets.csv"),
        )
    }
}

/// Refuses an output `out` that is one of `inputs` (files of kind `what`, such as "policy"
/// or "world"), however spelled (through symbolic links, `..`, a relative path): writing it
/// would replace the input. An output that does not exist yet is compared through its
/// directory.
///
/// # Errors
/// [`crate::Error::Invalid`] naming the output and the input.
pub fn refuse_overwrite(out: &Path, inputs: &[&Path], what: &str) -> crate::Result<()> {
    let resolve = |p: &Path| -> Option<PathBuf> {
        p.canonicalize().ok().or_else(|| {
            let name = p.file_name()?;
            let dir = match p.parent() {
                Some(d) if !d.as_os_str().is_empty() => d.canonicalize().ok()?,
                _ => std::env::current_dir().ok()?,
            };
            Some(dir.join(name))
        })
    };
    let Some(o) = resolve(out) else {
        return Ok(());
    };
    match inputs.iter().find(|p| resolve(p) == Some(o.clone())) {
        Some(input) => Err(crate::Error::Invalid {
            what: "output",
            message: format!(
                "{}: writing it would replace the input {what} {}; write elsewhere",
                out.display(),
                input.display()
            ),
        }),
        None => Ok(()),
    }
}

/// Creates `dir` and its parents.
pub(crate) fn create_dir(dir: &Path) -> crate::Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| crate::Error::Io {
        path: dir.to_path_buf(),
        source,
    })
}

/// Creates the directory `path` lies in.
pub(crate) fn create_parent(path: &Path) -> crate::Result<()> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => create_dir(dir),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_seed_keeps_runs_at_the_top_and_several_nest_them() {
        let one = RunLayout::new("r", 1);
        assert_eq!(one.run("maze", 0).policy(), Path::new("r/maze/policy.knaf"));
        assert_eq!(one.composite(0, "1/2"), Path::new("r/composites/1-2.knaf"));
        let many = RunLayout::new("r", 3);
        assert_eq!(
            many.run("maze", 2).checkpoint(),
            Path::new("r/maze/seed2/checkpoint.knaf")
        );
        assert_eq!(
            many.composite(2, "1/2/3/4"),
            Path::new("r/seed2/composites/1-2-3-4.knaf")
        );
    }
}
