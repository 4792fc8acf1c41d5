//! `SparseExpansion`: an expansion kept sparse by kernel orthogonal matching pursuit (KOMP),
//! with the inverse Gram matrix maintained incrementally.

use serde::{Deserialize, Serialize};

use crate::dense;
use crate::error::{Error, Result, check_positive};
use crate::expansion::Expansion;
use crate::gram::GramInverse;
use crate::kernel::{Gaussian, Kernel};
use crate::scan::{self, norm_sq};

/// Schur complements below this (relative to k(x, x) = 1) trigger a refresh after an append.
const SMALL_SCHUR: f64 = 1e-6;

/// Parameters of KOMP pruning.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KompParams {
    /// Added to the diagonal of the Gram matrix: projections are taken in the Gram matrix
    /// G = K + jitter I, which keeps G invertible when atoms (nearly) coincide. Default 1e-9,
    /// the authors' value.
    pub jitter: f64,
    /// Recompute the inverse Gram matrix from scratch after this many appends and removals per
    /// atom of the current model order (so the O(N^3) refresh costs O(N^2 / interval) per
    /// change, amortised). `None` never refreshes. Default `Some(64)`.
    pub refresh_interval: Option<usize>,
}

impl Default for KompParams {
    fn default() -> Self {
        KompParams {
            jitter: 1e-9,
            refresh_interval: Some(64),
        }
    }
}

impl KompParams {
    setters! {
        /// Sets the jitter.
        jitter: f64;
        /// Sets the refresh interval (`None`: never).
        refresh_interval: Option<usize>;
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        check_positive("jitter", self.jitter)?;
        if self.refresh_interval == Some(0) {
            return Err(Error::InvalidParameter {
                what: "refresh_interval",
                message: "must be at least 1 (or None)".into(),
            });
        }
        Ok(())
    }
}

/// How often a [`SparseExpansion`] recomputed its inverse Gram matrix from scratch (O(N^3)
/// each) on its own, since it was created or loaded: the refreshes that explain a slow
/// incremental step. Explicit [`SparseExpansion::refresh`] calls are not counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub struct Refreshes {
    /// After keeping an atom that lies almost in the span of the others (a Schur complement
    /// below 1e-6, where the rank-one update would lose digits).
    pub near_duplicate: u64,
    /// Because [`KompParams::refresh_interval`] changes had accumulated.
    pub interval: u64,
}

/// What one pruning pass did.
///
/// Which atoms went is in [`SparseExpansion::last_removed`] (their stable ids, in the order
/// they were removed), so that the report stays `Copy` and a pass never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PruneReport {
    /// Atoms removed (counting an appended atom that was dropped at once); equal to
    /// `last_removed().len()`.
    pub removed: usize,
    /// The squared distance between the function before and after pruning, measured in the
    /// jittered Gram norm in which the budget is spent: with the weights of both functions
    /// written over the atoms before pruning (a removed atom's weights are 0 after),
    /// error_sq = sum_m dw_m^T (K + jitter I) dw_m = ||f_before - f_after||^2 +
    /// jitter * sum_n ||dw_n||^2, where the first term is the plain RKHS norm of
    /// [`Expansion::norm_sq`]. At most the budget.
    pub error_sq: f64,
    /// Whether the most recently appended atom (the one with id
    /// [`SparseExpansion::next_atom_id`] - 1) is in the expansion after the call. For
    /// [`SparseExpansion::append_and_prune`] this is the atom just appended; for
    /// [`SparseExpansion::prune`] it is the newest atom (after
    /// [`SparseExpansion::from_expansion`], the last one), and `false` if it was already gone
    /// before the call or there are no atoms.
    pub kept_new: bool,
}

