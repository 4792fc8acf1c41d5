//! One-shot KOMP of a whole expansion: [`SparseExpansion::compress`] and
//! [`SparseExpansion::interpolate`].
//!
//! [`SparseExpansion::from_expansion`] followed by [`SparseExpansion::prune`] factorises the
//! Gram matrix, inverts it, packs the inverse and then downdates it in place once per removed
//! atom: a full pass over N^2 / 2 numbers per removal. Here the greedy loop reads the dense
//! inverse V and keeps the removals as a low-rank correction instead,
//! V_t = V - sum_s u_s u_s^T (u_s the s-th removed column over its pivot's square root), so a
//! removal costs O(N r) for the r removals so far; the inverse over the kept atoms is formed
//! once at the end (one rank-r product). [`SparseExpansion::interpolate`] also shares the
//! Cholesky factor of its ridge solve with the compression when the ridge equals the jitter.

use faer::{Accum, Mat, MatRef, Par};

use crate::dense;
use crate::error::{Error, Result};
use crate::expansion::Expansion;
use crate::gram::GramInverse;
use crate::kernel::Kernel;
use crate::sparse::{KompParams, PruneReport, SparseExpansion};

impl<K: Kernel> SparseExpansion<K> {
    /// Wraps `f` and prunes it with budget `eps`: the result of
    /// [`SparseExpansion::from_expansion`] followed by [`SparseExpansion::prune`] (the same
    /// greedy choices, the same projection, equal up to rounding), computed with one
    /// factorisation and without updating the inverse per removed atom. O(N^3 + N r (N + M))
    /// for r removed atoms, against O(N^3 + r N^2) memory passes for the two calls.
    ///
    /// Atom ids are as after `from_expansion` then `prune`: the atoms are numbered 0..N in
    /// slot order, the kept ones keep their relative order, and
    /// [`SparseExpansion::last_removed`] lists the removed ids in removal order.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for invalid `params` or a negative or NaN `eps`;
    /// [`Error::NotPositiveDefinite`] when K + jitter I is not numerically positive definite.
    pub fn compress(f: Expansion<K>, params: KompParams, eps: f64) -> Result<(Self, PruneReport)> {
        params.validate()?;
        check_eps(eps)?;
        let par = Par::rayon(0);
        let l = factor(f.gram(), params.jitter, par)?;
        Ok(prune_with_inverse(
            f,
            dense::inverse(l.as_ref(), par),
            params,
            eps,
        ))
    }

    /// The kernel ridge interpolant of `targets` at `atoms`, compressed by KOMP with budget
    /// `eps`: weights W = (K + ridge I)^{-1} Y over every atom (one row of `atoms`, N x d, per
    /// atom; one row of `targets`, N x M, per atom), then [`SparseExpansion::compress`]. When
    /// `ridge` equals `params.jitter` the solve and the compression share one Cholesky
    /// factorisation (O(N^3) once); otherwise K + jitter I is factorised again.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for invalid `params`, a negative, NaN or infinite `ridge`,
    /// a negative or NaN `eps`, or `atoms` and `targets` of different lengths;
    /// [`Error::DimensionMismatch`] / [`Error::InvalidOutputs`] from building the expansion;
    /// [`Error::NotPositiveDefinite`] when K + ridge I or K + jitter I is not numerically
    /// positive definite.
    pub fn interpolate(
        kernel: K,
        atoms: MatRef<'_, f64>,
        targets: MatRef<'_, f64>,
        ridge: f64,
        params: KompParams,
        eps: f64,
    ) -> Result<(Self, PruneReport)> {
        params.validate()?;
        check_eps(eps)?;
        if !(ridge.is_finite() && ridge >= 0.0) {
            return Err(Error::InvalidParameter {
                what: "ridge",
                message: format!("must be finite and >= 0, got {ridge:e}"),
            });
        }
        if atoms.nrows() != targets.nrows() {
            return Err(Error::InvalidParameter {
                what: "targets",
                message: format!(
                    "{} rows of targets for {} atoms",
                    targets.nrows(),
                    atoms.nrows()
                ),
            });
        }
        let m = targets.ncols();
        let mut f = Expansion::new(kernel, m)?;
        f.reserve(atoms.nrows());
        let zeros = vec![0.0; m];
        let mut x = vec![0.0; atoms.ncols()];
        for i in 0..atoms.nrows() {
            for (j, xj) in x.iter_mut().enumerate() {
                *xj = atoms[(i, j)];
            }
            f.try_push(&x, &zeros)?;
        }
        let k = f.gram();
        let shared = ridge == params.jitter;
        let par = Par::rayon(0);
        let (w, inverse) = if shared {
            let l = factor(k, ridge, par)?;
            (
                dense::solve(l.as_ref(), targets, par),
                dense::inverse(l.as_ref(), par),
            )
        } else {
            let l = factor(k.clone(), ridge, par)?;
            let w = dense::solve(l.as_ref(), targets, par);
            let l = factor(k, params.jitter, par)?;
            (w, dense::inverse(l.as_ref(), par))
        };
        for (i, wi) in f.weights_mut().chunks_exact_mut(m).enumerate() {
            for (j, v) in wi.iter_mut().enumerate() {
                *v = w[(i, j)];
            }
        }
        Ok(prune_with_inverse(f, inverse, params, eps))
    }
}

