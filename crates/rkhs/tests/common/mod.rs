//! Naive references shared by the integration tests: fresh Gram matrices, dense solves and
//! an O(N^3)-per-removal KOMP.
#![allow(dead_code)]

use faer::Mat;
use faer::linalg::solvers::DenseSolveCore;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rkhs::{Expansion, Gaussian, Kernel};

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Atoms uniform in [-scale, scale]^d, weights uniform in [-1, 1]^M.
pub fn random_expansion(
    seed: u64,
    n: usize,
    d: usize,
    m: usize,
    sigma: f64,
    scale: f64,
) -> Expansion {
    let mut r = rng(seed);
    let mut f = Expansion::new(Gaussian::isotropic(d, sigma).unwrap(), m).unwrap();
    for _ in 0..n {
        let x: Vec<f64> = (0..d).map(|_| r.random_range(-scale..scale)).collect();
        let w: Vec<f64> = (0..m).map(|_| r.random_range(-1.0..1.0)).collect();
        f.push(&x, &w);
    }
    f
}

/// K_ij = k(a_i, b_j) from the kernel's scalar formula.
pub fn cross_gram(k: &Gaussian, a: &[Vec<f64>], b: &[Vec<f64>]) -> Mat<f64> {
    Mat::from_fn(a.len(), b.len(), |i, j| k.similarity(&a[i], &b[j]))
}

pub fn atoms_of(f: &Expansion) -> Vec<Vec<f64>> {
    f.iter().map(|(a, _)| a.to_vec()).collect()
}

pub fn weights_of(f: &Expansion) -> Mat<f64> {
    Mat::from_fn(f.len(), f.outputs(), |i, j| f.weight(i)[j])
}

/// Inverse of a symmetric positive definite matrix.
pub fn spd_inverse(g: &Mat<f64>) -> Mat<f64> {
    g.as_ref().llt(faer::Side::Lower).expect("SPD").inverse()
}

/// Naive KOMP: a fresh inverse of G = K + jitter I for every removal. Same greedy rule and the
/// same swap-remove order as the incremental one. Returns the removed atoms in order.
pub fn naive_prune(f: &mut Expansion, eps: f64, jitter: f64) -> (Vec<Vec<f64>>, f64) {
    let mut removed = Vec::new();
    let mut spent = 0.0;
    loop {
        let n = f.len();
        if n == 0 {
            break;
        }
        let atoms = atoms_of(f);
        let mut g = cross_gram(f.kernel(), &atoms, &atoms);
        for i in 0..n {
            g[(i, i)] += jitter;
        }
        let v = spd_inverse(&g);
        let (mut best, mut best_c) = (0, f64::INFINITY);
        for j in 0..n {
            let c: f64 = f.weight(j).iter().map(|w| w * w).sum::<f64>() / v[(j, j)];
            if c < best_c {
                best_c = c;
                best = j;
            }
        }
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !(spent + best_c <= eps) {
            break;
        }
        spent += best_c;
        let wj = f.weight(best).to_vec();
        for i in 0..n {
            if i != best {
                let c = v[(i, best)] / v[(best, best)];
                for (a, b) in f.weight_mut(i).iter_mut().zip(&wj) {
                    *a -= c * b;
                }
            }
        }
        removed.push(f.atom(best).to_vec());
        f.swap_remove(best);
    }
    (removed, spent)
}

/// ||f - g||^2 in the RKHS (no jitter), from a fresh Gram matrix of the union of atoms.
pub fn distance_sq(f: &Expansion, g: &Expansion) -> f64 {
    let mut atoms = atoms_of(f);
    atoms.extend(atoms_of(g));
    let k = cross_gram(f.kernel(), &atoms, &atoms);
    let m = f.outputs();
    let mut total = 0.0;
    for o in 0..m {
        let c: Vec<f64> = f
            .iter()
            .map(|(_, w)| w[o])
            .chain(g.iter().map(|(_, w)| -w[o]))
            .collect();
        for i in 0..c.len() {
            for j in 0..c.len() {
                total += c[i] * k[(i, j)] * c[j];
            }
        }
    }
    total
}

pub fn max_abs_diff(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    let mut m: f64 = 0.0;
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            m = m.max((a[(i, j)] - b[(i, j)]).abs());
        }
    }
    m
}

pub fn frobenius(a: &Mat<f64>) -> f64 {
    let mut s = 0.0;
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            s += a[(i, j)] * a[(i, j)];
        }
    }
    s.sqrt()
}
