//! `Expansion`: a dictionary of atoms carrying a vector-valued kernel expansion
//! f(x) = sum_n w_n k(d_n, x) in R^M.

use faer::{MatMut, MatRef};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::kernel::{AtomColumns, Gaussian, Kernel, gaussian_block, gaussian_tail};
use crate::simd::multiversion;

/// The largest number of outputs M an expansion may have (a guard against hostile files).
pub const MAX_OUTPUTS: usize = 1 << 16;

/// A vector-valued function in the RKHS of a kernel, held as a kernel expansion over a
/// dictionary of N atoms d_n in R^d with weights w_n in R^M:
///
/// f(x) = sum_n w_n k(d_n, x).
///
/// The atoms are stored twice, row by row (for [`Expansion::atom`]) and column by column (so
/// evaluation runs over contiguous memory and vectorises). Removing an atom moves the last atom
/// into its place, so indices are stable only until the next removal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(
    try_from = "ExpansionRepr<K>",
    into = "ExpansionRepr<K>",
    bound(
        serialize = "K: Serialize + Clone",
        deserialize = "K: Deserialize<'de> + Kernel"
    )
)]
pub struct Expansion<K = Gaussian> {
    kernel: K,
    outputs: usize,
    /// N x d, row-major.
    points: Vec<f64>,
    /// d columns of N coordinates.
    columns: Vec<Vec<f64>>,
    /// N x M, row-major.
    weights: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct ExpansionRepr<K> {
    kernel: K,
    outputs: u64,
    points: Vec<f64>,
    weights: Vec<f64>,
}

impl<K: Kernel> TryFrom<ExpansionRepr<K>> for Expansion<K> {
    type Error = Error;
    fn try_from(r: ExpansionRepr<K>) -> Result<Self> {
        let outputs = usize::try_from(r.outputs).map_err(|_| Error::InvalidParameter {
            what: "outputs",
            message: format!("{} does not fit in memory", r.outputs),
        })?;
        let mut e = Expansion::new(r.kernel, outputs)?;
        let d = e.dim();
        if !r.points.len().is_multiple_of(d) {
            return Err(Error::DimensionMismatch {
                what: "atom coordinates (a multiple of the dimension)",
                expected: r.points.len() / d * d,
                got: r.points.len(),
            });
        }
        let n = r.points.len() / d;
        if r.weights.len() != n * outputs {
            return Err(Error::DimensionMismatch {
                what: "weights (atoms x outputs)",
                expected: n * outputs,
                got: r.weights.len(),
            });
        }
        e.reserve(n);
        for i in 0..n {
            e.try_push(
                &r.points[i * d..(i + 1) * d],
                &r.weights[i * outputs..(i + 1) * outputs],
            )?;
        }
        Ok(e)
    }
}

impl<K: Clone> From<Expansion<K>> for ExpansionRepr<K> {
    fn from(e: Expansion<K>) -> Self {
        ExpansionRepr {
            kernel: e.kernel,
            outputs: e.outputs as u64,
            points: e.points,
            weights: e.weights,
        }
    }
}

impl<K: Kernel> Expansion<K> {
    /// The zero function with M = `outputs` outputs.
    pub fn new(kernel: K, outputs: usize) -> Result<Self> {
        if outputs == 0 || outputs > MAX_OUTPUTS {
            return Err(Error::InvalidParameter {
                what: "outputs",
                message: format!("must be between 1 and {MAX_OUTPUTS}, got {outputs}"),
            });
        }
        if kernel.dim() == 0 {
            return Err(Error::ZeroDimension);
        }
        let columns = vec![Vec::new(); kernel.dim()];
        Ok(Expansion {
            kernel,
            outputs,
            points: Vec::new(),
            columns,
            weights: Vec::new(),
        })
    }

    /// The kernel.
    pub fn kernel(&self) -> &K {
        &self.kernel
    }

    /// The input dimension d.
    pub fn dim(&self) -> usize {
        self.columns.len()
    }

    /// The number of outputs M.
    pub fn outputs(&self) -> usize {
        self.outputs
    }

    /// The number of atoms N (the model order).
    pub fn len(&self) -> usize {
        self.weights.len() / self.outputs
    }

    /// Whether there are no atoms (f = 0).
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Reserves room for `additional` more atoms.
    pub fn reserve(&mut self, additional: usize) {
        self.points.reserve(additional * self.dim());
        self.weights.reserve(additional * self.outputs);
        for c in &mut self.columns {
            c.reserve(additional);
        }
    }

