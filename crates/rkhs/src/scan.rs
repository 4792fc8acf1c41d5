//! The O(N M) scans of a KOMP step: removal costs ||w_j||^2 / V_jj and their minimum, and the
//! projection of a dropped atom's weights. Each is dispatched like the kernel loops, with M a
//! constant for M <= 4. The two minima are taken eight atoms at a time with one running
//! minimum per lane, so that the compiler vectorises the divisions and comparisons. Per atom
//! the IEEE operations are those of the one-atom-at-a-time loops; [`cheapest`] returns the
//! same first index and the same bits as the in-order scan, and [`cheapest_after_append`] the
//! same value up to the sign of a zero minimum (it is only compared with `<`).

use crate::simd::multiversion;

/// Atoms per group: one 512-bit register of f64, two 256-bit ones.
const L: usize = 8;

/// ||w||^2 summed in order, w[0]^2 first (the same bits as `iter().map(|v| v * v).sum()`:
/// squares are never -0, so the starting zero does not show).
#[inline(always)]
pub(crate) fn norm_sq(w: &[f64]) -> f64 {
    let mut acc = w.first().map_or(0.0, |v| v * v);
    for v in w.iter().skip(1) {
        acc += v * v;
    }
    acc
}

#[inline(always)]
fn norm_sq_m<const M: usize>(w: &[f64]) -> f64 {
    let w: &[f64; M] = w.try_into().expect("M weights");
    let mut acc = w[0] * w[0];
    for v in &w[1..] {
        acc += v * v;
    }
    acc
}

/// Runs `$body` with `$m` bound to a constant for M = 1..=4 (the robot's M is 2 or 3), and
/// to the run-time M otherwise.
macro_rules! with_m {
    ($m:expr, $f:ident, $generic:ident, ($($arg:expr),*)) => {
        match $m {
            1 => $f::<1>($($arg),*),
            2 => $f::<2>($($arg),*),
            3 => $f::<3>($($arg),*),
            4 => $f::<4>($($arg),*),
            m => $generic(m, $($arg),*),
        }
    };
}

multiversion! {
    /// min over j of ||w_j||^2 / (diag_j + u_j^2 / s): the cheapest old atom's removal cost
    /// once an atom with V-product `u` and Schur complement `s` is appended (infinity if none
    /// is below infinity; NaNs are passed over).
    pub(crate) fn cheapest_after_append(weights: &[f64], m: usize, diag: &[f64], u: &[f64], s: f64) -> f64 {
        with_m!(m, after_append_m, after_append_any, (weights, diag, u, s))
    }
}

#[inline(always)]
fn after_append_m<const M: usize>(weights: &[f64], diag: &[f64], u: &[f64], s: f64) -> f64 {
    let n = diag.len();
    debug_assert!(u.len() == n && weights.len() == n * M);
    let mut best = [f64::INFINITY; L];
    let groups = n / L;
    for g in 0..groups {
        let j = g * L;
        let w = &weights[j * M..(j + L) * M];
        let d: &[f64; L] = diag[j..j + L].try_into().expect("a group");
        let uu: &[f64; L] = u[j..j + L].try_into().expect("a group");
        let mut c = [0.0; L];
        for l in 0..L {
            let vjj = d[l] + uu[l] * uu[l] / s;
            c[l] = norm_sq_m::<M>(&w[l * M..(l + 1) * M]) / vjj;
        }
        for l in 0..L {
            if c[l] < best[l] {
                best[l] = c[l];
            }
        }
    }
    let mut out = f64::INFINITY;
    for &b in &best {
        if b < out {
            out = b;
        }
    }
    for j in groups * L..n {
        let vjj = diag[j] + u[j] * u[j] / s;
        let c = norm_sq_m::<M>(&weights[j * M..(j + 1) * M]) / vjj;
        if c < out {
            out = c;
        }
    }
    out
}

#[inline(always)]
fn after_append_any(m: usize, weights: &[f64], diag: &[f64], u: &[f64], s: f64) -> f64 {
    let mut out = f64::INFINITY;
    for ((w, &d), &uj) in weights.chunks_exact(m).zip(diag).zip(u) {
        let c = norm_sq(w) / (d + uj * uj / s);
        if c < out {
            out = c;
        }
    }
    out
}

multiversion! {
    /// The first j with the smallest ||w_j||^2 / diag_j, and that cost; (0, infinity) if no
    /// cost is below infinity (NaNs are passed over), as a scan in order with `<` gives.
    pub(crate) fn cheapest(weights: &[f64], m: usize, diag: &[f64]) -> (usize, f64) {
        with_m!(m, cheapest_m, cheapest_any, (weights, diag))
    }
}

#[inline(always)]
fn cheapest_m<const M: usize>(weights: &[f64], diag: &[f64]) -> (usize, f64) {
    let n = diag.len();
    debug_assert_eq!(weights.len(), n * M);
    let mut best = [f64::INFINITY; L];
    let mut at = [0u64; L];
    let groups = n / L;
    for g in 0..groups {
        let j = g * L;
        let w = &weights[j * M..(j + L) * M];
        let d: &[f64; L] = diag[j..j + L].try_into().expect("a group");
        let mut c = [0.0; L];
        for l in 0..L {
            c[l] = norm_sq_m::<M>(&w[l * M..(l + 1) * M]) / d[l];
        }
        for l in 0..L {
            // Strictly smaller: a lane keeps its first minimum.
            if c[l] < best[l] {
                best[l] = c[l];
                at[l] = (j + l) as u64;
            }
        }
    }
    // The lanes' minima, ties (==, so -0 and +0 too) to the lower index: the first minimum
    // of the whole scan.
    let (mut bi, mut bc) = (0usize, f64::INFINITY);
    for l in 0..L {
        let i = at[l] as usize;
        if best[l] < bc || (best[l] == bc && best[l] < f64::INFINITY && i < bi) {
            (bi, bc) = (i, best[l]);
        }
    }
    for j in groups * L..n {
        let c = norm_sq_m::<M>(&weights[j * M..(j + 1) * M]) / diag[j];
        if c < bc {
            (bi, bc) = (j, c);
        }
    }
    (bi, bc)
}