/// A vector-valued kernel expansion pruned by KOMP.
///
/// Holds an [`Expansion`] and the inverse V = G^{-1} of its jittered Gram matrix
/// G = K + jitter I. Removing atom j and re-projecting the others costs
/// ||w_j||^2 / V_jj in squared RKHS norm; [`SparseExpansion::prune`] removes the cheapest atom
/// while the accumulated cost stays within the budget eps, and the remaining weights are then
/// exactly the G-projection of the function before pruning.
///
/// Costs: [`SparseExpansion::append_and_prune`] is O(N^2 + N (d + M)) when it drops the atom it
/// was given (the common case once the model has converged: V is only read), and O(N^2) plus
/// O(N^2) per removed atom otherwise. V is recomputed from scratch (O(N^3)) only every
/// `refresh_interval * N` structural changes.
///
/// Atom ids: every atom carries a stable id (a `u64`), given in the order atoms arrive:
/// [`SparseExpansion::new`] starts at 0, [`SparseExpansion::from_expansion`] (and
/// deserialisation) numbers the given atoms 0..N in slot order, and each [`SparseExpansion::push`]
/// or `append_and_prune*` call consumes the next id, [`SparseExpansion::next_atom_id`], whether
/// or not the atom is kept. An atom keeps its id while removals move it between slots;
/// [`SparseExpansion::atom_id`] maps a slot to its id and [`SparseExpansion::last_removed`]
/// lists the ids a pruning call removed. Ids are not saved: a loaded expansion is numbered
/// afresh.
///
/// Norms: [`Expansion::norm_sq`] (reached through `Deref`) is the plain RKHS norm
/// sum_m w_m^T K w_m, without the jitter; the budget of a prune and
/// [`PruneReport::error_sq`] are measured in the jittered Gram norm
/// sum_m w_m^T (K + jitter I) w_m, which [`SparseExpansion::jittered_norm_sq`] gives for the
/// whole function.
///
/// Dereferences to the [`Expansion`] for evaluation.
#[derive(Debug, Clone)]
pub struct SparseExpansion<K = Gaussian> {
    f: Expansion<K>,
    inv: GramInverse,
    /// Whether `inv` is still to be computed ([`SparseExpansion::deferred`]).
    deferred: bool,
    params: KompParams,
    changes_since_refresh: usize,
    /// The automatic refreshes so far (not serialised: a loaded expansion starts at 0).
    refreshes: Refreshes,
    /// ids[n]: the stable id of the atom in slot n.
    ids: Vec<u64>,
    /// The id the next appended atom gets.
    next_id: u64,
    /// Ids removed by the last pruning call, in order.
    removed: Vec<u64>,
    u: Vec<f64>,
    sims: Vec<f64>,
    scratch: Vec<f64>,
}

impl<K> std::ops::Deref for SparseExpansion<K> {
    type Target = Expansion<K>;
    fn deref(&self) -> &Expansion<K> {
        &self.f
    }
}

impl<K: Kernel> SparseExpansion<K> {
    /// The zero function with `outputs` outputs.
    pub fn new(kernel: K, outputs: usize, params: KompParams) -> Result<Self> {
        params.validate()?;
        Ok(Self::wrap(Expansion::new(kernel, outputs)?, params))
    }

    /// Wraps an existing expansion, factorising its Gram matrix (O(N^3)).
    pub fn from_expansion(f: Expansion<K>, params: KompParams) -> Result<Self> {
        params.validate()?;
        let mut s = Self::wrap(f, params);
        s.refresh()?;
        Ok(s)
    }

    /// Wraps an existing expansion without factorising its Gram matrix: O(1). The inverse is
    /// computed (O(N^3), as in [`SparseExpansion::from_expansion`]) when something first needs
    /// it: an append, a prune, [`SparseExpansion::removal_costs_into`] or
    /// [`SparseExpansion::inverse_gram`], or [`SparseExpansion::refresh`]. For an expansion
    /// that is only evaluated, saved or composed, it is never computed.
    ///
    /// A Gram matrix that is not numerically positive definite is not an error here: when the
    /// inverse is needed and K + jitter I fails to factorise, the inverse of K + s I is used
    /// for the smallest s = jitter * 10^k that factorises (an atom that nearly repeats another
    /// is then nearly free to remove, as it should be). Call [`SparseExpansion::refresh`]
    /// first to get the error of [`SparseExpansion::from_expansion`] instead.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for invalid `params`.
    pub fn deferred(f: Expansion<K>, params: KompParams) -> Result<Self> {
        params.validate()?;
        let mut s = Self::wrap(f, params);
        s.deferred = !s.f.is_empty();
        Ok(s)
    }