    /// Atom n, a point in R^d.
    #[track_caller]
    pub fn atom(&self, n: usize) -> &[f64] {
        let d = self.dim();
        &self.points[n * d..(n + 1) * d]
    }

    /// The weights w_n in R^M of atom n.
    #[track_caller]
    pub fn weight(&self, n: usize) -> &[f64] {
        &self.weights[n * self.outputs..(n + 1) * self.outputs]
    }

    /// Mutable weights of atom n.
    #[track_caller]
    pub fn weight_mut(&mut self, n: usize) -> &mut [f64] {
        &mut self.weights[n * self.outputs..(n + 1) * self.outputs]
    }

    /// All weights, N x M row-major.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// All weights, mutable, N x M row-major.
    pub fn weights_mut(&mut self) -> &mut [f64] {
        &mut self.weights
    }

    /// All atoms, N x d row-major.
    pub fn atoms(&self) -> &[f64] {
        &self.points
    }

    /// The atoms column by column (structure of arrays), as the kernel reads them.
    pub fn atom_columns(&self) -> AtomColumns<'_> {
        AtomColumns::new(&self.columns, 0, self.len())
    }

    /// Iterates over (atom, weights) pairs.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = (&[f64], &[f64])> + '_ {
        self.points
            .chunks_exact(self.dim())
            .zip(self.weights.chunks_exact(self.outputs))
    }

    /// Appends atom `x` with weights `w`, checking sizes and finiteness.
    pub fn try_push(&mut self, x: &[f64], w: &[f64]) -> Result<()> {
        check_len("atom", self.dim(), x.len())?;
        check_len("weights", self.outputs, w.len())?;
        check_finite("atom coordinate", x)?;
        check_finite("weight", w)?;
        self.push(x, w);
        Ok(())
    }

    /// Appends atom `x` with weights `w`. Panics on a size mismatch (a caller's bug).
    #[track_caller]
    pub fn push(&mut self, x: &[f64], w: &[f64]) {
        assert_eq!(x.len(), self.dim(), "atom has the wrong dimension");
        assert_eq!(w.len(), self.outputs, "weights have the wrong length");
        self.points.extend_from_slice(x);
        for (c, &v) in self.columns.iter_mut().zip(x) {
            c.push(v);
        }
        self.weights.extend_from_slice(w);
    }

    /// Removes atom n, moving the last atom into its place.
    #[track_caller]
    pub fn swap_remove(&mut self, n: usize) {
        let len = self.len();
        assert!(n < len, "atom {n} out of range (len {len})");
        let last = len - 1;
        let (d, m) = (self.dim(), self.outputs);
        if n != last {
            self.points.copy_within(last * d..(last + 1) * d, n * d);
            self.weights.copy_within(last * m..(last + 1) * m, n * m);
        }
        self.points.truncate(last * d);
        self.weights.truncate(last * m);
        for c in &mut self.columns {
            c.swap_remove(n);
        }
    }

    /// Keeps the atoms whose index is in `kept` (ascending), in their order.
    pub(crate) fn retain_sorted(&mut self, kept: &[usize]) {
        let (d, m) = (self.dim(), self.outputs);
        for (to, &from) in kept.iter().enumerate() {
            debug_assert!(from >= to);
            if from != to {
                self.points.copy_within(from * d..(from + 1) * d, to * d);
                self.weights.copy_within(from * m..(from + 1) * m, to * m);
                for c in &mut self.columns {
                    c[to] = c[from];
                }
            }
        }
        let k = kept.len();
        self.points.truncate(k * d);
        self.weights.truncate(k * m);
        for c in &mut self.columns {
            c.truncate(k);
        }
    }

    /// Removes every atom.
    pub fn clear(&mut self) {
        self.points.clear();
        self.weights.clear();
        for c in &mut self.columns {
            c.clear();
        }
    }

    /// Multiplies every weight by `factor` (the (1 - lambda) shrink of functional SGD).
    pub fn scale_weights(&mut self, factor: f64) {
        for w in &mut self.weights {
            *w *= factor;
        }
    }

    /// Writes k(d_n, x) for every atom into `out` (length N), without allocating.
    #[track_caller]
    pub fn similarities_into(&self, x: &[f64], out: &mut [f64]) {
        assert_eq!(
            out.len(),
            self.len(),
            "similarity output has the wrong length"
        );
        self.kernel.similarities_into(x, self.atom_columns(), out);
    }

    /// f(x) from precomputed similarities `sims[n] = k(d_n, x)`: out = sum_n sims\[n\] w_n.
    #[track_caller]
    pub fn eval_from_similarities(&self, sims: &[f64], out: &mut [f64]) {
        assert_eq!(sims.len(), self.len(), "similarities have the wrong length");
        assert_eq!(out.len(), self.outputs, "output has the wrong length");
        weighted_sum(sims, &self.weights, out);
    }

    /// Calls `f(start, sims)` for consecutive chunks of atoms, `sims[i] = k(d_{start+i}, x)`,
    /// with the similarities in a stack buffer (no allocation). The chunk length (128) is a
    /// multiple of 4, which the lane-split weighted sums rely on.
    #[inline]
    fn for_each_similarity_chunk(&self, x: &[f64], mut f: impl FnMut(usize, &[f64])) {
        const CHUNK: usize = 128;
        let mut sims = [0.0; CHUNK];
        let n = self.len();
        let mut start = 0;
        while start < n {
            let end = (start + CHUNK).min(n);
            let s = &mut sims[..end - start];
            self.kernel
                .similarities_into(x, self.atom_columns().slice(start, end), s);
            f(start, s);
            start = end;
        }
    }

    /// Writes f(x) into `out` (length M) without allocating.
    #[track_caller]
    pub fn eval_into(&self, x: &[f64], out: &mut [f64]) {
        assert_eq!(out.len(), self.outputs, "output has the wrong length");
        assert_eq!(x.len(), self.dim(), "query has the wrong dimension");
        let m = self.outputs;
        if m <= LANES_MAX_M
            && let Some(gaussian) = self.kernel.as_gaussian(crate::kernel::sealed::Token)
        {
            // One pass: each block of kernel values goes into the sums while it is in
            // registers, so the sums' dependent chain overlaps the next block's exps.
            let mut p = Partial::new(m);
            gaussian_eval_lanes(
                x,
                self.atom_columns(),
                gaussian.precisions(),
                &self.weights,
                m,
                &mut p.lanes,
            );
            p.count = self.len();
            p.finish(out);
            return;
        }
        // Other kernels, or more outputs: chunks of similarities stay in L1 between the kernel
        // and the weighted sum; the chunk length is a multiple of 4, so the sum has the same
        // bits as `eval_from_similarities` on all similarities at once.
        let mut partial = (m <= LANES_MAX_M).then(|| Partial::new(m));
        if partial.is_none() {
            out.fill(0.0);
        }
        self.for_each_similarity_chunk(x, |start, s| {
            let w = &self.weights[start * m..(start + s.len()) * m];
            match &mut partial {
                Some(p) => p.add(s, w),
                None => accumulate(s, w, out),
            }
        });
        if let Some(p) = &partial {
            p.finish(out);
        }
    }

    /// f(x) as a new vector.
    #[track_caller]
    pub fn eval(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.outputs];
        self.eval_into(x, &mut out);
        out
    }

    /// Evaluates f at every row of `queries` (Q x d) into `out` (Q x M).
    ///
    /// Takes faer views deliberately: a batch is a dense matrix of queries, and views let the
    /// caller pass any layout (a sub-matrix, a transposed or strided buffer) without copying.
    /// Each row gives the same bits as [`Expansion::eval_into`].
    #[track_caller]
    pub fn eval_batch_into(&self, queries: MatRef<'_, f64>, mut out: MatMut<'_, f64>) {
        assert_eq!(
            queries.ncols(),
            self.dim(),
            "queries have the wrong dimension"
        );
        assert_eq!(
            out.nrows(),
            queries.nrows(),
            "output has the wrong number of rows"
        );
        assert_eq!(
            out.ncols(),
            self.outputs,
            "output has the wrong number of columns"
        );
        // One query at a time through `eval_into`: the same bits as single-point evaluation.
        let mut x = vec![0.0; self.dim()];
        let mut f = vec![0.0; self.outputs];
        for q in 0..queries.nrows() {
            for (i, xi) in x.iter_mut().enumerate() {
                *xi = queries[(q, i)];
            }
            self.eval_into(&x, &mut f);
            for (j, &v) in f.iter().enumerate() {
                out[(q, j)] = v;
            }
        }
    }

    /// Evaluates f at every row of `queries` (Q x d), returning a Q x M matrix.
    #[track_caller]
    pub fn eval_batch(&self, queries: MatRef<'_, f64>) -> faer::Mat<f64> {
        let mut out = faer::Mat::zeros(queries.nrows(), self.outputs);
        self.eval_batch_into(queries, out.as_mut());
        out
    }

    /// Writes the Jacobian of f at `x` into `out` (M x d, row-major: `out[m * d + i]` is
    /// d f_m / d x_i), without allocating.
    #[track_caller]
    pub fn gradient_into(&self, x: &[f64], out: &mut [f64]) {
        let (d, m) = (self.dim(), self.outputs);
        assert_eq!(out.len(), d * m, "gradient output must have M * d entries");
        assert_eq!(x.len(), d, "query has the wrong dimension");
        out.fill(0.0);
        const MAX_D: usize = 64;
        let mut g_heap;
        let mut g_stack = [0.0; MAX_D];
        let g: &mut [f64] = if d <= MAX_D {
            &mut g_stack[..d]
        } else {
            g_heap = vec![0.0; d];
            &mut g_heap
        };
        for (atom, w) in self.iter() {
            self.kernel.gradient_into(x, atom, g);
            for (j, &wj) in w.iter().enumerate() {
                let row = &mut out[j * d..(j + 1) * d];
                for (o, &gi) in row.iter_mut().zip(g.iter()) {
                    *o += wj * gi;
                }
            }
        }
    }

    /// The density sum_n k(d_n, x): how many atoms are near x, in kernel units.
    #[track_caller]
    pub fn density(&self, x: &[f64]) -> f64 {
        assert_eq!(x.len(), self.dim(), "query has the wrong dimension");
        let mut total = 0.0;
        self.for_each_similarity_chunk(x, |_, s| total += s.iter().sum::<f64>());
        total
    }

    /// max_n k(d_n, x): how close the nearest atom is, in kernel terms (0 for no atoms).
    /// Allocation-free, O(N d).
    pub fn max_similarity(&self, x: &[f64]) -> f64 {
        assert_eq!(x.len(), self.dim(), "query has the wrong dimension");
        let mut best = 0.0f64;
        self.for_each_similarity_chunk(x, |_, s| {
            best = s.iter().copied().fold(best, f64::max);
        });
        best
    }

    /// The Gram matrix K_ij = k(d_i, d_j) (N x N), exactly symmetric. O(N^2 d) time and
    /// O(N^2) memory.
    ///
    /// Returns a [`faer::Mat`] deliberately: the Gram matrix is dense and is meant for dense
    /// linear algebra (a Cholesky factorisation, a solve), which faer provides.
    pub fn gram(&self) -> faer::Mat<f64> {
        let n = self.len();
        let mut k = faer::Mat::zeros(n, n);
        // Column j holds k(d_i, d_j) for every i: one contiguous write per atom (the matrix
        // is column-major).
        for j in 0..n {
            let col = k.col_mut(j).try_as_col_major_mut();
            if let Some(col) = col {
                self.similarities_into(self.atom(j), col.as_slice_mut());
            } else {
                let mut sims = vec![0.0; n];
                self.similarities_into(self.atom(j), &mut sims);
                for (i, &s) in sims.iter().enumerate() {
                    k[(i, j)] = s;
                }
            }
        }
        // Exact symmetry, whatever the rounding of the two evaluation orders: the upper
        // triangle takes the lower one's values, in tiles that stay in cache.
        const TILE: usize = 64;
        for jb in (0..n).step_by(TILE) {
            for ib in (jb..n).step_by(TILE) {
                for j in jb..(jb + TILE).min(n) {
                    for i in ib.max(j + 1)..(ib + TILE).min(n) {
                        let v = k[(i, j)];
                        k[(j, i)] = v;
                    }
                }
            }
        }
        k
    }

    /// The squared Hilbert norm ||f||^2 = sum_m w_m^T K w_m, summed over outputs. O(N^2 (d + M)).
    pub fn norm_sq(&self) -> f64 {
        let n = self.len();
        let m = self.outputs;
        let mut sims = vec![0.0; n];
        let mut f = vec![0.0; m];
        let mut total = 0.0;
        for i in 0..n {
            self.similarities_into(self.atom(i), &mut sims);
            weighted_sum(&sims, &self.weights, &mut f);
            total += f
                .iter()
                .zip(self.weight(i))
                .map(|(a, b)| a * b)
                .sum::<f64>();
        }
        total.max(0.0)
    }
}