#[inline(always)]
fn cheapest_any(m: usize, weights: &[f64], diag: &[f64]) -> (usize, f64) {
    let (mut bi, mut bc) = (0, f64::INFINITY);
    for (j, (w, &d)) in weights.chunks_exact(m).zip(diag).enumerate() {
        let c = norm_sq(w) / d;
        if c < bc {
            (bi, bc) = (j, c);
        }
    }
    (bi, bc)
}

multiversion! {
    /// w_j += u_j w for every atom j (the projection of a dropped atom with weights `w`); a
    /// multiply and an add per entry, not fused.
    pub(crate) fn add_projection(weights: &mut [f64], m: usize, u: &[f64], w: &[f64]) {
        with_m!(m, projection_m, projection_any, (weights, u, w))
    }
}

/// [`projection_any`] with M a constant, which lets the compiler unroll the inner loop.
#[inline(always)]
fn projection_m<const M: usize>(weights: &mut [f64], u: &[f64], w: &[f64]) {
    projection_any(M, weights, u, &w[..M]);
}

#[inline(always)]
fn projection_any(m: usize, weights: &mut [f64], u: &[f64], w: &[f64]) {
    for (wj, &uj) in weights.chunks_exact_mut(m).zip(u) {
        for (a, &b) in wj.iter_mut().zip(w) {
            *a += uj * b;
        }
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// ||w||^2 as `SparseExpansion` summed it before.
    fn norm_in_order(w: &[f64]) -> f64 {
        w.iter().map(|v| v * v).sum()
    }

    /// The one-atom-at-a-time scans these replace.
    fn cheapest_in_order(weights: &[f64], m: usize, diag: &[f64]) -> (usize, f64) {
        let (mut best, mut best_c) = (0, f64::INFINITY);
        for (j, &d) in diag.iter().enumerate() {
            let c = norm_in_order(&weights[j * m..(j + 1) * m]) / d;
            if c < best_c {
                best_c = c;
                best = j;
            }
        }
        (best, best_c)
    }

    fn after_append_in_order(weights: &[f64], m: usize, diag: &[f64], u: &[f64], s: f64) -> f64 {
        let mut best = f64::INFINITY;
        for j in 0..diag.len() {
            let vjj = diag[j] + u[j] * u[j] / s;
            let c = norm_in_order(&weights[j * m..(j + 1) * m]) / vjj;
            if c < best {
                best = c;
            }
        }
        best
    }

    /// Values with ties, signed zeros, infinities and NaNs among them, at every position
    /// relative to the groups of eight.
    fn awkward(r: &mut ChaCha8Rng, len: usize) -> Vec<f64> {
        (0..len)
            .map(|_| match r.random_range(0..12) {
                0 => 0.0,
                1 => -0.0,
                2 => f64::NAN,
                3 => f64::INFINITY,
                4 => 0.5,
                5 => -0.5,
                _ => r.random_range(-2.0..2.0),
            })
            .collect()
    }

    /// Under every build this CPU can run.
    #[test]
    fn scans_match_the_scans_in_order_bit_for_bit() {
        for level in crate::SimdLevel::supported() {
            crate::simd::with_level(level, scans_match);
        }
    }

    fn scans_match() {
        let mut r = ChaCha8Rng::seed_from_u64(3);
        for case in 0..3000 {
            let n = [0, 1, 7, 8, 9, 15, 16, 17, 33, 64, 100][case % 11];
            let m = 1 + case % 6;
            let weights = awkward(&mut r, n * m);
            let mut diag = awkward(&mut r, n);
            if case % 3 == 0 {
                // Mostly positive, as a true inverse Gram diagonal is.
                diag.iter_mut().for_each(|d| *d = d.abs() + 0.25);
            }
            let u = awkward(&mut r, n);
            let s = [1e-3, 0.7, -0.0, f64::NAN][case % 4];
            let (j, c) = cheapest(&weights, m, &diag);
            let (j0, c0) = cheapest_in_order(&weights, m, &diag);
            assert_eq!(j, j0, "case {case}: n={n} m={m}");
            assert_eq!(c.to_bits(), c0.to_bits(), "case {case}: n={n} m={m}");
            let b = cheapest_after_append(&weights, m, &diag, &u, s);
            let b0 = after_append_in_order(&weights, m, &diag, &u, s);
            // The minimum value: equal, or both the same NaN-free infinity; a +0/-0 choice
            // cannot matter to the comparisons it is used in.
            assert!(
                b == b0 || b.to_bits() == b0.to_bits(),
                "case {case}: {b} vs {b0}"
            );
            let w = awkward(&mut r, m);
            let mut a = weights.clone();
            let mut a0 = weights.clone();
            add_projection(&mut a, m, &u, &w);
            for (wj, &uj) in a0.chunks_exact_mut(m).zip(&u) {
                for (x, &y) in wj.iter_mut().zip(&w) {
                    *x += uj * y;
                }
            }
            // The same bits, except that a NaN's sign and payload depend on the operand order
            // the compiler picks for a commutative add (NaN weights are refused on input).
            for (i, (x, y)) in a.iter().zip(&a0).enumerate() {
                assert!(
                    x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()),
                    "case {case}, entry {i}: {x} vs {y}"
                );
            }
        }
    }
}
