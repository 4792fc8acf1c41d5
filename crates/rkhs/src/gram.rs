//! `GramInverse`: the inverse of a (jittered) Gram matrix, kept up to date as atoms are appended
//! and removed, in O(N^2) per change.
//!
//! Storage: an N x N symmetric matrix of which only the lower triangle (j <= i) is kept, rows
//! contiguous with a stride equal to the capacity (a multiple of 8, rows on 64-byte lines). Every operation reads or writes only that
//! triangle, so a step touches N^2 / 2 numbers. The diagonal is also kept in a contiguous copy:
//! the removal costs read all of it on every step, and in the triangle each diagonal entry is
//! on a cache line (and, past 512 atoms, a page) of its own.

use crate::simd::multiversion;

#[derive(Debug, Clone, Default)]
pub(crate) struct GramInverse {
    n: usize,
    /// A multiple of 8, so that with `data` starting on a cache line every row does too.
    stride: usize,
    data: Lines,
    /// diag[i] == data[i * stride + i], always (same bits).
    diag: Vec<f64>,
}

/// f64s in whole cache lines that start on a cache-line boundary (64 bytes), so that the
/// vector loads of a row of V never straddle two lines. A `Vec<f64>` is only 8-byte aligned.
#[derive(Debug, Clone, Default)]
struct Lines(Vec<Line>);

#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Line([f64; 8]);

const _: () = assert!(std::mem::size_of::<Line>() == 64 && std::mem::align_of::<Line>() == 64);

impl Lines {
    /// `len` zeros; `len` a multiple of 8. Zeroed by the allocator, as `vec![0.0; len]` is, so
    /// that pages never written (the upper triangle, the rows past N) cost no memory.
    fn zeros(len: usize) -> Self {
        debug_assert!(len.is_multiple_of(8));
        let lines = len / 8;
        if lines == 0 {
            return Lines(Vec::new());
        }
        let layout = std::alloc::Layout::array::<Line>(lines).expect("the matrix fits in memory");
        // SAFETY: the layout's size is not zero (lines > 0 and a Line is 64 bytes).
        let ptr = unsafe { std::alloc::alloc_zeroed(layout) }.cast::<Line>();
        if ptr.is_null() {
            std::alloc::handle_alloc_error(layout);
        }
        // SAFETY: `ptr` comes from the global allocator with the layout `Vec<Line>` uses for a
        // capacity of `lines`, and all `lines` Lines are initialised: all-zero bits are eight
        // f64 zeros.
        Lines(unsafe { Vec::from_raw_parts(ptr, lines, lines) })
    }
}

impl std::ops::Deref for Lines {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        // SAFETY: a `Line` is exactly eight f64s (`repr(C)`, size 64, no padding), so the
        // vector's buffer holds 8 len() initialised f64s, suitably aligned.
        unsafe { std::slice::from_raw_parts(self.0.as_ptr().cast::<f64>(), self.0.len() * 8) }
    }
}

impl std::ops::DerefMut for Lines {
    fn deref_mut(&mut self) -> &mut [f64] {
        // SAFETY: as in `deref`, and the borrow is unique.
        unsafe {
            std::slice::from_raw_parts_mut(self.0.as_mut_ptr().cast::<f64>(), self.0.len() * 8)
        }
    }
}

impl GramInverse {
    /// Builds from the dense inverse `v` (N x N, symmetric).
    pub(crate) fn from_dense(v: faer::MatRef<'_, f64>) -> Self {
        let n = v.nrows();
        let mut g = GramInverse {
            n: 0,
            stride: 0,
            data: Lines::default(),
            diag: Vec::new(),
        };
        g.grow_to(n.max(4));
        g.n = n;
        for i in 0..n {
            for j in 0..=i {
                // Average the two halves so that drift in either is halved.
                g.data[i * g.stride + j] = 0.5 * (v[(i, j)] + v[(j, i)]);
            }
        }
        g.diag = (0..n).map(|i| g.data[i * g.stride + i]).collect();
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
        self.diag[i]
    }

    /// The diagonal V_00, ..., V_{N-1,N-1}.
    #[inline]
    pub(crate) fn diagonal(&self) -> &[f64] {
        &self.diag[..self.n]
    }

    fn grow_to(&mut self, cap: usize) {
        if cap <= self.stride {
            return;
        }
        let new_stride = cap.max(2 * self.stride).next_multiple_of(8);
        let mut data = Lines::zeros(new_stride * new_stride);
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
        rank_one_lower(&mut self.data, stride, n, u, 1.0 / s, &mut self.diag);
        let row = &mut self.data[n * stride..n * stride + n + 1];
        for (r, &uj) in row.iter_mut().zip(u) {
            *r = -uj / s;
        }
        row[n] = 1.0 / s;
        self.diag.push(1.0 / s);
        self.n = n + 1;
    }

