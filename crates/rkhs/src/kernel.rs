//! Kernels: the `Kernel` trait and the Gaussian kernel with one bandwidth per input dimension.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::exp::{EXP_CUTOFF, exp_nonpos};
use crate::simd::multiversion;

/// A positive-definite kernel k(x, y) on R^d.
///
/// One method is required, [`Kernel::similarity`]; the others have provided implementations
/// that a kernel may override with faster ones (the Gaussian kernel does).
pub trait Kernel: Clone + Send + Sync + std::fmt::Debug {
    /// The input dimension d.
    fn dim(&self) -> usize;

    /// The similarity k(x, y). `x` and `y` have length [`Kernel::dim`].
    fn similarity(&self, x: &[f64], y: &[f64]) -> f64;

    /// k(x, x); 1 for normalised kernels such as the Gaussian.
    fn self_similarity(&self, x: &[f64]) -> f64 {
        self.similarity(x, x)
    }

    /// Writes the gradient of k(x, y) with respect to the query `x` into `out` (length d).
    ///
    /// The provided implementation uses central differences with a relative step of 1e-6.
    fn gradient_into(&self, x: &[f64], y: &[f64], out: &mut [f64]) {
        let mut probe = x.to_vec();
        for (i, g) in out.iter_mut().enumerate() {
            let h = 1e-6 * (1.0 + x[i].abs());
            probe[i] = x[i] + h;
            let up = self.similarity(&probe, y);
            probe[i] = x[i] - h;
            let down = self.similarity(&probe, y);
            probe[i] = x[i];
            *g = (up - down) / (2.0 * h);
        }
    }

    /// The Gaussian kernel this kernel is, if it is one; `None` by default.
    ///
    /// It lets [`Expansion::eval_into`](crate::Expansion::eval_into) take a loop that
    /// computes the Gaussian's kernel values and sums them with the weights in one pass (the
    /// same bits as the two-pass path any kernel takes). Implementors outside this crate cannot
    /// override it: its argument's type cannot be named there.
    #[doc(hidden)]
    fn as_gaussian(&self, _: sealed::Token) -> Option<&Gaussian> {
        None
    }

    /// Writes k(a_n, x) for every atom a_n of `atoms` into `out` (length `atoms.len()`).
    ///
    /// The provided implementation gathers each atom and calls [`Kernel::similarity`]; it
    /// allocates one atom-sized buffer per call.
    fn similarities_into(&self, x: &[f64], atoms: AtomColumns<'_>, out: &mut [f64]) {
        let mut atom = vec![0.0; atoms.dim()];
        for (n, o) in out.iter_mut().enumerate() {
            atoms.gather(n, &mut atom);
            *o = self.similarity(x, &atom);
        }
    }
}

pub(crate) mod sealed {
    /// Public but unnameable outside the crate, which seals [`super::Kernel::as_gaussian`].
    #[derive(Debug, Clone, Copy)]
    pub struct Token;
}

/// A borrowed set of atoms stored column by column (structure of arrays):
/// `column(i)[n]` is coordinate i of atom n.
#[derive(Debug, Clone, Copy)]
pub struct AtomColumns<'a> {
    columns: &'a [Vec<f64>],
    start: usize,
    len: usize,
}

impl<'a> AtomColumns<'a> {
    /// Views atoms `start..start + len` of `columns`.
    #[track_caller]
    pub(crate) fn new(columns: &'a [Vec<f64>], start: usize, len: usize) -> Self {
        debug_assert!(columns.iter().all(|c| c.len() >= start + len));
        AtomColumns {
            columns,
            start,
            len,
        }
    }

    /// The input dimension d.
    pub fn dim(&self) -> usize {
        self.columns.len()
    }

    /// The number of atoms.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no atoms.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Coordinate i of every atom.
    pub fn column(&self, i: usize) -> &'a [f64] {
        &self.columns[i][self.start..self.start + self.len]
    }

    /// The atoms `start..end` of this view.
    #[track_caller]
    pub fn slice(&self, start: usize, end: usize) -> AtomColumns<'a> {
        assert!(start <= end && end <= self.len, "atom range out of bounds");
        AtomColumns {
            columns: self.columns,
            start: self.start + start,
            len: end - start,
        }
    }

    /// Copies atom n into `out` (length d).
    pub fn gather(&self, n: usize, out: &mut [f64]) {
        for (o, c) in out.iter_mut().zip(self.columns) {
            *o = c[self.start + n];
        }
    }
}

