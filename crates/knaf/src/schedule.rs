//! Schedules for learning rates, budgets and exploration noise, as functions of the step t.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A value that may change with the training step t.
///
/// In a config file: `alpha = 0.25` (constant) or a table such as
/// `alpha = { kind = "linear", initial = 0.5, final = 0.1, start = 0, stop = 100000 }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Schedule {
    /// The same value at every step.
    Constant(f64),
    /// One of the shaped schedules.
    Shaped(Shape),
}

/// The shaped schedules (the authors' set).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Shape {
    /// `initial` until `start`, then linear to `final` at `stop`, then `final`.
    Linear {
        /// Value before `start`.
        initial: f64,
        /// Value from `stop` on.
        #[serde(rename = "final")]
        final_value: f64,
        /// First step of the ramp.
        start: u64,
        /// Last step of the ramp.
        stop: u64,
    },
    /// `max(floor, initial * decay^t)`.
    Exponential {
        /// Value at t = 0.
        initial: f64,
        /// Factor per step, in (0, 1].
        decay: f64,
        /// Lower bound.
        #[serde(default)]
        floor: f64,
    },
    /// `initial * (t0 / (t0 + t))^power`.
    Power {
        /// Value at t = 0.
        initial: f64,
        /// Time scale, > 0.
        t0: f64,
        /// Exponent, >= 0.
        power: f64,
    },
}

impl From<f64> for Schedule {
    fn from(v: f64) -> Self {
        Schedule::Constant(v)
    }
}

impl Schedule {
    /// The value at step `t`.
    pub fn at(&self, t: u64) -> f64 {
        match *self {
            Schedule::Constant(v) => v,
            Schedule::Shaped(Shape::Linear {
                initial,
                final_value,
                start,
                stop,
            }) => {
                if t <= start {
                    initial
                } else if t >= stop {
                    final_value
                } else {
                    let f = (t - start) as f64 / (stop - start) as f64;
                    initial + f * (final_value - initial)
                }
            }
            Schedule::Shaped(Shape::Exponential {
                initial,
                decay,
                floor,
            }) => (initial * decay.powf(t as f64)).max(floor),
            Schedule::Shaped(Shape::Power { initial, t0, power }) => {
                initial * (t0 / (t0 + t as f64)).powf(power)
            }
        }
    }

    /// Checks the schedule's parameters; `what` names it in the error.
    pub fn validate(&self, what: &'static str) -> Result<()> {
        let bad = |message: String| Err(Error::Config { what, message });
        let finite = |v: f64| v.is_finite();
        match *self {
            Schedule::Constant(v) if !finite(v) => bad(format!("must be finite, got {v}")),
            Schedule::Shaped(Shape::Linear {
                initial,
                final_value,
                start,
                stop,
            }) => {
                if !(finite(initial) && finite(final_value)) {
                    bad("linear: values must be finite".into())
                } else if stop <= start {
                    bad(format!(
                        "linear: stop ({stop}) must be after start ({start})"
                    ))
                } else {
                    Ok(())
                }
            }
            Schedule::Shaped(Shape::Exponential {
                initial,
                decay,
                floor,
            }) => {
                let decay_ok = decay > 0.0 && decay <= 1.0;
                if !finite(initial) || !finite(floor) || !decay_ok {
                    bad(format!("exponential: decay must be in (0, 1], got {decay}"))
                } else {
                    Ok(())
                }
            }
            Schedule::Shaped(Shape::Power { initial, t0, power }) => {
                let t0_ok = t0 > 0.0 && t0.is_finite();
                let power_ok = power >= 0.0;
                if !finite(initial) || !t0_ok || !power_ok {
                    bad("power: need finite initial, t0 > 0 and power >= 0".into())
                } else {
                    Ok(())
                }
            }
            Schedule::Constant(_) => Ok(()),
        }
    }
}