    /// Whether the inverse Gram matrix is computed (false after [`SparseExpansion::deferred`]
    /// until it is first needed).
    pub fn has_inverse(&self) -> bool {
        !self.deferred
    }

    /// Computes the inverse if it was deferred, shifting the diagonal if need be (see
    /// [`SparseExpansion::deferred`]).
    fn ready(&mut self) {
        if self.deferred {
            self.inv = GramInverse::from_dense(self.shifted_inverse().as_ref());
            self.deferred = false;
            self.changes_since_refresh = 0;
        }
    }

    /// (K + s I)^{-1} for the smallest s = jitter * 10^k (k >= 0) whose Cholesky succeeds.
    fn shifted_inverse(&self) -> faer::Mat<f64> {
        let n = self.f.len();
        let k = self.f.gram();
        let mut shift = self.params.jitter;
        loop {
            if let Ok(l) = dense::cholesky(k.clone(), shift, faer::Par::Seq) {
                return dense::inverse(l.as_ref(), faer::Par::Seq);
            }
            // K is positive semi-definite with a unit diagonal: once the shift exceeds N the
            // matrix is strictly diagonally dominant and the factorisation cannot fail.
            if shift > n as f64 + 1.0 {
                return faer::Mat::from_fn(n, n, |i, j| {
                    if i == j {
                        1.0 / (k[(i, i)] + shift)
                    } else {
                        0.0
                    }
                });
            }
            shift *= 10.0;
        }
    }