    /// The diagonal of V after [`GramInverse::append`]`(u, s)`, old atoms only (the new one's
    /// is 1 / s), with the same bits as `append` would store, into `out` (length N). O(N).
    pub(crate) fn appended_diag_into(&self, u: &[f64], s: f64, out: &mut [f64]) {
        appended_diag(&self.diag[..self.n], u, 1.0 / s, out);
    }

    /// [`GramInverse::append`]`(u, s)` followed by [`GramInverse::swap_remove`]`(j)` of an old
    /// atom j < N, in one pass over the triangle instead of two, with the same bits: the
    /// rank-one update by u and the downdate by column j of the appended matrix are applied to
    /// each entry in turn, in the order the two passes apply them. The appended atom ends in
    /// slot j and the order stays N.
    ///
    /// Writes column j of the appended matrix (length N + 1, the appended atom last) into `v`,
    /// with `v[j]` set to 0, and returns its pivot V'_jj: what the caller needs to re-project
    /// the weights (w_i -= (v_i / pivot) w_j).
    pub(crate) fn append_swap_remove(&mut self, u: &[f64], s: f64, j: usize, v: &mut [f64]) -> f64 {
        let n = self.n;
        debug_assert_eq!(u.len(), n);
        debug_assert!(j < n && v.len() > n);
        let stride = self.stride;
        let c1 = 1.0 / s;
        let p = appended_column(&self.data, stride, n, u, c1, s, j, &mut v[..=n]);
        v[j] = 0.0;
        let c2 = -1.0 / p;
        rank_two_lower(
            &mut self.data,
            stride,
            n,
            u,
            c1,
            &v[..n],
            c2,
            &mut self.diag,
        );
        // The appended atom's row after the downdate (entry c of row n: -u_c / s, then the
        // downdate; its diagonal 1 / s, then the downdate), moved into slot j as
        // `swap_remove` moves it.
        let bn = v[n] * c2;
        let moved = |c: usize| {
            let e = -u[c] / s;
            if bn == 0.0 { e } else { bn.mul_add(v[c], e) }
        };
        for c in 0..j {
            self.data[j * stride + c] = moved(c);
        }
        for r in j + 1..n {
            self.data[r * stride + j] = moved(r);
        }
        let d = if bn == 0.0 { c1 } else { bn.mul_add(v[n], c1) };
        self.data[j * stride + j] = d;
        self.diag[j] = d;
        p
    }

    /// Removes atom j (V' = V_{-j,-j} - v v^T / V_jj with v = V_{-j,j}), then moves the last
    /// atom into slot j, matching `Expansion::swap_remove`. `scratch` has length >= N.
    #[cfg(test)]
    pub(crate) fn swap_remove(&mut self, j: usize, scratch: &mut [f64]) {
        let n = self.n;
        self.column(j, &mut scratch[..n]);
        self.swap_remove_with_column(j, &mut scratch[..n]);
    }

    /// [`GramInverse::swap_remove`] given column j of V in `v` (length N, as
    /// [`GramInverse::column`] writes it; overwritten), saving the strided read of the column
    /// (one cache line per atom) when the caller has it already.
    pub(crate) fn swap_remove_with_column(&mut self, j: usize, v: &mut [f64]) {
        let n = self.n;
        debug_assert!(j < n && v.len() == n);
        let p = v[j];
        v[j] = 0.0;
        let stride = self.stride;
        rank_one_lower(&mut self.data, stride, n, v, -1.0 / p, &mut self.diag);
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
            self.diag[j] = self.diag[last];
        }
        self.diag.truncate(last);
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
            // are one 256-bit register, and a 512-bit update of u measured slower
            // (docs/performance-log.md).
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
    /// A += c v v^T on the lower triangle of the leading n x n block; `diag[..n]` follows A's
    /// diagonal.
    fn rank_one_lower(data: &mut [f64], stride: usize, n: usize, v: &[f64], c: f64, diag: &mut [f64]) {
        for i in 0..n {
            let vi = v[i] * c;
            if vi == 0.0 {
                continue;
            }
            let row = &mut data[i * stride..i * stride + i + 1];
            for (r, &vj) in row.iter_mut().zip(&v[..=i]) {
                *r = vi.mul_add(vj, *r);
            }
            diag[i] = row[i];
        }
    }
}

