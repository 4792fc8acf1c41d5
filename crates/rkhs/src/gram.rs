//! `GramInverse`: the inverse of a (jittered) Gram matrix, kept up to date as atoms are appended
//! and removed, in O(N^2) per change.
//!
//! Storage: an N x N symmetric matrix of which only the lower triangle (j <= i) is kept, rows
//! contiguous with a stride equal to the capacity. Every operation reads or writes only that
//! triangle, so a step touches N^2 / 2 numbers.

use crate::simd::multiversion;

#[derive(Debug, Clone, Default)]
pub(crate) struct GramInverse {
    n: usize,
    stride: usize,
    data: Vec<f64>,
}

impl GramInverse {
    /// Builds from the dense inverse `v` (N x N, symmetric).
    pub(crate) fn from_dense(v: faer::MatRef<'_, f64>) -> Self {
        let n = v.nrows();
        let mut g = GramInverse {
            n: 0,
            stride: 0,
            data: Vec::new(),
        };
        g.grow_to(n.max(4));
        g.n = n;
        for i in 0..n {
            for j in 0..=i {
                // Average the two halves so that drift in either is halved.
                g.data[i * g.stride + j] = 0.5 * (v[(i, j)] + v[(j, i)]);
            }
        }
        g
    }

    /// The dense symmetric matrix (for tests and refreshes).
    pub(crate) fn to_dense(&self) -> faer::Mat<f64> {
        faer::Mat::from_fn(self.n, self.n, |i, j| self.get(i, j))
    }

    #[inline]
    pub(crate) fn get(&self, i: usize, j: usize) -> f64 {
        let (a, b) = if j <= i { (i, j) } else { (j, i) };
        self.data[a * self.stride + b]
    }

    #[inline]
    pub(crate) fn diag(&self, i: usize) -> f64 {
        self.data[i * self.stride + i]
    }

    fn grow_to(&mut self, cap: usize) {
        if cap <= self.stride {
            return;
        }
        let new_stride = cap.max(2 * self.stride);
        let mut data = vec![0.0; new_stride * new_stride];
        for i in 0..self.n {
            data[i * new_stride..i * new_stride + i + 1]
                .copy_from_slice(&self.data[i * self.stride..i * self.stride + i + 1]);
        }
        self.data = data;
        self.stride = new_stride;
    }

    /// u = V k, reading only the lower triangle.
    pub(crate) fn mul_vec(&self, k: &[f64], u: &mut [f64]) {
        debug_assert_eq!(k.len(), self.n);
        debug_assert_eq!(u.len(), self.n);
        symv_lower(&self.data, self.stride, k, u);
    }

    /// Column i of V into `out`.
    pub(crate) fn column(&self, i: usize, out: &mut [f64]) {
        let s = self.stride;
        out[..=i].copy_from_slice(&self.data[i * s..i * s + i + 1]);
        for (r, o) in out.iter_mut().enumerate().take(self.n).skip(i + 1) {
            *o = self.data[r * s + i];
        }
    }

    /// Appends an atom whose Gram column against the others gives u = V k and Schur
    /// complement s = kappa - k^T V k:
    /// V' = [[V + u u^T / s, -u / s], [-u^T / s, 1 / s]].
    pub(crate) fn append(&mut self, u: &[f64], s: f64) {
        debug_assert_eq!(u.len(), self.n);
        let n = self.n;
        if n + 1 > self.stride {
            self.grow_to((n + 1).max(4));
        }
        let stride = self.stride;
        rank_one_lower(&mut self.data, stride, n, u, 1.0 / s);
        let row = &mut self.data[n * stride..n * stride + n + 1];
        for (r, &uj) in row.iter_mut().zip(u) {
            *r = -uj / s;
        }
        row[n] = 1.0 / s;
        self.n = n + 1;
    }

    /// Removes atom j (V' = V_{-j,-j} - v v^T / V_jj with v = V_{-j,j}), then moves the last
    /// atom into slot j, matching `Expansion::swap_remove`. `scratch` has length >= N.
    pub(crate) fn swap_remove(&mut self, j: usize, scratch: &mut [f64]) {
        let n = self.n;
        debug_assert!(j < n);
        let v = &mut scratch[..n];
        self.column(j, v);
        let p = v[j];
        v[j] = 0.0;
        let stride = self.stride;
        rank_one_lower(&mut self.data, stride, n, v, -1.0 / p);
        // Move the last atom's row and column into slot j.
        let last = n - 1;
        if j != last {
            let s = stride;
            // Entries (j, c) for c < j come from (last, c).
            for c in 0..j {
                self.data[j * s + c] = self.data[last * s + c];
            }
            // Entries (r, j) for j < r < last come from (last, r), stored in row last.
            for r in j + 1..last {
                self.data[r * s + j] = self.data[last * s + r];
            }
            self.data[j * s + j] = self.data[last * s + last];
        }
        self.n = last;
    }
}