    /// Assembles an expansion from its parts (for [`SparseExpansion::compress`]); `inv`
    /// `None` defers the inverse.
    pub(crate) fn from_parts(
        f: Expansion<K>,
        inv: Option<GramInverse>,
        params: KompParams,
        ids: Vec<u64>,
        next_id: u64,
        removed: Vec<u64>,
    ) -> Self {
        let deferred = inv.is_none() && !f.is_empty();
        SparseExpansion {
            f,
            inv: inv.unwrap_or_default(),
            deferred,
            params,
            changes_since_refresh: 0,
            refreshes: Refreshes::default(),
            ids,
            next_id,
            removed,
            u: Vec::new(),
            sims: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// `f` with an empty inverse and scratch (the inverse is valid only for an empty `f`).
    fn wrap(f: Expansion<K>, params: KompParams) -> Self {
        let n = f.len() as u64;
        SparseExpansion {
            f,
            inv: GramInverse::default(),
            deferred: false,
            params,
            changes_since_refresh: 0,
            refreshes: Refreshes::default(),
            ids: (0..n).collect(),
            next_id: n,
            removed: Vec::new(),
            u: Vec::new(),
            sims: Vec::new(),
            scratch: Vec::new(),
        }
    }

    /// The expansion.
    pub fn expansion(&self) -> &Expansion<K> {
        &self.f
    }

    /// Gives the expansion back.
    pub fn into_expansion(self) -> Expansion<K> {
        self.f
    }

    /// The pruning parameters.
    pub fn params(&self) -> &KompParams {
        &self.params
    }

    /// Mutable weights, N x M row-major. The inverse Gram matrix depends only on the atoms, so
    /// weights may be changed freely.
    pub fn weights_mut(&mut self) -> &mut [f64] {
        self.f.weights_mut()
    }

    /// Multiplies every weight by `factor`.
    pub fn scale_weights(&mut self, factor: f64) {
        self.f.scale_weights(factor);
    }

    /// The stable id of the atom in slot `n` (see the type's docs on atom ids).
    #[track_caller]
    pub fn atom_id(&self, n: usize) -> u64 {
        self.ids[n]
    }

    /// The stable ids of all atoms, in slot order: `atom_ids()[n]` belongs to `atom(n)`.
    pub fn atom_ids(&self) -> &[u64] {
        &self.ids
    }

    /// The id the next appended atom will get.
    pub fn next_atom_id(&self) -> u64 {
        self.next_id
    }

    /// The ids of the atoms removed by the most recent call to [`SparseExpansion::prune`],
    /// [`SparseExpansion::append_and_prune`] or
    /// [`SparseExpansion::append_and_prune_with_similarities`], in the order they were removed
    /// (an appended atom dropped at once comes first). Empty before the first such call.
    ///
    /// To keep a caller-side list in step with the dictionary, remove these ids from it; the
    /// slot each remaining atom now occupies is its position in [`SparseExpansion::atom_ids`].
    pub fn last_removed(&self) -> &[u64] {
        &self.removed
    }

    /// The cost of removing atom `j` alone, in squared jittered Gram norm: ||w_j||^2 / V_jj.
    #[inline]
    fn removal_cost(&self, j: usize) -> f64 {
        norm_sq(self.f.weight(j)) / self.inv.diag(j)
    }

    /// Writes into `out` (length N) the KOMP cost of removing each atom on its own and
    /// re-projecting the others onto the rest: `out[j] = ||w_j||^2 / V_jj` with
    /// V = (K + jitter I)^{-1}, the squared jittered Gram norm (see [`PruneReport::error_sq`])
    /// by which f would move. [`SparseExpansion::prune`] removes the cheapest first. O(N M)
    /// time, no allocation, and only the diagonal of V is read.
    #[track_caller]
    pub fn removal_costs_into(&self, out: &mut [f64]) {
        assert_eq!(
            out.len(),
            self.f.len(),
            "removal cost output has the wrong length"
        );
        if self.deferred {
            let v = self.shifted_inverse();
            for (j, o) in out.iter_mut().enumerate() {
                *o = norm_sq(self.f.weight(j)) / v[(j, j)];
            }
            return;
        }
        for (j, o) in out.iter_mut().enumerate() {
            *o = self.removal_cost(j);
        }
    }

    /// [`SparseExpansion::removal_costs_into`] into a new vector.
    pub fn removal_costs(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.f.len()];
        self.removal_costs_into(&mut out);
        out
    }

    /// The squared norm of f in the jittered Gram norm in which pruning budgets are measured:
    /// sum_m w_m^T (K + jitter I) w_m = [`Expansion::norm_sq`] + jitter * sum_n ||w_n||^2.
    /// Pruning every atom costs exactly this. O(N^2 (d + M)).
    pub fn jittered_norm_sq(&self) -> f64 {
        self.f.norm_sq() + self.params.jitter * norm_sq(self.f.weights())
    }

    /// The maintained inverse V = (K + jitter I)^{-1} as a dense N x N matrix, for
    /// diagnostics (O(N^2) memory; the removal costs need only
    /// [`SparseExpansion::removal_costs_into`]).
    ///
    /// Returns a [`faer::Mat`] deliberately: it is a dense matrix meant to be compared with,
    /// or fed to, dense linear algebra such as [`SparseExpansion::fresh_inverse_gram`], and
    /// faer is the crate's matrix type (re-exported as [`crate::faer`]).
    pub fn inverse_gram(&self) -> faer::Mat<f64> {
        if self.deferred {
            return self.shifted_inverse();
        }
        self.inv.to_dense()
    }

    /// A fresh inverse of G = K + jitter I computed from the atoms by Cholesky (O(N^3)).
    /// A [`faer::Mat`] for the same reason as [`SparseExpansion::inverse_gram`].
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] when G is not numerically positive definite.
    pub fn fresh_inverse_gram(&self) -> Result<faer::Mat<f64>> {
        let n = self.f.len();
        let l = dense::cholesky(self.f.gram(), self.params.jitter, faer::Par::Seq).map_err(
            |pivot| Error::NotPositiveDefinite {
                atoms: n,
                pivot,
                jitter: self.params.jitter,
            },
        )?;
        Ok(dense::inverse(l.as_ref(), faer::Par::Seq))
    }

