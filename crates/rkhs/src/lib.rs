//! Sparse vector-valued kernel expansions in a reproducing kernel Hilbert space (RKHS), kept
//! sparse by kernel orthogonal matching pursuit (KOMP).
//!
//! # The objects
//!
//! - A [`Kernel`] k(x, y) on R^d; the one provided is the [`Gaussian`] with one bandwidth per
//!   dimension, k(x, y) = exp(-1/2 sum_i (x_i - y_i)^2 / sigma_i^2).
//! - An [`Expansion`]: a dictionary of N atoms d_n in R^d with weights w_n in R^M, the function
//!   f(x) = sum_n w_n k(d_n, x). It evaluates at a point without allocating
//!   ([`Expansion::eval_into`]), at a batch of points ([`Expansion::eval_batch`], faer
//!   matrices), gives the Jacobian ([`Expansion::gradient_into`]), the squared Hilbert norm
//!   ||f||^2 = sum_m w_m^T K w_m ([`Expansion::norm_sq`]) and the density sum_n k(d_n, x)
//!   ([`Expansion::density`]).
//! - A [`SparseExpansion`]: an expansion plus the inverse V of its Gram matrix
//!   G = K + jitter I, maintained on every append and removal in O(N^2). KOMP removes atom j at
//!   a cost of ||w_j||^2 / V_jj in squared RKHS norm (re-projecting the others onto the rest of
//!   the dictionary), greedily, cheapest first, while the summed cost stays within a budget eps.
//!   The sum is exactly the squared RKHS distance between the function before and after
//!   pruning, because each residual is orthogonal to the span that remains.
//! - Removal costs and atom ids: [`SparseExpansion::removal_costs_into`] gives the cost of
//!   removing each atom in O(N) memory; every atom carries a stable id
//!   ([`SparseExpansion::atom_id`]) and a prune lists the ids it removed
//!   ([`SparseExpansion::last_removed`]), so a caller can keep its own per-atom data in step.
//! - Norms: [`Expansion::norm_sq`] is the plain RKHS norm; KOMP budgets and
//!   [`PruneReport::error_sq`] are in the jittered Gram norm
//!   ([`SparseExpansion::jittered_norm_sq`]).
//! - A [`Polk`]: online sparse regression, one functional gradient step on the squared loss
//!   per sample and a KOMP prune within a budget ([`PolkParams`]).
//! - [`file`](mod@file): a versioned binary format (magic tag, format version, checksum) for expansions
//!   and for anything else serde can describe; loading a bad file is an error, never a panic.
//!
//! # Online sparse regression in a few lines
//!
//! Functional stochastic gradient descent on the squared loss, pruned after each step (POLK;
//! [`Polk`] runs this loop, with an optional regulariser):
//!
//! ```
//! use rkhs::{Gaussian, KompParams, SparseExpansion};
//!
//! let kernel = Gaussian::new([0.3])?;
//! let mut f = SparseExpansion::new(kernel, 1, KompParams::default())?;
//! let (step, eps) = (0.5, 1e-4);
//! for t in 0..2000 {
//!     let x = [(t as f64 * 0.618_034) % 1.0 * 6.0 - 3.0];
//!     let y = x[0].sin();
//!     let residual = y - f.eval(&x)[0];
//!     f.append_and_prune(&x, &[step * residual], eps);
//! }
//! let err = (f.eval(&[1.0])[0] - 1.0f64.sin()).abs();
//! assert!(err < 0.05, "error {err}");
//! assert!(f.len() < 60, "model order {}", f.len());
//! Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # faer in the API
//!
//! Dense matrices in the public API are [faer](https://docs.rs/faer) types, deliberately and
//! only where the object is a dense matrix: batch evaluation takes a `MatRef` of queries and
//! writes a `MatMut` ([`Expansion::eval_batch_into`]), and the N x N Gram matrix and inverse
//! Gram matrix are returned as `Mat` ([`Expansion::gram`], [`SparseExpansion::inverse_gram`],
//! [`SparseExpansion::fresh_inverse_gram`]) for dense linear algebra and diagnostics.
//! Everything on the per-point hot paths takes and writes plain slices. The crate re-exports
//! the faer it was built with as [`rkhs::faer`](crate::faer), so callers name the same
//! version.
#![warn(missing_docs)]

/// Builder setters for an impl block: each `/// doc` + `field: Type;` becomes a documented
/// `#[must_use] pub fn field(mut self, value: Type) -> Self` that sets `self.field`. Exported
/// (hidden, not part of the API) only so that the workspace's knaf and compose write their
/// builders' setters with it too.
#[doc(hidden)]
#[macro_export]
macro_rules! setters {
    ($($(#[$doc:meta])* $field:ident: $ty:ty;)*) => {$(
        $(#[$doc])*
        #[must_use]
        pub fn $field(mut self, value: $ty) -> Self {
            self.$field = value;
            self
        }
    )*};
}

mod compress;
mod dense;
#[cfg(test)]
mod dispatch_tests;
mod error;
mod exp;
mod expansion;
pub mod file;
mod gram;
mod kernel;
mod polk;
mod scan;
mod simd;
mod sparse;
#[cfg(test)]
mod testing;

/// Internals that only the workspace's criterion benchmarks call; not part of the public API
/// and not covered by semver. Compiled only with the `bench-internals` feature.
#[cfg(feature = "bench-internals")]
#[doc(hidden)]
pub mod bench {
    pub use crate::exp::exp_nonpositive_in_place;
}

/// The faer crate this crate's matrix types come from (see "faer in the API" above).
pub use faer;

pub use error::{Error, FileProblem, Result};
pub use expansion::{Expansion, MAX_OUTPUTS};
pub use kernel::{AtomColumns, Gaussian, Kernel};
pub use polk::{Polk, PolkParams};
pub use simd::{FORCE_BUILD_VAR, SimdLevel};
pub use sparse::{KompParams, PruneReport, Refreshes, SparseExpansion};