/// u = A k for a symmetric A of order k.len() stored as its lower triangle.
///
/// Rows are taken four at a time: for rows i..i+4 (i a multiple of 4) the common prefix 0..i
/// is read once for both halves of the product, the four dot products sum_j A_rj k_j and the
/// update u_j += sum_r A_rj k_r, so u and k are loaded and stored once per four rows. Each dot
/// product keeps four partial sums (one per lane), reduced in a fixed order; every product is
/// fused into its sum (`mul_add`). The prefix loop has an AVX2 + FMA version written with
/// intrinsics (the auto-vectoriser transposes this loop instead of vectorising it along the
/// lanes) and a portable one; both perform the same IEEE operations in the same order, so they
/// give the same bits.
fn symv_lower(data: &[f64], stride: usize, k: &[f64], u: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        use crate::simd::SimdLevel;
        match SimdLevel::active() {
            // The AVX-512 build reuses the 256-bit kernel: its four partial sums per dot product
            // are one 256-bit register, and the loop is bound by memory, not by vector width.
            SimdLevel::Avx512 | SimdLevel::Avx2 => {
                #[cfg(test)]
                crate::simd::note_ran(SimdLevel::active());
                // SAFETY: the active level is one the CPU supports, and both include AVX2 and
                // FMA.
                return unsafe { symv_lower_avx2(data, stride, k, u) };
            }
            SimdLevel::Baseline => {}
        }
    }
    #[cfg(test)]
    crate::simd::note_ran(crate::simd::SimdLevel::Baseline);
    symv_lower_with(data, stride, k, u, prefix4_portable);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn symv_lower_avx2(data: &[f64], stride: usize, k: &[f64], u: &mut [f64]) {
    symv_lower_with(data, stride, k, u, |a, k, u, ki| prefix4_avx2(a, k, u, ki));
}

#[inline(always)]
fn symv_lower_with(
    data: &[f64],
    stride: usize,
    k: &[f64],
    u: &mut [f64],
    prefix: impl Fn([&[f64]; 4], &[f64], &mut [f64], [f64; 4]) -> [[f64; 4]; 4],
) {
    let n = k.len();
    u.fill(0.0);
    let blocks = n / 4;
    for b in 0..blocks {
        let i = 4 * b;
        let rows: [&[f64]; 4] =
            std::array::from_fn(|r| &data[(i + r) * stride..(i + r) * stride + i + r + 1]);
        let ki = [k[i], k[i + 1], k[i + 2], k[i + 3]];
        let dot = prefix(
            std::array::from_fn(|r| &rows[r][..i]),
            &k[..i],
            &mut u[..i],
            ki,
        );
        // The 4 x 4 diagonal block, lower triangle: entry (i + r, i + c), c <= r.
        let mut out = [0.0f64; 4];
        for r in 0..4 {
            let d = &dot[r];
            let row = &rows[r][i..];
            let mut s = (d[0] + d[1]) + (d[2] + d[3]);
            for c in 0..r {
                s = row[c].mul_add(ki[c], s);
                out[c] = row[c].mul_add(ki[r], out[c]);
            }
            out[r] += row[r].mul_add(ki[r], s);
        }
        for (o, v) in u[i..i + 4].iter_mut().zip(out) {
            *o += v;
        }
    }
    // The last n mod 4 rows, one at a time.
    for i in 4 * blocks..n {
        let row = &data[i * stride..i * stride + i + 1];
        let ki = k[i];
        let mut dot = 0.0;
        for ((&a, &kj), uj) in row[..i].iter().zip(&k[..i]).zip(u[..i].iter_mut()) {
            dot = a.mul_add(kj, dot);
            *uj = a.mul_add(ki, *uj);
        }
        u[i] += row[i].mul_add(ki, dot);
    }
}

/// The prefix loop of four rows: returns the four dot products' lanes and adds
/// sum_r a_r ki_r to u (fused in the order r = 0, 1, 2, 3). All slices have the same length, a
/// multiple of 4.
fn prefix4_portable(a: [&[f64]; 4], k: &[f64], u: &mut [f64], ki: [f64; 4]) -> [[f64; 4]; 4] {
    let mut dot = [[0.0f64; 4]; 4];
    for (j, (kc, uc)) in k.chunks_exact(4).zip(u.chunks_exact_mut(4)).enumerate() {
        for l in 0..4 {
            let x = [
                a[0][4 * j + l],
                a[1][4 * j + l],
                a[2][4 * j + l],
                a[3][4 * j + l],
            ];
            for r in 0..4 {
                dot[r][l] = x[r].mul_add(kc[l], dot[r][l]);
            }
            let mut t = uc[l];
            for r in 0..4 {
                t = x[r].mul_add(ki[r], t);
            }
            uc[l] = t;
        }
    }
    dot
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn prefix4_avx2(a: [&[f64]; 4], k: &[f64], u: &mut [f64], ki: [f64; 4]) -> [[f64; 4]; 4] {
    use std::arch::x86_64::*;
    let len = k.len();
    assert!(len.is_multiple_of(4) && u.len() == len && a.iter().all(|r| r.len() == len));
    let kb = ki.map(|v| _mm256_set1_pd(v));
    let mut dot = [_mm256_setzero_pd(); 4];
    let mut j = 0;
    while j < len {
        // SAFETY: j + 4 <= len for every slice, asserted above.
        unsafe {
            let x = [0, 1, 2, 3].map(|r| _mm256_loadu_pd(a[r].as_ptr().add(j)));
            let kc = _mm256_loadu_pd(k.as_ptr().add(j));
            for r in 0..4 {
                dot[r] = _mm256_fmadd_pd(x[r], kc, dot[r]);
            }
            let up = u.as_mut_ptr().add(j);
            let mut t = _mm256_loadu_pd(up);
            for r in 0..4 {
                t = _mm256_fmadd_pd(x[r], kb[r], t);
            }
            _mm256_storeu_pd(up, t);
        }
        j += 4;
    }
    dot.map(|d| {
        let mut out = [0.0; 4];
        // SAFETY: out has four f64.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), d) };
        out
    })
}

multiversion! {
    /// A += c v v^T on the lower triangle of the leading n x n block.
    fn rank_one_lower(data: &mut [f64], stride: usize, n: usize, v: &[f64], c: f64) {
        for i in 0..n {
            let vi = v[i] * c;
            if vi == 0.0 {
                continue;
            }
            let row = &mut data[i * stride..i * stride + i + 1];
            for (r, &vj) in row.iter_mut().zip(&v[..=i]) {
                *r = vi.mul_add(vj, *r);
            }
        }
    }
}