/// The Gaussian kernel with a diagonal bandwidth:
///
/// k(x, y) = exp(-1/2 * sum_i (x_i - y_i)^2 / sigma_i^2),
///
/// so sigma_i is a length scale in the units of input i (the paper's robot uses sigma_i = 0.75 m
/// for all five laser ranges). k(x, x) = 1 and 0 < k <= 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GaussianRepr", into = "GaussianRepr")]
pub struct Gaussian {
    bandwidths: Vec<f64>,
    /// 1 / sigma_i^2, cached.
    precisions: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct GaussianRepr {
    bandwidths: Vec<f64>,
}

impl TryFrom<GaussianRepr> for Gaussian {
    type Error = Error;
    fn try_from(repr: GaussianRepr) -> Result<Self> {
        Gaussian::new(repr.bandwidths)
    }
}

impl From<Gaussian> for GaussianRepr {
    fn from(g: Gaussian) -> Self {
        GaussianRepr {
            bandwidths: g.bandwidths,
        }
    }
}

impl Gaussian {
    /// A Gaussian kernel with one bandwidth sigma_i per input dimension.
    ///
    /// Errors if there are no dimensions or a bandwidth is not finite and positive.
    pub fn new(bandwidths: impl Into<Vec<f64>>) -> Result<Self> {
        let bandwidths = bandwidths.into();
        if bandwidths.is_empty() {
            return Err(Error::ZeroDimension);
        }
        for (index, &value) in bandwidths.iter().enumerate() {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidBandwidth { index, value });
            }
        }
        let precisions = bandwidths.iter().map(|s| 1.0 / (s * s)).collect::<Vec<_>>();
        if let Some((index, _)) = precisions.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(Error::InvalidBandwidth {
                index,
                value: bandwidths[index],
            });
        }
        Ok(Gaussian {
            bandwidths,
            precisions,
        })
    }

    /// The same bandwidth in all `dim` dimensions.
    pub fn isotropic(dim: usize, bandwidth: f64) -> Result<Self> {
        Self::new(vec![bandwidth; dim])
    }

    /// The bandwidths sigma_i.
    pub fn bandwidths(&self) -> &[f64] {
        &self.bandwidths
    }

    /// The precisions 1 / sigma_i^2.
    pub fn precisions(&self) -> &[f64] {
        &self.precisions
    }

    /// -1/2 sum_i (x_i - y_i)^2 / sigma_i^2, the exponent of the kernel.
    #[inline(always)]
    fn exponent(&self, x: &[f64], y: &[f64]) -> f64 {
        // The same operations in the same order as the batched loop, so both give equal bits.
        let mut acc = 0.0;
        for ((&a, &b), &p) in x.iter().zip(y).zip(&self.precisions) {
            let d = b - a;
            acc = (d * d).mul_add(-0.5 * p, acc);
        }
        acc
    }
}

impl Kernel for Gaussian {
    fn dim(&self) -> usize {
        self.bandwidths.len()
    }

    #[track_caller]
    fn similarity(&self, x: &[f64], y: &[f64]) -> f64 {
        assert_dims(self.dim(), x.len(), y.len());
        gaussian_similarity(self, x, y)
    }

    fn self_similarity(&self, _x: &[f64]) -> f64 {
        1.0
    }

    fn as_gaussian(&self, _: sealed::Token) -> Option<&Gaussian> {
        Some(self)
    }

    #[track_caller]
    fn gradient_into(&self, x: &[f64], y: &[f64], out: &mut [f64]) {
        assert_dims(self.dim(), x.len(), y.len());
        assert_eq!(
            out.len(),
            self.dim(),
            "gradient output has the wrong length"
        );
        let k = self.similarity(x, y);
        for i in 0..x.len() {
            out[i] = -k * (x[i] - y[i]) * self.precisions[i];
        }
    }

    #[track_caller]
    fn similarities_into(&self, x: &[f64], atoms: AtomColumns<'_>, out: &mut [f64]) {
        assert_eq!(x.len(), self.dim(), "query has the wrong dimension");
        assert_eq!(atoms.dim(), self.dim(), "atoms have the wrong dimension");
        assert_eq!(
            out.len(),
            atoms.len(),
            "similarity output has the wrong length"
        );
        // Chunks keep the partial exponents in L1 between the passes.
        const CHUNK: usize = 256;
        let n = out.len();
        let mut start = 0;
        while start < n {
            let end = (start + CHUNK).min(n);
            gaussian_chunk(
                x,
                atoms.slice(start, end),
                &self.precisions,
                &mut out[start..end],
            );
            start = end;
        }
    }
}