fn check_eps(eps: f64) -> Result<()> {
    if eps.is_nan() || eps < 0.0 {
        return Err(Error::InvalidParameter {
            what: "eps",
            message: format!("must be >= 0, got {eps:e}"),
        });
    }
    Ok(())
}

/// The Cholesky factor of `k + shift I`.
fn factor(k: Mat<f64>, shift: f64, par: Par) -> Result<Mat<f64>> {
    let n = k.nrows();
    dense::cholesky(k, shift, par).map_err(|pivot| Error::NotPositiveDefinite {
        atoms: n,
        pivot,
        jitter: shift,
    })
}

/// The greedy loop of [`SparseExpansion::prune`] on `f`, given the dense inverse `v` of its
/// jittered Gram matrix.
fn prune_with_inverse<K: Kernel>(
    mut f: Expansion<K>,
    v: Mat<f64>,
    params: KompParams,
    eps: f64,
) -> (SparseExpansion<K>, PruneReport) {
    let n = f.len();
    let m = f.outputs();
    let mut alive = vec![true; n];
    let mut diag: Vec<f64> = (0..n).map(|i| v[(i, i)]).collect();
    // Row s: the s-th removed column of the then-current inverse over sqrt of its pivot.
    let mut corrections: Vec<f64> = Vec::new();
    let mut removed: Vec<usize> = Vec::new();
    let mut col = vec![0.0; n];
    let mut wj = vec![0.0; m];
    let mut spent = 0.0;
    loop {
        let mut best = usize::MAX;
        let mut best_c = f64::INFINITY;
        for j in (0..n).filter(|&j| alive[j]) {
            let c = norm_sq(f.weight(j)) / diag[j];
            if c < best_c || best == usize::MAX {
                best_c = c;
                best = j;
            }
        }
        // Negated so that a NaN budget or cost stops pruning.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if best == usize::MAX || !(spent + best_c <= eps) {
            break;
        }
        spent += best_c;
        // Column `best` of the current inverse: V e_best minus the corrections so far.
        for (i, c) in col.iter_mut().enumerate() {
            *c = v[(i, best)];
        }
        for u in corrections.chunks_exact(n) {
            let ub = u[best];
            if ub != 0.0 {
                for (c, &ui) in col.iter_mut().zip(u) {
                    *c -= ui * ub;
                }
            }
        }
        let p = col[best];
        // Re-project: w_i -= (V_ij / V_jj) w_j; the diagonal loses V_ij^2 / V_jj.
        wj.copy_from_slice(f.weight(best));
        for i in (0..n).filter(|&i| alive[i] && i != best) {
            let c = col[i] / p;
            for (a, &b) in f.weight_mut(i).iter_mut().zip(&wj) {
                *a -= c * b;
            }
            diag[i] -= col[i] * col[i] / p;
        }
        alive[best] = false;
        removed.push(best);
        let scale = 1.0 / p.sqrt();
        corrections.extend(col.iter().map(|c| c * scale));
    }

    let kept: Vec<usize> = (0..n).filter(|&i| alive[i]).collect();
    // The inverse over the kept atoms: V[K, K] - U_K^T U_K.
    let nk = kept.len();
    let mut vk = Mat::from_fn(nk, nk, |a, b| v[(kept[a], kept[b])]);
    drop(v);
    let r = removed.len();
    if r > 0 && nk > 0 {
        let uk = Mat::from_fn(r, nk, |s, a| corrections[s * n + kept[a]]);
        faer::linalg::matmul::matmul(
            vk.as_mut(),
            Accum::Add,
            uk.transpose(),
            uk.as_ref(),
            -1.0,
            Par::rayon(0),
        );
    }
    f.retain_sorted(&kept);
    let report = PruneReport {
        removed: r,
        error_sq: spent,
        kept_new: n > 0 && alive[n - 1],
    };
    let s = SparseExpansion::from_parts(
        f,
        GramInverse::from_dense(vk.as_ref()),
        params,
        kept.iter().map(|&i| i as u64).collect(),
        n as u64,
        removed.iter().map(|&i| i as u64).collect(),
    );
    (s, report)
}

#[inline]
fn norm_sq(w: &[f64]) -> f64 {
    w.iter().map(|v| v * v).sum()
}
