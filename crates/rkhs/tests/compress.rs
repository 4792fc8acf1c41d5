//! `SparseExpansion::compress` and `interpolate` against `from_expansion` + `prune` and a
//! dense solve.

mod common;

use common::*;
use faer::Mat;
use faer::linalg::solvers::Solve;
use proptest::prelude::*;
use rkhs::{Expansion, Gaussian, KompParams, SparseExpansion};

fn params() -> KompParams {
    KompParams::default().jitter(1e-6)
}

/// The weights of `s` by atom id.
fn by_id(s: &SparseExpansion) -> Vec<(u64, Vec<f64>)> {
    let mut v: Vec<(u64, Vec<f64>)> = (0..s.len())
        .map(|i| (s.atom_id(i), s.weight(i).to_vec()))
        .collect();
    v.sort_by_key(|(id, _)| *id);
    v
}

fn max_abs_diff(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    let mut d: f64 = 0.0;
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            d = d.max((a[(i, j)] - b[(i, j)]).abs());
        }
    }
    d
}

fn check_against_two_calls(f: Expansion, eps: f64) -> usize {
    let mut reference = SparseExpansion::from_expansion(f.clone(), params()).unwrap();
    let want = reference.prune(eps);
    let (got_s, got) = SparseExpansion::compress(f, params(), eps).unwrap();
    assert_eq!(got.removed, want.removed, "number of removals");
    assert_eq!(got.kept_new, want.kept_new, "kept_new");
    assert!(
        (got.error_sq - want.error_sq).abs() <= 1e-9 * (1.0 + want.error_sq.abs()),
        "error_sq {} against {}",
        got.error_sq,
        want.error_sq
    );
    assert_eq!(
        got_s.last_removed(),
        reference.last_removed(),
        "removal order"
    );
    let (a, b) = (by_id(&got_s), by_id(&reference));
    assert_eq!(
        a.iter().map(|x| x.0).collect::<Vec<_>>(),
        b.iter().map(|x| x.0).collect::<Vec<_>>(),
        "kept ids"
    );
    for ((id, wa), (_, wb)) in a.iter().zip(&b) {
        for (x, y) in wa.iter().zip(wb) {
            assert!(
                (x - y).abs() <= 1e-7 * (1.0 + y.abs()),
                "weight of atom {id}: {x} against {y}"
            );
        }
    }
    // Kept atoms stay in their order; the inverse is deferred.
    assert!(!got_s.has_inverse() || got_s.is_empty());
    let ids = got_s.atom_ids();
    assert!(ids.windows(2).all(|w| w[0] < w[1]), "kept order {ids:?}");
    let fresh = got_s.fresh_inverse_gram().unwrap();
    let kept = got_s.inverse_gram();
    let scale = fresh.norm_max().max(1.0);
    assert!(
        max_abs_diff(&fresh, &kept) <= 1e-8 * scale,
        "inverse off by {} (scale {scale})",
        max_abs_diff(&fresh, &kept)
    );
    got.removed
}

#[test]
fn compress_matches_from_expansion_then_prune() {
    for (seed, eps) in [(1, 0.0), (2, 0.05), (3, 0.5), (4, 5.0), (5, 1e9)] {
        check_against_two_calls(random_expansion(seed, 60, 3, 2, 0.8, 2.0), eps);
    }
    // More removals than one batch of columns.
    let removed = check_against_two_calls(random_expansion(6, 300, 2, 1, 0.8, 3.0), 20.0);
    assert!(removed > 130, "{removed} removed");
}

#[test]
fn compress_keeps_an_empty_or_single_atom_model() {
    let k = Gaussian::isotropic(2, 1.0).unwrap();
    let (s, r) =
        SparseExpansion::compress(Expansion::new(k.clone(), 1).unwrap(), params(), 1.0).unwrap();
    assert_eq!((s.len(), r.removed, r.kept_new), (0, 0, false));
    let mut f = Expansion::new(k, 1).unwrap();
    f.push(&[0.0, 0.0], &[0.1]);
    let (s, r) = SparseExpansion::compress(f.clone(), params(), 1.0).unwrap();
    assert_eq!((s.len(), r.removed), (0, 1), "a cheap single atom goes");
    let (s, r) = SparseExpansion::compress(f, params(), 0.0).unwrap();
    assert_eq!((s.len(), r.removed, r.kept_new), (1, 0, true));
}

