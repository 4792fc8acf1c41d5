//! Dense Cholesky factorisation, solve and inverse with an explicit [`Par`]: the incremental
//! code refreshes sequentially (training runs are parallel across runs already), the one-shot
//! compression of a large expansion uses every thread of the current rayon pool. faer's
//! parallel kernels split the output between threads, never a sum, so the bits do not depend
//! on the number of threads (`tests/compress.rs` checks 1 against 2).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{Conj, Mat, MatRef, Par};

/// The lower Cholesky factor L of `k + shift I` (k symmetric; its lower triangle is read),
/// computed in place; the upper triangle is zeroed. `Err(pivot)` names the first pivot that
/// was not positive.
pub(crate) fn cholesky(mut k: Mat<f64>, shift: f64, par: Par) -> Result<Mat<f64>, usize> {
    let n = k.nrows();
    for i in 0..n {
        k[(i, i)] += shift;
    }
    let mut mem = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(
        n,
        par,
        Default::default(),
    ));
    llt::factor::cholesky_in_place(
        k.as_mut(),
        Default::default(),
        par,
        MemStack::new(&mut mem),
        Default::default(),
    )
    .map_err(|e| {
        let llt::factor::LltError::NonPositivePivot { index } = e;
        index
    })?;
    for j in 1..n {
        for i in 0..j {
            k[(i, j)] = 0.0;
        }
    }
    Ok(k)
}

/// (L L^T)^{-1} Y.
pub(crate) fn solve(l: MatRef<'_, f64>, y: MatRef<'_, f64>, par: Par) -> Mat<f64> {
    let mut x = y.to_owned();
    let mut mem = MemBuffer::new(llt::solve::solve_in_place_scratch::<f64>(
        l.nrows(),
        y.ncols(),
        par,
    ));
    llt::solve::solve_in_place_with_conj(l, Conj::No, x.as_mut(), par, MemStack::new(&mut mem));
    x
}

/// (L L^T)^{-1}, both triangles.
pub(crate) fn inverse(l: MatRef<'_, f64>, par: Par) -> Mat<f64> {
    let n = l.nrows();
    let mut out = Mat::zeros(n, n);
    let mut mem = MemBuffer::new(llt::inverse::inverse_scratch::<f64>(n, par));
    llt::inverse::inverse(out.as_mut(), l, par, MemStack::new(&mut mem));
    for j in 1..n {
        for i in 0..j {
            out[(i, j)] = out[(j, i)];
        }
    }
    out
}
