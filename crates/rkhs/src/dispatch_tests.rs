//! The AVX2 + FMA builds of the hot loops and their baseline builds give the same bits: every
//! dispatched entry point is run twice on seeded data, once as dispatched and once forced onto
//! the baseline build with [`baseline_only`], and the outputs are compared bit for bit.
//!
//! On a CPU with AVX2 and FMA the first run uses FMA instructions, four lanes wide, and the
//! second the `fma` calls of the scalar baseline code; elsewhere both take the baseline build
//! and the tests hold trivially.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::exp::baseline_only;
use crate::gram::GramInverse;
use crate::{Expansion, Gaussian, Kernel, KompParams, SparseExpansion};

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

#[track_caller]
fn assert_same_bits(what: &str, wide: &[f64], base: &[f64]) {
    assert_eq!(wide.len(), base.len(), "{what}: lengths differ");
    for (i, (a, b)) in wide.iter().zip(base).enumerate() {
        assert_eq!(
            a.to_bits(),
            b.to_bits(),
            "{what}[{i}]: dispatched {a:e} vs baseline {b:e}"
        );
    }
}

/// Atoms in [-scale, scale]^d with per-dimension bandwidths in [0.2, 2], weights in [-1, 1]^M.
fn random_expansion(seed: u64, n: usize, d: usize, m: usize, scale: f64) -> Expansion {
    let mut r = rng(seed);
    let sig: Vec<f64> = (0..d).map(|_| r.random_range(0.2..2.0)).collect();
    let mut f = Expansion::new(Gaussian::new(sig).unwrap(), m).unwrap();
    for _ in 0..n {
        let x: Vec<f64> = (0..d).map(|_| r.random_range(-scale..scale)).collect();
        let w: Vec<f64> = (0..m).map(|_| r.random_range(-1.0..1.0)).collect();
        f.push(&x, &w);
    }
    f
}

#[test]
fn exp_is_bit_identical() {
    let mut r = rng(1);
    let mut xs: Vec<f64> = (0..100_003)
        .map(|_| -750.0 * r.random::<f64>().powi(3))
        .collect();
    xs.extend([
        0.0, -0.0, -1e-300, -1e-17, -0.5, -708.0, -707.9, -709.0, -1e308,
    ]);
    let mut wide = xs.clone();
    crate::exp::exp_nonpositive_in_place(&mut wide);
    let mut base = xs;
    baseline_only(|| crate::exp::exp_nonpositive_in_place(&mut base));
    assert_same_bits("exp", &wide, &base);
}

/// Kernel values, evaluation (both weighted-sum paths: M <= 8 in lanes, M = 11 sequential),
/// batches, norms, densities and gradients.
#[test]
fn evaluation_is_bit_identical() {
    for (seed, (n, d, m)) in [
        (0, 5, 3),
        (1, 1, 1),
        (17, 5, 3),
        (255, 5, 3),
        (257, 2, 8),
        (1000, 5, 3),
        (300, 9, 11),
    ]
    .into_iter()
    .enumerate()
    {
        let f = random_expansion(seed as u64, n, d, m, 2.0);
        let mut r = rng(100 + seed as u64);
        let queries: Vec<Vec<f64>> = (0..8)
            .map(|_| (0..d).map(|_| r.random_range(-2.5..2.5)).collect())
            .collect();
        let q = faer::Mat::from_fn(queries.len(), d, |i, j| queries[i][j]);
        let run = || {
            let mut out = Vec::new();
            let mut sims = vec![0.0; n];
            let mut grad = vec![0.0; m * d];
            for x in &queries {
                f.similarities_into(x, &mut sims);
                out.extend_from_slice(&sims);
                out.extend(f.iter().map(|(a, _)| f.kernel().similarity(x, a)));
                out.extend(f.eval(x));
                let mut from_sims = vec![0.0; m];
                f.eval_from_similarities(&sims, &mut from_sims);
                out.extend(from_sims);
                f.gradient_into(x, &mut grad);
                out.extend_from_slice(&grad);
                out.push(f.density(x));
            }
            let batch = f.eval_batch(q.as_ref());
            out.extend(
                (0..batch.nrows())
                    .flat_map(|i| (0..m).map(move |j| (i, j)))
                    .map(|(i, j)| batch[(i, j)]),
            );
            out.push(f.norm_sq());
            out
        };
        let wide = run();
        let base = baseline_only(run);
        assert_same_bits(&format!("eval n={n} d={d} m={m}"), &wide, &base);
    }
}

/// u = V k and the rank-one updates of the inverse Gram matrix, at orders around the blocks
/// of four of `symv_lower`.
#[test]
fn gram_inverse_updates_are_bit_identical() {
    for n in [0, 1, 3, 4, 5, 8, 13, 64, 101, 258] {
        let mut r = rng(7 + n as u64);
        let a = faer::Mat::from_fn(n, n, |_, _| r.random_range(-1.0..1.0));
        let k: Vec<f64> = (0..n).map(|_| r.random_range(-1.0..1.0)).collect();
        let u_new: Vec<f64> = (0..n).map(|_| r.random_range(-1.0..1.0)).collect();
        let run = || {
            let mut g = GramInverse::from_dense(a.as_ref());
            let mut u = vec![0.0; n];
            g.mul_vec(&k, &mut u);
            g.append(&u_new, 0.37);
            let mut scratch = vec![0.0; n + 1];
            if n > 0 {
                g.swap_remove(n / 2, &mut scratch);
            }
            let v = g.to_dense();
            u.extend(
                (0..v.nrows())
                    .flat_map(|i| (0..v.ncols()).map(move |j| (i, j)))
                    .map(|(i, j)| v[(i, j)]),
            );
            u
        };
        let wide = run();
        let base = baseline_only(run);
        assert_same_bits(&format!("gram n={n}"), &wide, &base);
    }
}

/// A stream of append-plus-prune steps (online sparse regression) ends with the same atoms,
/// weights and inverse Gram matrix.
#[test]
fn online_regression_is_bit_identical() {
    for (eps, refresh) in [(2.5e-2, None), (1e-3, Some(4))] {
        let run = || {
            let kernel = Gaussian::isotropic(5, 0.75).unwrap();
            let params = KompParams::default().refresh_interval(refresh);
            let mut f = SparseExpansion::new(kernel, 3, params).unwrap();
            let mut r = rng(5);
            let mut removed = Vec::new();
            for _ in 0..3000 {
                let x: [f64; 5] = std::array::from_fn(|_| r.random_range(0.0..3.0));
                let y = [
                    (1.3 * x[0]).sin() + 0.5 * x[1],
                    x[2] * x[3] * 0.1,
                    x[4].cos(),
                ];
                let fx = f.eval(&x);
                let w: [f64; 3] = std::array::from_fn(|j| 0.5 * (y[j] - fx[j]));
                f.scale_weights(1.0 - 1e-6);
                let report = f.append_and_prune(&x, &w, eps);
                removed.push(report.removed as f64);
                removed.push(report.error_sq);
            }
            let v = f.inverse_gram();
            let mut out = removed;
            out.extend_from_slice(f.atoms());
            out.extend_from_slice(f.weights());
            out.extend(
                (0..v.nrows())
                    .flat_map(|i| (0..v.ncols()).map(move |j| (i, j)))
                    .map(|(i, j)| v[(i, j)]),
            );
            out
        };
        let wide = run();
        let base = baseline_only(run);
        assert_same_bits(&format!("online eps={eps}"), &wide, &base);
    }
}
