//! Composition of KNAF policies with density-based conflict resolution (Algorithm 2 of
//! Tolstaya et al., "Composable Learning with Sparse Kernel Representations"), and a mixture
//! that goes beyond it.
//!
//! Policies trained apart are merged without new samples. The paper's Algorithm 2 pools every
//! policy's atoms, visits them in a seeded uniformly random order, and where an atom's own
//! policy has the highest density of visited states among all policies, moves the composite
//! toward that policy's value there: Pi <- Pi + (f_i(s) - Pi(s)) k(s, .). Finally it
//! compresses with KOMP. The whole [V, pi, L] output is composed, so the composite is a
//! complete [`knaf::Knaf`] model: it can be evaluated, composed again and trained further.
//!
//! - [`compose`] with [`ComposeOptions`] (a [`Method`] with its own parameters, the KOMP
//!   budget and the ridge):
//!   - [`Method::Blend`] (the default): at every pooled atom, the policies mixed by their
//!     [`Shares`] (density, tilted by value), then the interpolant over all pooled atoms;
//!   - [`Method::Sequential`]: Algorithm 2, by default refined to the exact interpolant of its
//!     winning atoms;
//!   - [`Method::LeastSquares`]: the authors' first approach.
//!
//!   Densities come from the dictionary proxy (default), the learned rho as a count, or rho as
//!   a probability density ([`Resolution`]).
//! - [`Switching`]: the no-merge baseline, acting with the densest policy; [`Mixture`]: the
//!   blend evaluated at run time instead of merged. Both borrow the policies, and both also
//!   accept [`Resolution::Nearest`] (the policy with the nearest atom), which [`compose`]
//!   rejects.
#![warn(missing_docs)]

mod compose;
mod error;
mod switching;

pub use compose::{
    BLOCK_ATOMS, ComposeOptions, MAX_SWEEPS, Method, Progress, Resolution, Shares, Solve, Stage,
    check_compatible, compose, compose_observed, compose_weighted, density, exact_memory,
};
pub use error::{Error, Result};
pub use switching::{Mixture, Switching};