/// The largest M whose partial sums live on the stack in [`Partial`]; wider outputs use the
/// plain sequential sum.
const LANES_MAX_M: usize = 8;

/// Partial sums of sum_n sims[n] w_n: atom n goes to lane n mod 4, and the four lanes are
/// reduced as (l0 + l1) + (l2 + l3) at the end. Four independent chains per output instead
/// of one, and the same bits however the atoms are split into chunks (as long as every chunk
/// but the last has a multiple of 4 atoms), so chunked evaluation and
/// [`Expansion::eval_from_similarities`] agree exactly.
struct Partial {
    m: usize,
    /// lanes[l * m + j]: lane l of output j.
    lanes: [f64; 4 * LANES_MAX_M],
    /// Atoms added so far, for the lane of the next one.
    count: usize,
}

impl Partial {
    fn new(m: usize) -> Self {
        debug_assert!(m <= LANES_MAX_M);
        Partial {
            m,
            lanes: [0.0; 4 * LANES_MAX_M],
            count: 0,
        }
    }

    /// Adds sims[n] * w[n*M..(n+1)*M] for the next sims.len() atoms.
    #[inline]
    fn add(&mut self, sims: &[f64], w: &[f64]) {
        add_to_lanes(&mut self.lanes, self.m, self.count, sims, w);
        self.count += sims.len();
    }

