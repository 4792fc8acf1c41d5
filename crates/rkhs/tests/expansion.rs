//! Kernel and expansion evaluation against naive formulas: values, batches, gradients by
//! finite differences, norms, densities.

mod common;

use common::*;
use rand::Rng;
use rkhs::{Error, Expansion, Gaussian, Kernel};

fn naive_eval(f: &Expansion, x: &[f64]) -> Vec<f64> {
    let sig = f.kernel().bandwidths();
    let mut out = vec![0.0; f.outputs()];
    for (a, w) in f.iter() {
        let e: f64 = a
            .iter()
            .zip(x)
            .zip(sig)
            .map(|((a, b), s)| (a - b).powi(2) / (s * s))
            .sum();
        let k = (-0.5 * e).exp();
        for (o, wj) in out.iter_mut().zip(w) {
            *o += k * wj;
        }
    }
    out
}

#[test]
fn evaluation_matches_the_naive_sum_for_several_sizes() {
    for (n, d, m) in [(0, 3, 2), (1, 1, 1), (7, 5, 3), (300, 5, 3), (1000, 2, 4)] {
        let f = random_expansion(n as u64, n, d, m, 0.75, 2.0);
        let mut r = rng(99);
        let mut out = vec![0.0; m];
        for _ in 0..20 {
            let x: Vec<f64> = (0..d).map(|_| r.random_range(-2.5..2.5)).collect();
            f.eval_into(&x, &mut out);
            let want = naive_eval(&f, &x);
            for (a, b) in out.iter().zip(&want) {
                assert!(
                    (a - b).abs() <= 1e-13 * (1.0 + n as f64),
                    "n={n}: {a} vs {b}"
                );
            }
            // Similarities + weighted sum give the same bits as eval.
            let mut sims = vec![0.0; n];
            f.similarities_into(&x, &mut sims);
            let mut via = vec![0.0; m];
            f.eval_from_similarities(&sims, &mut via);
            for (a, b) in out.iter().zip(&via) {
                assert_eq!(a.to_bits(), b.to_bits(), "n={n}: {a} vs {b}");
            }
            // The scalar kernel agrees with the batched one.
            for (i, (atom, _)) in f.iter().enumerate().take(5) {
                assert_eq!(f.kernel().similarity(&x, atom), sims[i]);
            }
        }
    }
}

/// `eval_into` takes one fused pass for the Gaussian kernel (kernel values summed block by
/// block as they are computed); it must give exactly the bits of the two passes, kernel values
/// then weighted sum, at every block boundary and for every M that has lanes (and one that
/// has not).
#[test]
fn fused_evaluation_has_the_bits_of_the_two_passes() {
    let sizes = [
        0, 1, 3, 4, 5, 15, 16, 17, 31, 63, 64, 65, 79, 80, 81, 127, 128, 129, 130, 191, 255, 256,
        257, 383, 1000, 1003,
    ];
    for m in 1..=9 {
        for (k, &n) in sizes.iter().enumerate() {
            let d = 1 + (k + m) % 6;
            let f = random_expansion((100 * m + k) as u64, n, d, m, 0.9, 2.0);
            let mut r = rng(7 + k as u64);
            let mut out = vec![0.0; m];
            let mut via = vec![0.0; m];
            let mut sims = vec![0.0; n];
            for _ in 0..4 {
                let x: Vec<f64> = (0..d).map(|_| r.random_range(-2.5..2.5)).collect();
                f.eval_into(&x, &mut out);
                f.similarities_into(&x, &mut sims);
                f.eval_from_similarities(&sims, &mut via);
                let bits = |v: &[f64]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&out),
                    bits(&via),
                    "n={n} d={d} m={m}: {out:?} vs {via:?}"
                );
            }
        }
    }
}

#[test]
fn batch_evaluation_matches_single_points() {
    let f = random_expansion(5, 257, 5, 3, 0.75, 2.0);
    let mut r = rng(6);
    let q = faer::Mat::from_fn(33, 5, |_, _| r.random_range(-2.0..2.0));
    let out = f.eval_batch(q.as_ref());
    for i in 0..33 {
        let x: Vec<f64> = (0..5).map(|j| q[(i, j)]).collect();
        let single = f.eval(&x);
        for j in 0..3 {
            assert!((out[(i, j)] - single[j]).abs() < 1e-12);
        }
    }
}