#[test]
fn the_compressed_expansion_trains_on_like_any_other() {
    let f = random_expansion(7, 40, 2, 1, 0.7, 2.0);
    let (mut s, _) = SparseExpansion::compress(f.clone(), params(), 0.3).unwrap();
    let mut r = SparseExpansion::from_expansion(f, params()).unwrap();
    r.prune(0.3);
    for t in 0..30 {
        let x = [(t as f64 * 0.37).sin() * 2.0, (t as f64 * 0.11).cos() * 2.0];
        let a = s.append_and_prune(&x, &[0.2], 0.05);
        let b = r.append_and_prune(&x, &[0.2], 0.05);
        assert_eq!(a.removed, b.removed, "step {t}");
    }
    let fresh = s.fresh_inverse_gram().unwrap();
    assert!(max_abs_diff(&fresh, &s.inverse_gram()) <= 1e-7 * fresh.norm_max().max(1.0));
}

#[test]
fn compress_rejects_a_bad_budget() {
    let f = random_expansion(8, 5, 2, 1, 1.0, 1.0);
    for eps in [-1.0, f64::NAN] {
        let e = SparseExpansion::compress(f.clone(), params(), eps).unwrap_err();
        assert!(e.to_string().contains("eps"), "{e}");
    }
}

fn atoms_matrix(f: &Expansion) -> Mat<f64> {
    Mat::from_fn(f.len(), f.dim(), |i, j| f.atom(i)[j])
}

#[test]
fn interpolate_solves_the_ridged_system_then_compresses() {
    let f = random_expansion(9, 50, 3, 2, 0.9, 2.0);
    let atoms = atoms_matrix(&f);
    let y = Mat::from_fn(f.len(), 2, |i, j| (i as f64 * 0.3 + j as f64).sin());
    let interpolate = |ridge: f64, eps: f64| {
        SparseExpansion::interpolate(
            f.kernel().clone(),
            atoms.as_ref(),
            y.as_ref(),
            ridge,
            params(),
            eps,
        )
        .unwrap()
    };
    for ridge in [1e-6, 1e-3] {
        let (s, r) = interpolate(ridge, 0.0);
        assert_eq!(r.removed, 0, "eps 0 keeps every atom of distinct points");
        let mut g = f.gram();
        for i in 0..f.len() {
            g[(i, i)] += ridge;
        }
        let w = g.llt(faer::Side::Lower).unwrap().solve(&y);
        let got = Mat::from_fn(s.len(), 2, |i, j| s.weight(i)[j]);
        assert!(
            max_abs_diff(&w, &got) <= 1e-8 * w.norm_max().max(1.0),
            "ridge {ridge}"
        );
        // The inverse is for the jitter, whatever the ridge.
        let fresh = s.fresh_inverse_gram().unwrap();
        assert!(max_abs_diff(&fresh, &s.inverse_gram()) <= 1e-8 * fresh.norm_max());
    }
    // With a budget it is the compression of the interpolant.
    let (s, _) = interpolate(1e-6, 0.2);
    let mut exact = f.clone();
    let (full, _) = interpolate(1e-6, 0.0);
    exact.weights_mut().copy_from_slice(full.weights());
    let (c, _) = SparseExpansion::compress(exact, params(), 0.2).unwrap();
    assert_eq!(s.atom_ids(), c.atom_ids());
    assert!(s.len() < f.len(), "a budget of 0.2 removes something");
}

#[test]
fn interpolate_rejects_bad_input() {
    let f = random_expansion(10, 4, 2, 1, 1.0, 1.0);
    let atoms = atoms_matrix(&f);
    let k = f.kernel().clone();
    let y = Mat::<f64>::zeros(3, 1);
    let e = SparseExpansion::interpolate(k.clone(), atoms.as_ref(), y.as_ref(), 0.0, params(), 0.0)
        .unwrap_err();
    assert!(
        e.to_string().contains("3 rows of targets for 4 atoms"),
        "{e}"
    );
    let y = Mat::<f64>::zeros(4, 1);
    for ridge in [-1.0, f64::NAN, f64::INFINITY] {
        let e = SparseExpansion::interpolate(
            k.clone(),
            atoms.as_ref(),
            y.as_ref(),
            ridge,
            params(),
            0.0,
        )
        .unwrap_err();
        assert!(e.to_string().contains("ridge"), "{e}");
    }
    // Two identical atoms and no ridge: K is singular.
    let twice = Mat::from_fn(2, 2, |_, j| j as f64);
    let e = SparseExpansion::interpolate(
        k,
        twice.as_ref(),
        Mat::<f64>::zeros(2, 1).as_ref(),
        0.0,
        params(),
        0.0,
    )
    .unwrap_err();
    assert!(e.to_string().contains("positive definite"), "{e}");
}