    /// Writes the sums into `out` (length M).
    fn finish(&self, out: &mut [f64]) {
        let m = self.m;
        let l = &self.lanes;
        for (j, o) in out.iter_mut().enumerate() {
            *o = (l[j] + l[m + j]) + (l[2 * m + j] + l[3 * m + j]);
        }
    }
}

multiversion! {
    /// The body of [`Partial::add`]: `count` atoms are already in the lanes of the `m` outputs.
    fn add_to_lanes(lanes: &mut [f64; 4 * LANES_MAX_M], m: usize, count: usize, sims: &[f64], w: &[f64]) {
        let lanes = &mut lanes[..];
        match m {
            1 => add_to_lanes_m::<1>(lanes, count, sims, w),
            2 => add_to_lanes_m::<2>(lanes, count, sims, w),
            3 => add_to_lanes_m::<3>(lanes, count, sims, w),
            4 => add_to_lanes_m::<4>(lanes, count, sims, w),
            5 => add_to_lanes_m::<5>(lanes, count, sims, w),
            6 => add_to_lanes_m::<6>(lanes, count, sims, w),
            7 => add_to_lanes_m::<7>(lanes, count, sims, w),
            _ => add_to_lanes_m::<8>(lanes, count, sims, w),
        }
    }
}

#[inline(always)]
fn add_to_lanes_m<const M: usize>(lanes: &mut [f64], count: usize, sims: &[f64], w: &[f64]) {
    debug_assert_eq!(w.len(), sims.len() * M);
    let lanes = &mut lanes[..4 * M];
    let mut count = count;
    let mut sims = sims;
    let mut w = w;
    // Finish a group of four left open by the previous call.
    while !count.is_multiple_of(4) && !sims.is_empty() {
        let l = count % 4;
        for j in 0..M {
            lanes[l * M + j] = sims[0].mul_add(w[j], lanes[l * M + j]);
        }
        sims = &sims[1..];
        w = &w[M..];
        count += 1;
    }
    let groups = sims.len() / 4;
    // A local copy, so that the sums stay in registers.
    let mut acc = [0.0f64; 4 * LANES_MAX_M];
    let acc = &mut acc[..4 * M];
    acc.copy_from_slice(lanes);
    add_groups::<M>(acc, &sims[..4 * groups], &w[..4 * groups * M]);
    lanes.copy_from_slice(acc);
    count += 4 * groups;
    for (&s, wn) in sims[4 * groups..]
        .iter()
        .zip(w[4 * groups * M..].chunks_exact(M))
    {
        let l = count % 4;
        for j in 0..M {
            lanes[l * M + j] = s.mul_add(wn[j], lanes[l * M + j]);
        }
        count += 1;
    }
}