multiversion! {
    /// A += c1 u u^T, then A += c2 v v^T, on the lower triangle of the leading n x n block, in
    /// one pass: each entry gets the first update, rounded, then the second, exactly as two
    /// calls of `rank_one_lower` would give it (a row whose factor u_i c1 or v_i c2 is 0 skips
    /// that update, as there). `diag[..n]` follows A's diagonal.
    #[allow(clippy::too_many_arguments)]
    fn rank_two_lower(
        data: &mut [f64],
        stride: usize,
        n: usize,
        u: &[f64],
        c1: f64,
        v: &[f64],
        c2: f64,
        diag: &mut [f64],
    ) {
        for i in 0..n {
            let a = u[i] * c1;
            let b = v[i] * c2;
            let row = &mut data[i * stride..i * stride + i + 1];
            match (a == 0.0, b == 0.0) {
                (true, true) => continue,
                (false, false) => {
                    for ((r, &uj), &vj) in row.iter_mut().zip(&u[..=i]).zip(&v[..=i]) {
                        *r = b.mul_add(vj, a.mul_add(uj, *r));
                    }
                }
                (false, true) => {
                    for (r, &uj) in row.iter_mut().zip(&u[..=i]) {
                        *r = a.mul_add(uj, *r);
                    }
                }
                (true, false) => {
                    for (r, &vj) in row.iter_mut().zip(&v[..=i]) {
                        *r = b.mul_add(vj, *r);
                    }
                }
            }
            diag[i] = row[i];
        }
    }
}

multiversion! {
    /// out[i] = the diagonal entry i after A += c u u^T (`rank_one_lower`'s bits).
    fn appended_diag(diag: &[f64], u: &[f64], c: f64, out: &mut [f64]) {
        for ((o, &d), &ui) in out.iter_mut().zip(diag).zip(u) {
            let a = ui * c;
            *o = if a == 0.0 { d } else { a.mul_add(ui, d) };
        }
    }
}

multiversion! {
    /// Column j of the matrix `GramInverse::append(u, s)` would leave (c = 1 / s), into `out`
    /// (length n + 1, row n the appended atom's entry -u_j / s), with the bits `append` would
    /// store; returns its diagonal entry.
    #[allow(clippy::too_many_arguments)]
    fn appended_column(
        data: &[f64],
        stride: usize,
        n: usize,
        u: &[f64],
        c: f64,
        s: f64,
        j: usize,
        out: &mut [f64],
    ) -> f64 {
        // Row j holds (j, 0..=j); its factor is u_j c.
        let aj = u[j] * c;
        for (col, o) in out[..=j].iter_mut().enumerate() {
            let e = data[j * stride + col];
            *o = if aj == 0.0 { e } else { aj.mul_add(u[col], e) };
        }
        // Rows r > j hold (r, j); their factor is u_r c.
        for (r, o) in out.iter_mut().enumerate().take(n).skip(j + 1) {
            let e = data[r * stride + j];
            let ar = u[r] * c;
            *o = if ar == 0.0 { e } else { ar.mul_add(u[j], e) };
        }
        out[n] = -u[j] / s;
        out[j]
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::GramInverse;

    fn bits(g: &GramInverse) -> Vec<u64> {
        let v = g.to_dense();
        let mut out = Vec::new();
        for i in 0..v.nrows() {
            out.extend((0..v.ncols()).map(|j| v[(i, j)].to_bits()));
            assert_eq!(
                g.diag(i).to_bits(),
                v[(i, i)].to_bits(),
                "diagonal copy at {i}"
            );
        }
        out
    }

    /// The one-pass append-and-remove against `append` then `swap_remove`, bit for bit, at
    /// every slot j, with zeros in u and in the removed column (the rows both skip).
    #[test]
    fn append_swap_remove_matches_the_two_passes() {
        for n in [1, 2, 3, 5, 8, 17] {
            let mut r = ChaCha8Rng::seed_from_u64(n as u64);
            let a = faer::Mat::from_fn(n, n, |i, j| {
                if (i + j) % 5 == 3 {
                    0.0
                } else {
                    r.random_range(-1.0..1.0)
                }
            });
            for zeros in [false, true] {
                let u: Vec<f64> = (0..n)
                    .map(|i| {
                        if zeros && i % 3 == 1 {
                            0.0
                        } else {
                            r.random_range(-1.0..1.0)
                        }
                    })
                    .collect();
                for j in 0..n {
                    let mut two = GramInverse::from_dense(a.as_ref());
                    two.append(&u, 0.37);
                    let mut scratch = vec![0.0; n + 1];
                    let mut col = vec![0.0; n + 1];
                    two.column(j, &mut col);
                    two.swap_remove(j, &mut scratch);
                    let mut one = GramInverse::from_dense(a.as_ref());
                    let mut v = vec![0.0; n + 1];
                    let p = one.append_swap_remove(&u, 0.37, j, &mut v);
                    assert_eq!(p.to_bits(), col[j].to_bits(), "pivot n={n} j={j}");
                    col[j] = 0.0;
                    assert_eq!(v, col, "column n={n} j={j}");
                    assert_eq!(bits(&one), bits(&two), "n={n} j={j} zeros={zeros}");
                    let mut diag = vec![0.0; n];
                    GramInverse::from_dense(a.as_ref()).appended_diag_into(&u, 0.37, &mut diag);
                    let appended = {
                        let mut g = GramInverse::from_dense(a.as_ref());
                        g.append(&u, 0.37);
                        g
                    };
                    for (i, d) in diag.iter().enumerate() {
                        assert_eq!(d.to_bits(), appended.diag(i).to_bits());
                    }
                }
            }
        }
    }
}
