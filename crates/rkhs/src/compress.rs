//! One-shot KOMP of a whole expansion: [`SparseExpansion::compress`] and
//! [`SparseExpansion::interpolate`].
//!
//! [`SparseExpansion::from_expansion`] followed by [`SparseExpansion::prune`] factorises the
//! Gram matrix, inverts it (O(N^3) twice over), packs the inverse and then downdates it in
//! place once per removed atom: a full pass over N^2 / 2 numbers per removal. Here only the
//! triangular inverse M = L^{-1} of the Cholesky factor is formed: V = M^T M, so the removal
//! costs need the column norms of M, and a removed atom's column of V is M^T M e_j, computed
//! for a batch of the cheapest atoms at a time. The removals are kept as a low-rank correction,
//! V_t = V - sum_s u_s u_s^T (u_s the s-th removed column over its pivot's square root), so a
//! removal costs O(N r) for the r removals so far. The result's inverse is deferred
//! ([`SparseExpansion::deferred`]). [`SparseExpansion::interpolate`] also shares the Cholesky
//! factor of its ridge solve with the compression when the ridge equals the jitter.

use faer::{Accum, Mat, MatRef, Par};

use crate::dense;
use crate::error::{Error, Result};
use crate::expansion::Expansion;
use crate::kernel::Kernel;
use crate::sparse::{KompParams, PruneReport, SparseExpansion};

impl<K: Kernel> SparseExpansion<K> {
    /// Wraps `f` and prunes it with budget `eps`: the result of
    /// [`SparseExpansion::from_expansion`] followed by [`SparseExpansion::prune`] (the same
    /// greedy choices, the same projection, equal up to rounding), computed with one
    /// factorisation and without updating the inverse per removed atom: O(2 N^3 / 3) for the
    /// factor and its triangular inverse, plus O(N^2) per removed atom in batched matrix
    /// products, against O(4 N^3 / 3) and a memory pass per removal for the two calls. The
    /// inverse of the result is deferred ([`SparseExpansion::has_inverse`] is false until an
    /// append or prune needs it).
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
        Ok(prune_factored(f, l, params, eps, par))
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
    /// [`Error::DimensionMismatch`], [`Error::ZeroDimension`] or [`Error::InvalidParameter`]
    /// (`outputs`) from building the expansion;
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
        let (w, l) = if shared {
            let l = factor(k, ridge, par)?;
            (dense::solve(l.as_ref(), targets, par), l)
        } else {
            let l = factor(k.clone(), ridge, par)?;
            let w = dense::solve(l.as_ref(), targets, par);
            (w, factor(k, params.jitter, par)?)
        };
        for (i, wi) in f.weights_mut().chunks_exact_mut(m).enumerate() {
            for (j, v) in wi.iter_mut().enumerate() {
                *v = w[(i, j)];
            }
        }
        Ok(prune_factored(f, l, params, eps, par))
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

/// Columns of V = G^{-1} computed per batch: enough to cover the atoms a prune is likely to
/// remove next without a pass over L^{-1} for each.
const COLUMN_BATCH: usize = 64;

/// The greedy loop of [`SparseExpansion::prune`] on `f`, given the lower Cholesky factor `l`
/// of its jittered Gram matrix G. With M = L^{-1} (O(N^3 / 3)), V = G^{-1} = M^T M: its
/// diagonal is the column norms of M, and the column of V of an atom about to be removed is
/// M^T M e_j, computed for [`COLUMN_BATCH`] of the cheapest atoms at a time (one matrix
/// product). The result's inverse is deferred: an expansion that is only evaluated, saved or
/// composed never needs it.
fn prune_factored<K: Kernel>(
    mut f: Expansion<K>,
    l: Mat<f64>,
    params: KompParams,
    eps: f64,
    par: Par,
) -> (SparseExpansion<K>, PruneReport) {
    let n = f.len();
    let m = f.outputs();
    let mut minv = Mat::<f64>::zeros(n, n);
    faer::linalg::triangular_inverse::invert_lower_triangular(minv.as_mut(), l.as_ref(), par);
    drop(l);
    let mut diag: Vec<f64> = (0..n)
        .map(|j| (j..n).map(|k| minv[(k, j)] * minv[(k, j)]).sum())
        .collect();
    let mut alive = vec![true; n];
    // slot[j]: where column j of V (the original inverse) is in `columns`, if computed.
    let mut slot = vec![usize::MAX; n];
    let mut columns: Vec<f64> = Vec::new();
    // Row s: the s-th removed column of the then-current inverse over sqrt of its pivot.
    let mut corrections: Vec<f64> = Vec::new();
    let mut removed: Vec<usize> = Vec::new();
    let mut col = vec![0.0; n];
    let mut wj = vec![0.0; m];
    let mut spent = 0.0;
    let cost = |f: &Expansion<K>, diag: &[f64], j: usize| norm_sq(f.weight(j)) / diag[j];
    loop {
        let mut best = usize::MAX;
        let mut best_c = f64::INFINITY;
        for j in (0..n).filter(|&j| alive[j]) {
            let c = cost(&f, &diag, j);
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
        if slot[best] == usize::MAX {
            // This atom and the next cheapest ones without a column: V[:, S] = M^T M[:, S].
            let mut batch: Vec<usize> = (0..n)
                .filter(|&j| alive[j] && slot[j] == usize::MAX && j != best)
                .collect();
            batch.sort_by(|&a, &b| {
                cost(&f, &diag, a)
                    .total_cmp(&cost(&f, &diag, b))
                    .then(a.cmp(&b))
            });
            batch.truncate(COLUMN_BATCH - 1);
            batch.insert(0, best);
            let x = Mat::from_fn(n, batch.len(), |i, t| minv[(i, batch[t])]);
            let mut v = Mat::<f64>::zeros(n, batch.len());
            faer::linalg::matmul::matmul(
                v.as_mut(),
                Accum::Replace,
                minv.transpose(),
                x.as_ref(),
                1.0,
                par,
            );
            for (t, &j) in batch.iter().enumerate() {
                slot[j] = columns.len() / n;
                columns.extend((0..n).map(|i| v[(i, t)]));
            }
        }
        // Column `best` of the current inverse: V e_best minus the corrections so far.
        col.copy_from_slice(&columns[slot[best] * n..(slot[best] + 1) * n]);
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
    f.retain_sorted(&kept);
    let report = PruneReport {
        removed: removed.len(),
        error_sq: spent,
        kept_new: n > 0 && alive[n - 1],
    };
    let s = SparseExpansion::from_parts(
        f,
        None,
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
