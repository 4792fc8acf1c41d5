//! Composition of KNAF policies with density-based conflict resolution (Algorithm 2 of
//! Tolstaya et al., "Composable Learning with Sparse Kernel Representations").
//!
//! Policies trained apart are merged without new samples: pool every policy's atoms, visit them
//! in a seeded uniformly random order, and where an atom's own policy has the highest density
//! of visited states among all policies, move the composite toward that policy's value there:
//! Pi <- Pi + (f_i(s) - Pi(s)) k(s, .). Finally compress with KOMP. The whole [V, pi, L]
//! output is composed, so the composite is a complete [`knaf::Knaf`] model.
//!
//! - [`compose`] with [`ComposeOptions`]: [`Method::Sequential`] (Algorithm 2, by default
//!   refined to the exact interpolant of its winning atoms), [`Method::LeastSquares`] (the
//!   authors' first approach); conflicts resolved by the learned rho, as a probability density
//!   (default) or a count, or by the dictionary proxy ([`Resolution`]).
//! - [`Switching`]: the no-merge baseline, acting with the densest policy.
#![warn(missing_docs)]

mod compose;
mod error;
mod switching;

pub use compose::{ComposeOptions, Method, Resolution, check_compatible, compose, density};
pub use error::{Error, Result};
pub use switching::Switching;
