//! Schedules for learning rates, budgets and exploration noise, as functions of the step t.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, count, num};

/// A value that may change with the training step t.
///
/// In a config file: `alpha = 0.25` (constant) or a table such as
/// `alpha = { kind = "linear", initial = 0.5, final = 0.1, start = 0, stop = 100000 }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(
    untagged,
    expecting = "expected a number (a constant step size) or a schedule table such as { kind = \"linear\", initial = 0.5, final = 0.1, start = 0, stop = 100000 }"
)]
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

    /// Checks the schedule's parameters, and that every value it takes lies in `domain`.
    /// `field` is the schedule's name in the config (`alpha`); errors name the parameter at
    /// fault by its dotted path (`alpha.floor`).
    ///
    /// Every shape is monotone in t, so its values lie between the endpoint parameters it is
    /// built from: `initial` and `final` (linear), `initial` and `floor` (exponential; the
    /// floor is reached once `initial * decay^t` falls below it, or the value underflows), and
    /// `initial` and the limit 0 (power; for a positive domain the value at t = `u64::MAX` must
    /// not have underflowed to 0).
    ///
    /// # Errors
    /// [`Error::ConfigValue`] naming the field.
    pub fn validate(&self, field: &str, domain: Domain) -> Result<()> {
        let bad = |sub: &str, message: String| {
            Err(Error::ConfigValue {
                field: if sub.is_empty() {
                    field.to_owned()
                } else {
                    format!("{field}.{sub}")
                },
                message,
            })
        };
        let value = |sub: &str, v: f64| {
            if domain.contains(v) {
                Ok(())
            } else {
                bad(
                    sub,
                    format!("must be {}, got {}", domain.describe(), num(v)),
                )
            }
        };
        match *self {
            Schedule::Constant(v) => value("", v),
            Schedule::Shaped(Shape::Linear {
                initial,
                final_value,
                start,
                stop,
            }) => {
                value("initial", initial)?;
                value("final", final_value)?;
                if stop <= start {
                    return bad(
                        "stop",
                        format!(
                            "must be after start ({}), got {}",
                            count(start),
                            count(stop)
                        ),
                    );
                }
                Ok(())
            }
            Schedule::Shaped(Shape::Exponential {
                initial,
                decay,
                floor,
            }) => {
                value("initial", initial)?;
                if !(decay > 0.0 && decay <= 1.0) {
                    return bad("decay", format!("must be in (0, 1], got {}", num(decay)));
                }
                value("floor", floor)
            }
            Schedule::Shaped(Shape::Power { initial, t0, power }) => {
                value("initial", initial)?;
                if !(t0.is_finite() && t0 > 0.0) {
                    return bad("t0", format!("must be finite and > 0, got {}", num(t0)));
                }
                if !(power.is_finite() && power >= 0.0) {
                    return bad(
                        "power",
                        format!("must be finite and >= 0, got {}", num(power)),
                    );
                }
                let last = self.at(u64::MAX);
                if !domain.contains(last) {
                    return bad(
                        "",
                        format!(
                            "must be {} at every step, but falls to {} (raise t0 or lower power)",
                            domain.describe(),
                            num(last)
                        ),
                    );
                }
                Ok(())
            }
        }
    }
}

/// The values a [`Schedule`] may take (see [`Schedule::validate`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Domain {
    /// Any finite number.
    Finite,
    /// Finite and >= 0 (step sizes, noise).
    NonNegative,
    /// Finite and > 0 (the KOMP budget).
    Positive,
}

impl Domain {
    /// Whether `v` lies in the domain (NaN never does).
    #[must_use]
    pub fn contains(self, v: f64) -> bool {
        v.is_finite()
            && match self {
                Domain::Finite => true,
                Domain::NonNegative => v >= 0.0,
                Domain::Positive => v > 0.0,
            }
    }

    /// The domain in words, for messages: `finite and > 0`.
    #[must_use]
    pub fn describe(self) -> &'static str {
        match self {
            Domain::Finite => "finite",
            Domain::NonNegative => "finite and >= 0",
            Domain::Positive => "finite and > 0",
        }
    }
}