#[test]
fn compress_gives_the_same_bits_on_one_and_two_threads() {
    // Large enough for faer to split the factorisation and the inverse between threads.
    let f = random_expansion(11, 1000, 3, 2, 0.5, 3.0);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let (s, r) = SparseExpansion::compress(f.clone(), params(), 0.5).unwrap();
            let bits: Vec<u64> = s
                .weights()
                .iter()
                .chain(s.inverse_gram().col_as_slice(0))
                .map(|v| v.to_bits())
                .collect();
            (s.atom_ids().to_vec(), r.removed, r.error_sq.to_bits(), bits)
        })
    };
    let (one, two) = (run(1), run(2));
    assert!(
        one.1 > 0 && one.1 < 1000,
        "some atoms go, some stay: {}",
        one.1
    );
    assert_eq!(one, two);
}

#[test]
fn a_deferred_expansion_matches_an_eager_one() {
    let f = random_expansion(12, 50, 2, 2, 0.7, 2.0);
    let mut lazy = SparseExpansion::deferred(f.clone(), params()).unwrap();
    assert!(!lazy.has_inverse());
    let mut eager = SparseExpansion::from_expansion(f, params()).unwrap();
    // Read-only uses compute a temporary inverse and leave it deferred.
    assert_eq!(lazy.removal_costs().len(), 50);
    for (a, b) in lazy.removal_costs().iter().zip(eager.removal_costs()) {
        assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{a} against {b}");
    }
    assert!(!lazy.has_inverse());
    for t in 0..20 {
        let x = [(t as f64 * 0.7).sin() * 2.0, (t as f64 * 0.3).cos() * 2.0];
        let a = lazy.append_and_prune(&x, &[0.1, -0.2], 0.05);
        let b = eager.append_and_prune(&x, &[0.1, -0.2], 0.05);
        assert_eq!((a.removed, a.kept_new), (b.removed, b.kept_new), "step {t}");
        assert!(lazy.has_inverse());
    }
    assert_eq!(lazy.weights(), eager.weights());
    // An empty expansion has nothing to defer.
    let empty = Expansion::new(Gaussian::isotropic(2, 1.0).unwrap(), 1).unwrap();
    assert!(
        SparseExpansion::deferred(empty, params())
            .unwrap()
            .has_inverse()
    );
}

#[test]
fn a_deferred_expansion_of_repeated_atoms_prunes_them_instead_of_failing() {
    let k = Gaussian::isotropic(2, 1.0).unwrap();
    let mut f = Expansion::new(k, 1).unwrap();
    for i in 0..30 {
        // Every atom three times: K + jitter I is singular to working precision at jitter
        // 1e-300, which `from_expansion` reports as an error.
        let x = [(i / 3) as f64 * 0.5, 0.0];
        f.push(&x, &[1.0]);
    }
    let tiny = KompParams::default().jitter(1e-300);
    assert!(SparseExpansion::from_expansion(f.clone(), tiny).is_err());
    let mut s = SparseExpansion::deferred(f, tiny).unwrap();
    let r = s.prune(1e-6);
    assert_eq!(
        s.len(),
        10,
        "one copy of each atom is left ({} removed)",
        r.removed
    );
    assert!(
        s.weights()
            .iter()
            .all(|w| w.is_finite() && (w - 3.0).abs() < 1e-6)
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn compress_agrees_with_the_two_calls(seed in 0u64..1000, n in 1usize..40, eps in 0.0f64..3.0) {
        check_against_two_calls(random_expansion(seed, n, 2, 1, 0.6, 1.5), eps);
    }
}