    /// Recomputes the inverse Gram matrix from scratch.
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] when the jittered Gram matrix is not numerically positive
    /// definite; the inverse is then left as it was.
    pub fn refresh(&mut self) -> Result<()> {
        let v = self.fresh_inverse_gram()?;
        self.inv = GramInverse::from_dense(v.as_ref());
        self.deferred = false;
        self.changes_since_refresh = 0;
        Ok(())
    }

    /// The refreshes of the inverse Gram matrix this expansion made on its own since it was
    /// created or loaded ([`Refreshes`]).
    pub fn refreshes(&self) -> Refreshes {
        self.refreshes
    }

    fn note_change(&mut self) {
        self.changes_since_refresh += 1;
        if let Some(every) = self.params.refresh_interval {
            let n = self.f.len().max(16);
            if self.changes_since_refresh >= every.saturating_mul(n) {
                // A failed refresh keeps the incrementally updated inverse, which is still
                // usable; the next interval tries again.
                if self.refresh().is_ok() {
                    self.refreshes.interval += 1;
                } else {
                    self.changes_since_refresh = 0;
                }
            }
        }
    }

    fn ensure_scratch(&mut self, n: usize) {
        if self.u.len() < n {
            self.u.resize(n, 0.0);
            self.scratch.resize(n, 0.0);
        }
    }

    /// Appends atom `x` with weights `w` without pruning; it gets the id
    /// [`SparseExpansion::next_atom_id`]. O(N^2).
    #[track_caller]
    pub fn push(&mut self, x: &[f64], w: &[f64]) {
        self.ready();
        let n = self.f.len();
        let mut sims = std::mem::take(&mut self.sims);
        sims.resize(n, 0.0);
        self.f.similarities_into(x, &mut sims);
        self.push_with_similarities(x, &sims, w);
        self.sims = sims;
    }

    fn push_with_similarities(&mut self, x: &[f64], sims: &[f64], w: &[f64]) {
        let n = self.f.len();
        self.ensure_scratch(n + 1);
        let u = &mut self.u[..n];
        self.inv.mul_vec(sims, u);
        let s = self.schur(x, sims);
        self.inv.append(&self.u[..n], s);
        self.f.push(x, w);
        self.ids.push(self.next_id);
        self.next_id += 1;
        self.after_append(s);
    }

    /// Bookkeeping after an atom was kept. An atom with a tiny Schur complement lies almost in
    /// the span of the others: the rank-one update of V then loses about log10(1/s) digits, and
    /// repeated such updates compound. Refreshing right away keeps the error at the level of a
    /// fresh factorisation instead (O(N^3), but only when near-duplicate atoms are kept, which
    /// a positive budget rarely allows: their removal is nearly free).
    fn after_append(&mut self, s: f64) {
        if s < SMALL_SCHUR && self.refresh().is_ok() {
            self.refreshes.near_duplicate += 1;
            return;
        }
        self.note_change();
    }

    /// s = k(x, x) + jitter - k^T V k, floored at the jitter (its exact lower bound).
    fn schur(&self, x: &[f64], sims: &[f64]) -> f64 {
        let n = sims.len();
        let q: f64 = sims.iter().zip(&self.u[..n]).map(|(a, b)| a * b).sum();
        let s = self.f.kernel().self_similarity(x) + self.params.jitter - q;
        s.max(self.params.jitter)
    }

    /// Appends atom `x` with weights `w`, then prunes with budget `eps`. The atom gets the id
    /// [`SparseExpansion::next_atom_id`] (read it before the call), kept or not; the ids removed
    /// are in [`SparseExpansion::last_removed`].
    #[track_caller]
    pub fn append_and_prune(&mut self, x: &[f64], w: &[f64], eps: f64) -> PruneReport {
        let n = self.f.len();
        let mut sims = std::mem::take(&mut self.sims);
        sims.resize(n, 0.0);
        self.f.similarities_into(x, &mut sims);
        let report = self.append_and_prune_with_similarities(x, &sims, w, eps);
        self.sims = sims;
        report
    }

    /// [`SparseExpansion::append_and_prune`] with `sims[n] = k(d_n, x)` already computed (for
    /// example by the evaluation of f at x that produced `w`), saving O(N d).
    #[track_caller]
    pub fn append_and_prune_with_similarities(
        &mut self,
        x: &[f64],
        sims: &[f64],
        w: &[f64],
        eps: f64,
    ) -> PruneReport {
        let n = self.f.len();
        let m = self.f.outputs();
        assert_eq!(x.len(), self.f.dim(), "atom has the wrong dimension");
        assert_eq!(w.len(), m, "weights have the wrong length");
        assert_eq!(sims.len(), n, "similarities have the wrong length");
        self.ready();
        self.removed.clear();
        let new_id = self.next_id;
        self.next_id += 1;
        self.ensure_scratch(n + 1);
        self.inv.mul_vec(sims, &mut self.u[..n]);
        let s = self.schur(x, sims);
        let c_new = norm_sq(w) * s;
        // The cheapest old atom, with its diagonal of V as it would be after the append.
        let best_old =
            scan::cheapest_after_append(self.f.weights(), m, self.inv.diagonal(), &self.u[..n], s);
        if c_new <= eps && c_new < best_old {
            // Drop the new atom at once: project it onto the old ones, w_i += u_i w. V is
            // unchanged, so this path only read it.
            scan::add_projection(self.f.weights_mut(), m, &self.u[..n], w);
            self.removed.push(new_id);
            let mut report = self.prune_from(c_new, eps, None);
            report.removed += 1;
            return report;
        }
        if let Some(report) = self.append_replacing(x, w, s, eps, new_id) {
            return report;
        }
        self.inv.append(&self.u[..n], s);
        self.f.push(x, w);
        self.ids.push(new_id);
        self.after_append(s);
        self.prune_from(0.0, eps, Some(n))
    }

    /// The kept-atom step whose prune starts by removing an old atom: the append and that
    /// first removal in one pass over V ([`GramInverse::append_swap_remove`]), then the rest of
    /// the prune. Returns `None`, having changed nothing, unless the step is one that
    /// append-then-prune would take the same way with the same bits: the append triggers no
    /// refresh, and the cheapest atom after it is an old one, within the budget.
    ///
    /// Needs `self.u[..N] = V k` and the Schur complement `s` of the new atom `x`.
    fn append_replacing(
        &mut self,
        x: &[f64],
        w: &[f64],
        s: f64,
        eps: f64,
        new_id: u64,
    ) -> Option<PruneReport> {
        #[cfg(test)]
        if !FUSED.with(std::cell::Cell::get) {
            return None;
        }
        let n = self.f.len();
        let m = self.f.outputs();
        // `after_append` would refresh (a tiny Schur complement, or the refresh interval
        // reached by this change): take the plain path.
        let refresh_due = self.params.refresh_interval.is_some_and(|every| {
            self.changes_since_refresh + 1 >= every.saturating_mul((n + 1).max(16))
        });
        if n == 0 || s < SMALL_SCHUR || refresh_due {
            return None;
        }
        // The first iteration of `prune_from` after the append: the removal costs with the
        // appended diagonal, the same bits and the same argmin (first of the smallest).
        self.scratch.resize(self.scratch.len().max(n + 1), 0.0);
        let diag = &mut self.scratch[..n];
        self.inv.appended_diag_into(&self.u[..n], s, diag);
        let (best, best_c) = scan::cheapest(self.f.weights(), m, diag);
        let c_new = norm_sq(w) / (1.0 / s);
        if c_new < best_c {
            return None;
        }
        let error_sq = 0.0 + best_c;
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(error_sq <= eps) {
            return None;
        }
        // Column `best` of the appended V (the new atom's entry last) into scratch.
        let p = self
            .inv
            .append_swap_remove(&self.u[..n], s, best, &mut self.scratch[..=n]);
        #[cfg(test)]
        FUSED_STEPS.with(|c| c.set(c.get() + 1));
        self.f.push(x, w);
        self.ids.push(new_id);
        // `after_append`'s change, which refreshes nothing (checked above).
        self.changes_since_refresh += 1;
        reproject(self.f.weights_mut(), m, best, &self.scratch[..=n], p);
        self.f.swap_remove(best);
        self.removed.push(self.ids.swap_remove(best));
        self.note_change();
        // The new atom was last, so it now sits in slot `best`.
        let mut report = self.prune_from(error_sq, eps, Some(best));
        report.removed += 1;
        Some(report)
    }

    /// Prunes with budget `eps`: removes the cheapest atom while the accumulated squared error
    /// stays <= eps. The ids removed are in [`SparseExpansion::last_removed`];
    /// [`PruneReport::kept_new`] says whether the newest atom survived.
    pub fn prune(&mut self, eps: f64) -> PruneReport {
        self.ready();
        self.removed.clear();
        // The newest atom, if it is still there: the one with the last id given.
        let newest = self.next_id.checked_sub(1);
        let tracked = newest.and_then(|id| self.ids.iter().position(|&i| i == id));
        self.prune_from(0.0, eps, tracked)
    }

    /// The greedy loop, starting with `spent` of the budget used. `tracked` follows one atom's
    /// index through the swap-removals; the report says whether it survived.
    fn prune_from(&mut self, spent: f64, eps: f64, mut tracked: Option<usize>) -> PruneReport {
        let mut report = PruneReport {
            removed: 0,
            error_sq: spent,
            kept_new: false,
        };
        let m = self.f.outputs();
        loop {
            let n = self.f.len();
            if n == 0 {
                break;
            }
            let (best, best_c) = scan::cheapest(self.f.weights(), m, self.inv.diagonal());
            // Negated so that a NaN budget or cost stops pruning.
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            if !(report.error_sq + best_c <= eps) {
                break;
            }
            report.error_sq += best_c;
            report.removed += 1;
            // Re-project: w_i -= (V_ij / V_jj) w_j.
            self.ensure_scratch(n);
            let col = &mut self.u[..n];
            self.inv.column(best, col);
            let p = col[best];
            reproject(self.f.weights_mut(), m, best, col, p);
            self.inv.swap_remove_with_column(best, col);
            self.f.swap_remove(best);
            self.removed.push(self.ids.swap_remove(best));
            tracked = match tracked {
                Some(t) if t == best => None,
                Some(t) if t == n - 1 => Some(best),
                t => t,
            };
            self.note_change();
        }
        report.kept_new = tracked.is_some();
        report
    }
}