#[test]
fn gradients_match_finite_differences() {
    let f = random_expansion(8, 40, 4, 3, 0.9, 1.5);
    let mut r = rng(9);
    let (d, m) = (4, 3);
    let mut jac = vec![0.0; d * m];
    for _ in 0..10 {
        let x: Vec<f64> = (0..d).map(|_| r.random_range(-1.5..1.5)).collect();
        f.gradient_into(&x, &mut jac);
        for i in 0..d {
            let h = 1e-5;
            let mut up = x.clone();
            up[i] += h;
            let mut dn = x.clone();
            dn[i] -= h;
            let (fu, fd) = (f.eval(&up), f.eval(&dn));
            for j in 0..m {
                let fdiff = (fu[j] - fd[j]) / (2.0 * h);
                assert!(
                    (jac[j * d + i] - fdiff).abs() < 1e-6,
                    "d f{j}/dx{i}: {} vs {fdiff}",
                    jac[j * d + i]
                );
            }
        }
        // The kernel's own gradient, and the trait's finite-difference default.
        let k = f.kernel();
        let y = f.atom(0);
        let mut g = vec![0.0; d];
        k.gradient_into(&x, y, &mut g);
        #[derive(Debug, Clone)]
        struct Plain(Gaussian);
        impl Kernel for Plain {
            fn dim(&self) -> usize {
                self.0.dim()
            }
            fn similarity(&self, x: &[f64], y: &[f64]) -> f64 {
                self.0.similarity(x, y)
            }
        }
        let mut g2 = vec![0.0; d];
        Plain(k.clone()).gradient_into(&x, y, &mut g2);
        for (a, b) in g.iter().zip(&g2) {
            assert!((a - b).abs() < 1e-7);
        }
    }
}

#[test]
fn norm_density_shrink_and_removal() {
    let mut f = random_expansion(12, 30, 3, 2, 0.8, 1.0);
    let atoms = atoms_of(&f);
    let k = cross_gram(f.kernel(), &atoms, &atoms);
    let w = weights_of(&f);
    let mut want = 0.0;
    for o in 0..2 {
        for i in 0..30 {
            for j in 0..30 {
                want += w[(i, o)] * k[(i, j)] * w[(j, o)];
            }
        }
    }
    assert!((f.norm_sq() - want).abs() < 1e-10 * want.abs().max(1.0));
    let x = [0.1, -0.2, 0.3];
    let dens: f64 = atoms.iter().map(|a| f.kernel().similarity(&x, a)).sum();
    assert!((f.density(&x) - dens).abs() < 1e-13);
    // The nearest atom, over more than one 128-atom chunk.
    let g = random_expansion(13, 300, 3, 2, 0.8, 1.0);
    for q in [x, [1.0, 0.5, -0.7], [9.0, 9.0, 9.0]] {
        let want = atoms_of(&g)
            .iter()
            .map(|a| g.kernel().similarity(&q, a))
            .fold(0.0, f64::max);
        assert_eq!(g.max_similarity(&q), want);
    }
    assert_eq!(g.max_similarity(g.atom(250)), 1.0);
    let before = f.eval(&x);
    f.scale_weights(0.5);
    let after = f.eval(&x);
    assert!((after[0] - 0.5 * before[0]).abs() < 1e-14);
    let last = f.atom(29).to_vec();
    f.swap_remove(3);
    assert_eq!(f.len(), 29);
    assert_eq!(f.atom(3), &last[..]);
}

#[test]
fn bad_parameters_are_errors() {
    assert!(matches!(
        Gaussian::new([1.0, 0.0]),
        Err(Error::InvalidBandwidth { index: 1, .. })
    ));
    assert!(matches!(
        Gaussian::new([f64::NAN]),
        Err(Error::InvalidBandwidth { index: 0, .. })
    ));
    assert!(matches!(
        Gaussian::new([-1.0]),
        Err(Error::InvalidBandwidth { .. })
    ));
    assert!(matches!(
        Gaussian::new([1e-200]),
        Err(Error::InvalidBandwidth { .. })
    ));
    assert!(matches!(
        Gaussian::new(Vec::<f64>::new()),
        Err(Error::ZeroDimension)
    ));
    let mut f = Expansion::new(Gaussian::isotropic(2, 1.0).unwrap(), 1).unwrap();
    assert!(matches!(
        f.try_push(&[1.0], &[1.0]),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        f.try_push(&[1.0, 2.0], &[f64::INFINITY]),
        Err(Error::NonFinite { .. })
    ));
    assert!(Expansion::new(Gaussian::isotropic(2, 1.0).unwrap(), 0).is_err());
}

#[test]
#[should_panic(expected = "query has the wrong dimension")]
fn a_shape_mistake_in_the_hot_path_panics_with_a_message() {
    let f = random_expansion(1, 3, 2, 1, 1.0, 1.0);
    let mut out = [0.0];
    f.eval_into(&[1.0, 2.0, 3.0], &mut out);
}

#[test]
fn autotraits() {
    fn check<T: Send + Sync>() {}
    check::<Expansion>();
    check::<rkhs::SparseExpansion>();
    check::<Gaussian>();
}