/// acc[l * M + j] += sims[n] w_{n,j} for the atoms n = l (mod 4) of whole groups of four, in
/// order. Lane l of output j sits at l * M + j, the position of w_{n,j} for the n = l (mod 4)
/// of a group, so a group is one elementwise fused multiply-add over 4M contiguous numbers
/// (whole vectors), with each similarity repeated M times.
#[inline(always)]
fn add_groups<const M: usize>(acc: &mut [f64], sims: &[f64], w: &[f64]) {
    debug_assert!(sims.len().is_multiple_of(4) && w.len() == sims.len() * M);
    for (s4, w4) in sims.chunks_exact(4).zip(w.chunks_exact(4 * M)) {
        let s: [f64; 4] = s4.try_into().expect("a group of four");
        for (i, (a, &wi)) in acc.iter_mut().zip(w4).enumerate() {
            *a = s[i / M].mul_add(wi, *a);
        }
    }
}

multiversion! {
    /// The lanes of a fresh [`Partial`] for M = `m` outputs after adding every atom of a
    /// Gaussian expansion: its kernel values computed `BLOCK` atoms at a time (as
    /// `gaussian_chunk` does) and each block added to the sums right away. The same
    /// operations in the same order as the two passes of [`Expansion::eval_from_similarities`]
    /// over [`Kernel::similarities_into`], so the same bits.
    fn gaussian_eval_lanes<const BLOCK: usize = [16, 16, 64]>(
        x: &[f64],
        atoms: AtomColumns<'_>,
        precisions: &[f64],
        w: &[f64],
        m: usize,
        lanes: &mut [f64; 4 * LANES_MAX_M],
    ) {
        let lanes = &mut lanes[..];
        match m {
            1 => gaussian_eval_m::<BLOCK, 1>(x, atoms, precisions, w, lanes),
            2 => gaussian_eval_m::<BLOCK, 2>(x, atoms, precisions, w, lanes),
            3 => gaussian_eval_m::<BLOCK, 3>(x, atoms, precisions, w, lanes),
            4 => gaussian_eval_m::<BLOCK, 4>(x, atoms, precisions, w, lanes),
            5 => gaussian_eval_m::<BLOCK, 5>(x, atoms, precisions, w, lanes),
            6 => gaussian_eval_m::<BLOCK, 6>(x, atoms, precisions, w, lanes),
            7 => gaussian_eval_m::<BLOCK, 7>(x, atoms, precisions, w, lanes),
            _ => gaussian_eval_m::<BLOCK, 8>(x, atoms, precisions, w, lanes),
        }
    }
}