/// Re-projects the weights onto the atoms other than `best` before it is removed:
/// w_i -= (col_i / p) w_best for i != best, where col is column `best` of V and p its pivot.
fn reproject(weights: &mut [f64], m: usize, best: usize, col: &[f64], p: f64) {
    let wj: [f64; 16];
    let wj_heap: Vec<f64>;
    let wj_ref: &[f64] = if m <= 16 {
        let mut a = [0.0; 16];
        a[..m].copy_from_slice(&weights[best * m..(best + 1) * m]);
        wj = a;
        &wj[..m]
    } else {
        wj_heap = weights[best * m..(best + 1) * m].to_vec();
        &wj_heap
    };
    for (i, wi) in weights.chunks_exact_mut(m).enumerate() {
        if i == best {
            continue;
        }
        let c = col[i] / p;
        for (a, &b) in wi.iter_mut().zip(wj_ref) {
            *a -= c * b;
        }
    }
}

#[cfg(test)]
thread_local! {
    /// Whether `append_replacing` may fuse (test builds only: off, every kept atom takes
    /// append-then-prune, the reference the fused path must match bit for bit).
    static FUSED: std::cell::Cell<bool> = const { std::cell::Cell::new(true) };
    /// Steps that took the fused path on this thread (test builds only).
    static FUSED_STEPS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

/// Runs `f` with the fused append-and-remove path of `append_and_prune` switched off on this
/// thread (test builds only).
#[cfg(test)]
pub(crate) fn without_fusion<R>(f: impl FnOnce() -> R) -> R {
    struct Reset(bool);
    impl Drop for Reset {
        fn drop(&mut self) {
            FUSED.with(|c| c.set(self.0));
        }
    }
    let _reset = Reset(FUSED.with(|c| c.replace(false)));
    f()
}

#[derive(Deserialize)]
#[serde(bound(deserialize = "K: Deserialize<'de> + Kernel"))]
struct SparseRepr<K> {
    expansion: Expansion<K>,
    params: KompParams,
}

#[derive(Serialize)]
#[serde(bound(serialize = "K: Serialize + Clone"))]
struct SparseReprRef<'a, K> {
    expansion: &'a Expansion<K>,
    params: KompParams,
}

