//! `GramInverse`: the inverse of a (jittered) Gram matrix, kept up to date as atoms are appended
//! and removed, in O(N^2) per change.
//!
//! Storage: an N x N symmetric matrix of which only the lower triangle (j <= i) is kept, rows
//! contiguous with a stride equal to the capacity. Every operation reads or writes only that
//! triangle, so a step touches N^2 / 2 numbers.

use crate::exp::multiversion;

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

multiversion! {
    /// u = A k for a symmetric A of order k.len() stored as its lower triangle.
    fn symv_lower(data: &[f64], stride: usize, k: &[f64], u: &mut [f64]) {
        let n = k.len();
        u.fill(0.0);
        for i in 0..n {
            let row = &data[i * stride..i * stride + i];
            let ki = k[i];
            // Four partial sums so the dot product is not one long dependency chain.
            let mut acc = [0.0f64; 4];
            let (head, tail) = row.split_at(row.len() / 4 * 4);
            let (kh, kt) = k[..i].split_at(head.len());
            let (uh, ut) = u[..i].split_at_mut(head.len());
            for ((r4, k4), u4) in head.chunks_exact(4).zip(kh.chunks_exact(4)).zip(uh.chunks_exact_mut(4)) {
                for l in 0..4 {
                    acc[l] += r4[l] * k4[l];
                    u4[l] += r4[l] * ki;
                }
            }
            let mut dot = (acc[0] + acc[1]) + (acc[2] + acc[3]);
            for ((&r, &kj), uj) in tail.iter().zip(kt).zip(ut.iter_mut()) {
                dot += r * kj;
                *uj += r * ki;
            }
            u[i] += dot + data[i * stride + i] * ki;
        }
    }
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
                *r += vi * vj;
            }
        }
    }
}