#[inline(always)]
fn gaussian_eval_m<const B: usize, const M: usize>(
    x: &[f64],
    atoms: AtomColumns<'_>,
    precisions: &[f64],
    w: &[f64],
    lanes: &mut [f64],
) {
    let n = atoms.len();
    debug_assert_eq!(w.len(), n * M);
    let mut acc = [0.0f64; 4 * LANES_MAX_M];
    let acc = &mut acc[..4 * M];
    let mut start = 0;
    let mut block = [0.0f64; B];
    while start + B <= n {
        gaussian_block::<B>(x, atoms, precisions, start, &mut block);
        add_groups::<M>(acc, &block, &w[start * M..(start + B) * M]);
        start += B;
    }
    let mut block = [0.0f64; 16];
    if B > 16 {
        // What is left of a wide block, 16 atoms at a time.
        while start + 16 <= n {
            gaussian_block::<16>(x, atoms, precisions, start, &mut block);
            add_groups::<M>(acc, &block, &w[start * M..(start + 16) * M]);
            start += 16;
        }
    }
    lanes[..4 * M].copy_from_slice(acc);
    // The last atoms (fewer than 16), as the two-pass path takes them.
    let tail = &mut block[..n - start];
    gaussian_tail(x, atoms, precisions, start, tail);
    add_to_lanes_m::<M>(lanes, start, tail, &w[start * M..]);
}

multiversion! {
    /// out += sum_n sims[n] * w[n*M..(n+1)*M], one atom after the other (outputs wider than
    /// [`LANES_MAX_M`]).
    fn accumulate(sims: &[f64], w: &[f64], out: &mut [f64]) {
        let m = out.len();
        for (s, wn) in sims.iter().zip(w.chunks_exact(m)) {
            for (o, &wj) in out.iter_mut().zip(wn) {
                *o = s.mul_add(wj, *o);
            }
        }
    }
}

/// out = sum_n sims[n] * w[n*M..(n+1)*M], summed as [`Expansion::eval_into`] sums.
#[inline]
fn weighted_sum(sims: &[f64], w: &[f64], out: &mut [f64]) {
    if out.len() <= LANES_MAX_M {
        let mut p = Partial::new(out.len());
        p.add(sims, w);
        p.finish(out);
    } else {
        out.fill(0.0);
        accumulate(sims, w, out);
    }
}

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<()> {
    if expected == got {
        Ok(())
    } else {
        Err(Error::DimensionMismatch {
            what,
            expected,
            got,
        })
    }
}

fn check_finite(what: &'static str, values: &[f64]) -> Result<()> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(&value) => Err(Error::NonFinite { what, value }),
        None => Ok(()),
    }
}
