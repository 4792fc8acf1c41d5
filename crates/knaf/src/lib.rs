//! Q-learning with kernel normalized advantage functions (KNAF, Algorithm 1 of Tolstaya et
//! al., "Composable Learning with Sparse Kernel Representations").
//!
//! Q(s, a) = V(s) + A(s, a), A(s, a) = -1/2 (a - pi(s))^T L(s) L(s)^T (a - pi(s)), with V, pi
//! and L in one vector-valued kernel expansion over one dictionary ([`rkhs::SparseExpansion`]),
//! pruned by KOMP after every step, plus a density rho of visited states ([`Density`]) that
//! composition uses to decide which policy speaks where.
//!
//! - [`Knaf`]: the model and one update; [`TrainConfig`]: the hyper-parameters (`default()` and `paper()`)
//!   with [`Schedule`]s; [`Trainer`]: the loop, periodic tests with the authors' protocol
//!   ([`evaluate`]), metrics, checkpoints, and an [`Observer`] (this crate never prints).
//! - [`Environment`]: Gymnasium semantics (terminated vs truncated), implemented for
//!   [`sim2d::Env`].
//! - [`PolicyFile`]: a model with its provenance in the versioned `rkhs` file format.
//!
//! ```
//! use knaf::{Knaf, PiUpdate, Rates};
//! let kernel = rkhs::Gaussian::isotropic(2, 0.75)?;
//! let mut m = Knaf::new(kernel, vec![-1.0], vec![1.0], 0.01, 0.7)?;
//! let rates = Rates {
//!     gamma: 0.9, lambda: 1e-6, alpha: 0.5, beta: 0.5, zeta: 0.001, eps: 1e-3,
//!     pi_update: PiUpdate::Paper,
//! };
//! let info = m.update(&[0.0, 0.0], &[0.5], 1.0, Some(&[0.1, 0.0]), &rates)?;
//! // y = 1 + 0.9 V(s') = 1 and Q(s, a) = 0 - 1/2 (0.01 * 0.5)^2.
//! assert!((info.delta - (1.0 + 0.5 * 0.005f64.powi(2))).abs() < 1e-12);
//! assert!(m.value(&[0.0, 0.0]) > 0.0);
//! Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![warn(missing_docs)]

mod config;
mod density;
mod env;
mod error;
mod guard;
mod model;
mod policy;
mod schedule;
mod sim;
mod train;
mod trajectory;
mod wrap;

pub use config::{
    BANDWIDTH_RANGE, MAX_BELLMAN_WINDOW, MAX_TEST_STEPS, ShieldedTraining, TrainConfig,
};
pub use density::Density;
pub use env::{Environment, Transition};
pub use error::{Divergence, Error, Result, StepSize};
pub use model::{Knaf, KnafBuilder, PiUpdate, Rates, UpdateInfo, outputs_for};
pub use policy::{
    CHECKPOINT_KIND, CHECKPOINT_VERSION, POLICY_KIND, POLICY_VERSION, PolicyFile, Provenance,
    SettingChange, load_model,
};
pub use schedule::{Domain, Schedule, Shape};
pub use sim::SimSettings;
pub use train::{
    COVERAGE_CELL, Checkpoint, Controller, EpisodeRecord, Finish, ORDER_BOUND, Observer,
    PI_WEIGHT_BOUND, Progress, Resumable, Silent, TestRecord, TestResult, Trainer, TrainerState,
    evaluate, with_stop,
};
pub use trajectory::{CRASH_MARKS, TRAJECTORY_POINTS};
pub use wrap::{ActuationNoise, Robot, Shielded};
