//! Every build of the hot loops this CPU can run gives the same bits as the baseline build:
//! each dispatched entry point is run on seeded data once per supported [`SimdLevel`] (forced
//! with [`with_level`]), and every output is compared bit for bit with the baseline's.
//!
//! Each test prints the builds it compared (`cargo test -p rkhs dispatch -- --nocapture`), and
//! checks that every forced run really took the build it was forced onto. On a CPU with
//! AVX-512 that is baseline, avx2 and avx512; with AVX2 and FMA only, baseline and avx2; a CPU
//! with neither has only the baseline build, and the tests then say that they compared nothing.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::gram::GramInverse;
use crate::simd::{SimdLevel, take_ran, with_level};
use crate::testing::online_stream;
use crate::{Expansion, Gaussian, Kernel};

/// Runs `run` under every supported build, checks that the dispatch took that build, compares
/// each result with the baseline's bit for bit, and returns the builds run (baseline first).
#[track_caller]
fn compare_builds(what: &str, run: impl Fn() -> Vec<f64>) -> Vec<SimdLevel> {
    let runs: Vec<(SimdLevel, Vec<f64>)> = SimdLevel::supported()
        .map(|level| {
            let out = with_level(level, || {
                take_ran();
                let out = run();
                assert_eq!(
                    take_ran(),
                    Some(level),
                    "{what}: forced onto {level}, the dispatch took another build"
                );
                out
            });
            (level, out)
        })
        .collect();
    let (base_level, base) = &runs[0];
    assert_eq!(*base_level, SimdLevel::Baseline);
    for (level, out) in &runs[1..] {
        assert_same_bits(&format!("{what} ({level})"), out, base);
    }
    runs.into_iter().map(|(l, _)| l).collect()
}

/// Prints which builds a test compared.
fn report(test: &str, levels: &[SimdLevel]) {
    let names: Vec<&str> = levels.iter().map(|l| l.name()).collect();
    if levels.len() < 2 {
        println!("{test}: only the baseline build runs on this CPU; nothing compared");
    } else {
        println!("{test}: compared {} bit for bit", names.join(", "));
    }
}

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
            "{what}[{i}]: wide build {a:e} vs baseline {b:e}"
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
    let levels = compare_builds("exp", || {
        let mut ys = xs.clone();
        crate::exp::exp_nonpositive_in_place(&mut ys);
        ys
    });
    report("exp", &levels);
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
        let levels = compare_builds(&format!("eval n={n} d={d} m={m}"), run);
        report(&format!("eval n={n} d={d} m={m}"), &levels);
    }
}

/// u = V k and the rank-one updates of the inverse Gram matrix, at orders around the blocks
/// of four of `symv_lower`.
/// The one-pass Gaussian evaluation of every build against the two passes (kernel values, then
/// the weighted sum) of the same build, at the block boundaries of every build (16 and 64
/// atoms) and for every M that has lanes; and the builds against each other.
#[test]
fn fused_evaluation_matches_the_two_passes_in_every_build() {
    use crate::kernel::sealed::Token;
    let sizes = [3, 15, 16, 17, 63, 64, 65, 80, 127, 128, 129, 200];
    let cases: Vec<(Expansion, Vec<f64>)> = (1..=8)
        .flat_map(|m| sizes.iter().map(move |&n| (m, n)))
        .map(|(m, n)| {
            let d = 1 + (n + m) % 5;
            let f = random_expansion((1000 * m + n) as u64, n, d, m, 2.0);
            let x = (0..d).map(|i| 0.3 * i as f64 - 0.5).collect();
            (f, x)
        })
        .collect();
    // The fused path is the one `eval_into` takes for these expansions.
    assert!(cases[0].0.kernel().as_gaussian(Token).is_some());
    let run = || {
        let mut all = Vec::new();
        for (f, x) in &cases {
            let (n, m) = (f.len(), f.outputs());
            let fused = f.eval(x);
            let mut sims = vec![0.0; n];
            f.similarities_into(x, &mut sims);
            let mut two = vec![0.0; m];
            f.eval_from_similarities(&sims, &mut two);
            assert_same_bits(&format!("fused eval n={n} m={m}"), &fused, &two);
            all.extend(fused);
        }
        all
    };
    let levels = compare_builds("fused eval", run);
    report("fused eval", &levels);
}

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
        let levels = compare_builds(&format!("gram n={n}"), run);
        report(&format!("gram n={n}"), &levels);
    }
}

/// A stream of append-plus-prune steps (online sparse regression) ends with the same atoms,
/// weights and inverse Gram matrix.
#[test]
fn online_regression_is_bit_identical() {
    for (eps, refresh) in [(2.5e-2, None), (1e-3, Some(4))] {
        let run = || {
            let mut removed = Vec::new();
            let f = online_stream(0.75, refresh, eps, 5, 3000, |_, report| {
                removed.push(report.removed as f64);
                removed.push(report.error_sq);
            });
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
        let levels = compare_builds(&format!("online eps={eps}"), run);
        report(&format!("online eps={eps}"), &levels);
    }
}

/// The comparisons above cover every build this CPU supports, and the levels are named and
/// parsed consistently.
#[test]
fn every_supported_build_is_compared() {
    let levels = compare_builds("exp (coverage)", || {
        let mut v = vec![-0.25, -3.0, -700.0];
        crate::exp::exp_nonpositive_in_place(&mut v);
        v
    });
    let supported: Vec<SimdLevel> = SimdLevel::supported().collect();
    assert_eq!(levels, supported);
    assert_eq!(levels.last().copied(), Some(SimdLevel::detected()));
    for l in SimdLevel::ALL {
        assert_eq!(SimdLevel::parse(l.name()).unwrap(), l);
        assert_eq!(SimdLevel::parse(&l.name().to_uppercase()).unwrap(), l);
    }
    assert!(SimdLevel::parse("avx").is_err());
    // The CPU's features, so that the output says what "supported" meant here.
    println!(
        "this CPU supports {:?}; the widest, {}, is what runs by default",
        supported,
        SimdLevel::detected()
    );
    report("coverage", &levels);
}