multiversion! {
    /// k(x, y) for one pair, dispatched like the batched loop (its fused multiply-adds would be
    /// `fma` calls in the baseline build).
    fn gaussian_similarity(kernel: &Gaussian, x: &[f64], y: &[f64]) -> f64 {
        let e = kernel.exponent(x, y);
        if e < EXP_CUTOFF { 0.0 } else { exp_nonpos(e) }
    }
}

multiversion! {
    /// out[n] = k(a_n, x) for the atoms of one chunk.
    ///
    /// Atoms are taken `BLOCK` at a time with their partial exponents held in registers across
    /// the d dimensions (one pass over memory instead of d), then exponentiated together, which
    /// gives the CPU several independent exp chains to overlap. Per atom the operations and
    /// their order are those of `Gaussian::exponent`, so both give the same bits, whatever the
    /// block size. The block sizes were measured (docs/performance-log.md): 16 atoms (four 256-bit
    /// registers) is best for AVX2, whose 16 vector registers a block of 32 or 64 spills; 64
    /// atoms (eight 512-bit registers of the 32) for AVX-512, 1.5x faster than 16 there.
    fn gaussian_chunk<const BLOCK: usize = [16, 16, 64]>(
        x: &[f64],
        atoms: AtomColumns<'_>,
        precisions: &[f64],
        out: &mut [f64],
    ) {
        let mut full = gaussian_blocks::<BLOCK>(x, atoms, precisions, out, 0);
        if BLOCK > 16 {
            // What is left of a wide block, 16 atoms at a time.
            full = gaussian_blocks::<16>(x, atoms, precisions, out, full);
        }
        // The last atoms (fewer than a block), dimension by dimension.
        gaussian_tail(x, atoms, precisions, full, &mut out[full..]);
    }
}

/// The kernel values of atoms `from..` of the chunk, `B` at a time (see `gaussian_chunk`), as
/// far as whole blocks go; returns where they stopped. Inlined into each build of
/// `gaussian_chunk`.
#[inline(always)]
fn gaussian_blocks<const B: usize>(
    x: &[f64],
    atoms: AtomColumns<'_>,
    precisions: &[f64],
    out: &mut [f64],
    from: usize,
) -> usize {
    let n = out.len();
    let end = from + (n - from) / B * B;
    for (b, o) in out[from..end].chunks_exact_mut(B).enumerate() {
        let o: &mut [f64; B] = o.try_into().expect("a block of the output");
        gaussian_block(x, atoms, precisions, from + b * B, o);
    }
    end
}

/// out[i] = k(a_{start+i}, x) for the `B` atoms from `start` on, with their exponents held in
/// registers across the d dimensions and then exponentiated together (see `gaussian_chunk`).
/// Per atom the operations and their order are those of `Gaussian::exponent`. Inlined into
/// each dispatched build that uses it.
#[inline(always)]
pub(crate) fn gaussian_block<const B: usize>(
    x: &[f64],
    atoms: AtomColumns<'_>,
    precisions: &[f64],
    start: usize,
    out: &mut [f64; B],
) {
    let mut acc = [0.0f64; B];
    for (i, (&xi, &p)) in x.iter().zip(precisions).enumerate() {
        let col: &[f64; B] = atoms.column(i)[start..start + B]
            .try_into()
            .expect("a block of the column");
        let h = -0.5 * p;
        for (a, &c) in acc.iter_mut().zip(col) {
            let d = c - xi;
            *a = (d * d).mul_add(h, *a);
        }
    }
    for (o, &a) in out.iter_mut().zip(&acc) {
        *o = exp_nonpos(a);
    }
}

/// out[i] = k(a_{from+i}, x) for the last atoms of a view (fewer than a block), dimension by
/// dimension, with the same operations per atom as `gaussian_block`.
#[inline(always)]
pub(crate) fn gaussian_tail(
    x: &[f64],
    atoms: AtomColumns<'_>,
    precisions: &[f64],
    from: usize,
    out: &mut [f64],
) {
    out.fill(0.0);
    for (i, (&xi, &p)) in x.iter().zip(precisions).enumerate() {
        let col = &atoms.column(i)[from..];
        let h = -0.5 * p;
        for (o, &a) in out.iter_mut().zip(col) {
            let d = a - xi;
            *o = (d * d).mul_add(h, *o);
        }
    }
    for o in out.iter_mut() {
        *o = exp_nonpos(*o);
    }
}

#[track_caller]
fn assert_dims(dim: usize, x: usize, y: usize) {
    assert!(
        x == dim && y == dim,
        "kernel of dimension {dim} called on points of dimension {x} and {y}"
    );
}
