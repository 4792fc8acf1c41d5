//! The experiments as a library, shared by the `cargo xtask` runner, the tests and (later) the
//! Python package.
//!
//! - [`RunLayout`] and [`RunDir`]: where every file of an experiment lives; [`RunLock`] and
//!   [`RunRecord`]: a run directory's one owner and its identity.
//! - [`train`](mod@train): one training run or many side by side ([`train_many`]), reporting to a
//!   [`knaf::Observer`]; [`paper_jobs`] is the paper's four worlds.
//! - [`crossval`](mod@crossval): every subset of a policy set combined ([`Combine`]: merged by
//!   `compose`, switching or the run-time mixture) and tested in every world ([`Table2`]).
//! - [`paper`]: the paper's worlds, its Table I and II, and the test [`Protocol`].
//! - [`report`]: Table I, Table II and per-run metrics as Markdown and CSV text; [`plot`] and
//!   [`atoms`]: SVG pictures as text. This crate never prints and writes only policy files,
//!   checkpoints and a run directory's `run.toml` and `run.lock` (and [`stress`] its cases'
//!   scratch files, in the directory it is given); the caller writes the text where the layout
//!   says.
//! - [`figures`]: the data behind the paper's Fig. 3.
//! - [`select`](mod@select): a run keeps its best checkpoint, scored by tests from several
//!   starts of its own training world.
//! - [`perf`]: the KOMP scaling figure (time per step against model order) from criterion's
//!   estimates.
//! - [`inspect`]: looking at a world by hand: the lidar reading at a pose, a picture of the
//!   world with its rays or a policy's test drive.
//! - [`suite`]: manifests of generated worlds, generated in parallel
//!   ([`suite::generate_suite`]), and the start poses each world is tested from.
//! - [`stress`]: the reliability cases, run against a given executable in child processes and
//!   judged.
#![warn(missing_docs)]

pub mod atoms;
pub mod crossval;
pub mod domain;
mod error;
pub mod eval;
pub mod figures;
pub mod generalist;
pub mod heldout;
pub mod inspect;
mod layout;
pub mod multiworld;
mod ownership;
pub mod paper;
pub mod perf;
pub mod plot;
pub mod policies;
pub mod report;
pub mod select;
pub mod stress;
pub mod suite;
pub mod train;

pub use crossval::{Combine, Row, SetResult, Table2, crossval_set, subsets};
pub use error::{Error, Result};
pub use eval::{Evaluation, eval};
pub use layout::{RunDir, RunLayout, refuse_overwrite};
pub use ownership::{
    RUN_RECORD_VERSION, RunLock, RunRecord, Staged, config_differences, content_hash,
};
pub use paper::Protocol;
pub use policies::{
    CombineSpec, MethodName, ResolutionName, compose_files, compose_policies,
    compose_policies_observed,
};
pub use train::{
    Overrides, Prepared, Reporter, Resume, RunOutput, RunSummary, Start, TrainJob, paper_jobs,
    prepare, train, train_jobs, train_many,
};