impl<K: Kernel + Serialize> Serialize for SparseExpansion<K> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        SparseReprRef {
            expansion: &self.f,
            params: self.params,
        }
        .serialize(s)
    }
}

impl<'de, K: Kernel + Deserialize<'de>> Deserialize<'de> for SparseExpansion<K> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let r = SparseRepr::<K>::deserialize(d)?;
        SparseExpansion::from_expansion(r.expansion, r.params).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Online sparse regression (the benches' POLK stream): everything a step leaves behind,
    /// as bits.
    fn stream(eps: f64, refresh: Option<usize>, sigma: f64, steps: usize) -> Vec<u64> {
        let mut out = Vec::new();
        let f = crate::testing::online_stream(sigma, refresh, eps, 11, steps, |f, rep| {
            out.extend([
                rep.removed as u64,
                rep.error_sq.to_bits(),
                u64::from(rep.kept_new),
            ]);
            out.extend_from_slice(f.last_removed());
        });
        let v = f.inverse_gram();
        out.extend(f.atoms().iter().chain(f.weights()).map(|v| v.to_bits()));
        out.extend(f.atom_ids());
        for i in 0..v.nrows() {
            out.extend((0..v.ncols()).map(|j| v[(i, j)].to_bits()));
            assert_eq!(
                f.inv.diag(i).to_bits(),
                v[(i, i)].to_bits(),
                "diagonal copy"
            );
        }
        out
    }

    #[test]
    fn fused_append_and_remove_gives_the_bits_of_append_then_prune() {
        for (eps, refresh, sigma) in [
            (2.5e-2, None, 0.75),
            (1e-3, Some(4), 0.75),
            (1e-4, Some(64), 0.75),
            (3e-3, Some(1), 0.5),
        ] {
            FUSED_STEPS.with(|c| c.set(0));
            let fused = stream(eps, refresh, sigma, 800);
            let taken = FUSED_STEPS.with(std::cell::Cell::get);
            let reference = without_fusion(|| stream(eps, refresh, sigma, 800));
            println!("eps {eps} refresh {refresh:?} sigma {sigma}: {taken} fused steps");
            assert!(taken > 0, "eps {eps}: the fused path never ran");
            assert_eq!(FUSED_STEPS.with(std::cell::Cell::get), taken);
            assert!(
                fused == reference,
                "eps {eps} refresh {refresh:?}: bits differ"
            );
        }
    }
}
