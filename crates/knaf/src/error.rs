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
    /// A [`crate::TrainConfig`] value is outside its domain (raised by
    /// [`crate::TrainConfig::validate`] and [`crate::TrainConfig::load`]).
    #[error("config: {field}: {message}")]
    ConfigValue {
        /// The field's dotted path as in the config file: `eps`, `alpha.floor`,
        /// `sim.range_noise`, `bandwidth[0]`.
        field: String,
        /// The domain and the value found, e.g. `must be finite and > 0, got -1`.
        message: String,
    },
    /// A config file could not be parsed, or a value in it is outside its domain.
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
    /// Training diverged at training step `step` (raised by [`crate::Trainer::run`]): an
    /// update met a non-finite number, or the model ran away (see [`Divergence`]).
    #[error("diverged at step {step}: {reason}")]
    Diverged {
        /// The training step whose update diverged (not counted in the trainer's steps).
        step: u64,
        /// What diverged.
        reason: Divergence,
    },
    /// A setting cannot change when a run is resumed (it is fixed in the model).
    #[error(
        "config: {field} cannot change on resume ({why}): the run has {old}, the new config {new}"
    )]
    FixedSetting {
        /// The config field.
        field: &'static str,
        /// Its value in the run.
        old: String,
        /// The value asked for.
        new: String,
        /// Why it is fixed.
        why: &'static str,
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

/// A step size at a training step, beside the default config's at the same step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSize {
    /// `alpha` (V's), `beta` (pi's) or `zeta` (L's).
    pub name: &'static str,
    /// Its value.
    pub value: f64,
    /// The default config's.
    pub default: f64,
}

fn suspect_note(s: &Option<StepSize>) -> String {
    match s {
        Some(s) => format!(
            "the step size furthest above its default is {} = {} (default {}): lower it",
            s.name,
            num(s.value),
            num(s.default)
        ),
        None => "a step size is too large: pi's (beta), or V's (alpha) or L's (zeta), whose \
                 updates move pi"
            .into(),
    }
}

/// "a new weight of V (step size alpha)" and so on: output `k` of the [V, pi, L] weights of a
/// model with `q` action dimensions, and the step size that updates it.
pub(crate) fn new_weight_of(k: usize, q: usize) -> &'static str {
    match output_of(k, q) {
        0 => "a new weight of V (step size alpha)",
        1 => "a new weight of pi (step size beta)",
        _ => "a new weight of L (step size zeta)",
    }
}

/// [`new_weight_of`] for a weight already in the model.
pub(crate) fn weight_of(k: usize, q: usize) -> &'static str {
    match output_of(k, q) {
        0 => "a weight of V (step size alpha)",
        1 => "a weight of pi (step size beta)",
        _ => "a weight of L (step size zeta)",
    }
}

/// For a value that step sizes feed: which config fields to lower.
fn step_hint(what: &str, suspect: &Option<StepSize>) -> String {
    match suspect {
        Some(_) => format!("; {}", suspect_note(suspect)),
        None if what.contains("step size") => {
            "; lower that step size in the config (its fields alpha, beta and zeta are V's, \
             pi's and L's)"
                .into()
        }
        None => String::new(),
    }
}

/// 0 for V, 1 for pi, 2 for L.
fn output_of(k: usize, q: usize) -> usize {
    match k {
        0 => 0,
        k if k <= q => 1,
        _ => 2,
    }
}

/// Why a training run was stopped as diverged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Divergence {
    /// An update met a non-finite number (see [`Error::NonFinite`]).
    #[error("{what} is not finite ({value}){}", step_hint(what, suspect))]
    NonFinite {
        /// What was not finite, and the step sizes that feed it.
        what: &'static str,
        /// Its value.
        value: f64,
        /// For a value the step sizes feed, the one furthest above its default (by ratio), if
        /// any is above it (`None` from [`crate::Checkpoint::health`], which knows no step).
        suspect: Option<StepSize>,
    },
    /// A weight of the policy pi grew beyond [`crate::PI_WEIGHT_BOUND`] widths of its action
    /// bound: a step size is far too large for the task (pi's, beta, directly; V's, alpha,
    /// and L's, zeta, through the advantage that moves pi).
    #[error(
        "a weight of pi (action {action}) is {value:.3e}, beyond {bound:.3e} \
         ({} times the action range); {}",
        crate::PI_WEIGHT_BOUND,
        suspect_note(suspect)
    )]
    PiWeight {
        /// The action dimension.
        action: usize,
        /// The weight.
        value: f64,
        /// The bound it crossed.
        bound: f64,
        /// Of the step sizes alpha, beta and zeta at the diverged step, the one furthest above
        /// its default (by ratio), if any is above it (`None` from [`crate::Checkpoint::health`],
        /// which knows no step).
        suspect: Option<StepSize>,
    },
    /// The model order grew beyond [`crate::ORDER_BOUND`] atoms more than the run started with
    /// and beyond half the steps run: KOMP keeps almost every sample (the budget eps is too
    /// small for the size of the updates, or the step sizes too large).
    #[error(
        "the model order is {order} after {steps} steps (bound {bound}): KOMP keeps almost every \
         sample; eps is too small or the step sizes too large"
    )]
    ModelOrder {
        /// The model order.
        order: usize,
        /// Steps run (in this run's count).
        steps: u64,
        /// The order bound it crossed.
        bound: usize,
    },
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A number for an error message: plain (`0.9`, `1000`) when that is short, scientific
/// (`1e-200`, `1e18`) when plain notation would be long, so no message prints hundreds of
/// digits.
pub(crate) fn num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e6).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// [`num`] for a count.
pub(crate) fn count(v: u64) -> String {
    if v < 1_000_000 {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}
