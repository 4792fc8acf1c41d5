//! KOMP against naive references: the error bound, the exact projection, the removed set, and
//! the drift of the incrementally maintained inverse Gram matrix.

mod common;

use common::*;
use faer::Mat;
use proptest::prelude::*;
use rand::Rng;
use rkhs::{Expansion, Kernel, KompParams, SparseExpansion};

const JITTER: f64 = 1e-9;

fn params() -> KompParams {
    KompParams::default().jitter(JITTER).refresh_interval(None)
}

/// The G-projection of `f` onto the atoms of `pruned`: weights G_rr^{-1} G_r,all w.
fn projection(f: &Expansion, pruned: &Expansion) -> Mat<f64> {
    let all = atoms_of(f);
    let kept = atoms_of(pruned);
    let mut g_rr = cross_gram(f.kernel(), &kept, &kept);
    for i in 0..kept.len() {
        g_rr[(i, i)] += JITTER;
    }
    let mut g_ra = cross_gram(f.kernel(), &kept, &all);
    // The jitter sits on the diagonal of G: where a kept atom is the same atom of f.
    for (i, a) in kept.iter().enumerate() {
        if let Some(j) = all.iter().position(|b| b == a) {
            g_ra[(i, j)] += JITTER;
        }
    }
    let rhs = &g_ra * weights_of(f);
    spd_inverse(&g_rr) * rhs
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn pruning_error_is_within_budget_and_weights_are_the_projection(
        seed in 0u64..1_000_000,
        n in 1usize..40,
        d in 1usize..4,
        m in 1usize..4,
        sigma in 0.3f64..2.0,
        eps in 0.0f64..3.0,
    ) {
        let f = random_expansion(seed, n, d, m, sigma, 2.0);
        let mut s = SparseExpansion::from_expansion(f.clone(), params()).unwrap();
        let report = s.prune(eps);
        let pruned = s.expansion().clone();
        prop_assert_eq!(report.removed, n - pruned.len());
        prop_assert!(report.error_sq <= eps);

        // The true squared distance, from a fresh Gram matrix without jitter, is within eps.
        let dist = distance_sq(&f, &pruned);
        let tol = 1e-8 * (1.0 + f.norm_sq());
        prop_assert!(dist <= eps + tol, "distance {} > eps {}", dist, eps);
        // And it matches the accumulated cost (up to the jitter's effect).
        prop_assert!((dist - report.error_sq).abs() <= 1e-6 * (1.0 + f.norm_sq()),
            "distance {} vs reported {}", dist, report.error_sq);

        // The remaining weights are the exact G-projection of the original function.
        if !pruned.is_empty() {
            let p = projection(&f, &pruned);
            let w = weights_of(&pruned);
            let err = max_abs_diff(&p, &w);
            prop_assert!(err <= 1e-6 * (1.0 + frobenius(&p)), "projection error {}", err);
        }
    }

    #[test]
    fn removed_atoms_match_the_naive_reference(
        seed in 0u64..1_000_000,
        n in 1usize..30,
        d in 1usize..4,
        m in 1usize..3,
        eps in 0.0f64..4.0,
    ) {
        let f = random_expansion(seed, n, d, m, 0.8, 2.0);
        let mut reference = f.clone();
        let (removed_ref, spent_ref) = naive_prune(&mut reference, eps, JITTER);
        let mut s = SparseExpansion::from_expansion(f, params()).unwrap();
        let report = s.prune(eps);
        prop_assert_eq!(report.removed, removed_ref.len());
        prop_assert!((report.error_sq - spent_ref).abs() <= 1e-6 * (1.0 + spent_ref),
            "spent {} vs naive {}", report.error_sq, spent_ref);
        // Same atoms left, in the same slots.
        prop_assert_eq!(atoms_of(s.expansion()), atoms_of(&reference));
        // Tolerance: in one dimension the Gram matrix of 30 atoms is badly conditioned and the
        // two computations round differently.
        let w_ref = weights_of(&reference);
        let err = max_abs_diff(&weights_of(s.expansion()), &w_ref);
        prop_assert!(err < 1e-6 * (1.0 + frobenius(&w_ref)), "weights differ by {}", err);
    }

    #[test]
    fn append_and_prune_matches_push_then_naive_prune(
        seed in 0u64..1_000_000,
        n in 0usize..25,
        m in 1usize..3,
        eps in 0.0f64..2.0,
        near in proptest::bool::ANY,
    ) {
        let d = 3;
        let f = random_expansion(seed, n, d, m, 0.8, 2.0);
        let mut r = rng(seed ^ 0xabc);
        // The new atom: anywhere, or next to an existing atom (the common, cheap case).
        let x: Vec<f64> = if near && n > 0 {
            f.atom(r.random_range(0..n)).iter().map(|v| v + r.random_range(-0.01..0.01)).collect()
        } else {
            (0..d).map(|_| r.random_range(-2.0..2.0)).collect()
        };
        let w: Vec<f64> = (0..m).map(|_| r.random_range(-1.0..1.0)).collect();

        let mut s = SparseExpansion::from_expansion(f.clone(), params()).unwrap();
        let report = s.append_and_prune(&x, &w, eps);

        let mut reference = f.clone();
        reference.push(&x, &w);
        let (removed_ref, _) = naive_prune(&mut reference, eps, JITTER);
        prop_assert_eq!(report.removed, removed_ref.len());
        prop_assert_eq!(report.kept_new, !removed_ref.contains(&x));
        // The same set of atoms remains (slot order may differ when the new atom is dropped
        // first: the fast path never puts it in a slot).
        let mut a = atoms_of(s.expansion());
        let mut b = atoms_of(&reference);
        a.sort_by(|p, q| p.partial_cmp(q).unwrap());
        b.sort_by(|p, q| p.partial_cmp(q).unwrap());
        prop_assert_eq!(a, b);
        // And the functions agree.
        let dist = distance_sq(s.expansion(), &reference);
        prop_assert!(dist <= 1e-10 * (1.0 + reference.norm_sq()), "functions differ: {}", dist);
    }
}

/// 10^4 random append-and-prune steps with the refresh switched off: the incrementally updated
/// inverse agrees with a fresh one to 1e-6 relative (Frobenius norm).
#[test]
fn incremental_inverse_tracks_a_fresh_one_over_ten_thousand_steps() {
    let d = 5;
    let kernel = rkhs::Gaussian::isotropic(d, 0.75).unwrap();
    let mut s = SparseExpansion::new(kernel, 3, params()).unwrap();
    let mut r = rng(7);
    let mut max_len = 0;
    let mut kept = 0;
    for t in 0..10_000 {
        let x: Vec<f64> = (0..d).map(|_| r.random_range(0.0..3.0)).collect();
        let scale = if t % 3 == 0 { 2.0 } else { 0.3 };
        let w: Vec<f64> = (0..3).map(|_| scale * r.random_range(-1.0..1.0)).collect();
        s.scale_weights(1.0 - 1e-6);
        let report = s.append_and_prune(&x, &w, 0.5);
        kept += usize::from(report.kept_new);
        max_len = max_len.max(s.len());
    }
    assert!(
        s.len() > 20,
        "the test should keep a sizeable dictionary, got {}",
        s.len()
    );
    assert!(
        kept > 100,
        "the test should exercise the keep path, kept {kept}"
    );
    let inc = s.inverse_gram();
    let fresh = s.fresh_inverse_gram().unwrap();
    let rel = frobenius(&(&inc - &fresh)) / frobenius(&fresh);
    assert!(
        rel < 1e-6,
        "relative drift {rel:e} after 10^4 steps (N = {}, max {max_len})",
        s.len()
    );
}

#[test]
fn refresh_restores_a_fresh_inverse() {
    let f = random_expansion(3, 60, 4, 2, 0.7, 2.0);
    let mut s = SparseExpansion::from_expansion(f, KompParams::default()).unwrap();
    s.prune(1.0);
    s.refresh().unwrap();
    let rel = frobenius(&(&s.inverse_gram() - &s.fresh_inverse_gram().unwrap()))
        / frobenius(&s.fresh_inverse_gram().unwrap());
    assert!(rel < 1e-12, "{rel:e}");
}

#[test]
fn empty_and_single_atom_models() {
    let kernel = rkhs::Gaussian::isotropic(2, 1.0).unwrap();
    let mut s = SparseExpansion::new(kernel, 2, KompParams::default()).unwrap();
    assert_eq!(s.prune(10.0).removed, 0);
    assert_eq!(s.eval(&[0.0, 0.0]), vec![0.0, 0.0]);
    // A weight of squared norm 0.25 <= eps is dropped at once: f stays 0.
    let r = s.append_and_prune(&[0.0, 0.0], &[0.3, 0.4], 0.25 + 1e-6);
    assert_eq!((r.removed, r.kept_new, s.len()), (1, false, 0));
    // A larger one is kept.
    let r = s.append_and_prune(&[0.0, 0.0], &[3.0, 4.0], 1.0);
    assert_eq!((r.removed, r.kept_new, s.len()), (0, true, 1));
    let v = s.eval(&[0.0, 0.0]);
    assert!((v[0] - 3.0).abs() < 1e-12 && (v[1] - 4.0).abs() < 1e-12);
    // Pruning the only atom costs its squared norm (times 1 + jitter).
    assert_eq!(s.prune(24.0).removed, 0);
    let r = s.prune(25.1);
    assert_eq!((r.removed, s.len()), (1, 0));
    assert!((r.error_sq - 25.0).abs() < 1e-6);
}

#[test]
fn duplicate_atoms_are_absorbed_without_breaking_the_inverse() {
    let kernel = rkhs::Gaussian::isotropic(3, 0.5).unwrap();
    let mut s = SparseExpansion::new(kernel, 1, KompParams::default()).unwrap();
    let x = [0.1, 0.2, 0.3];
    s.append_and_prune(&x, &[1.0], 0.01);
    for i in 0..50 {
        // Exact duplicates and near-duplicates (1e-7 apart).
        let y = [0.1 + 1e-7 * f64::from(i % 3), 0.2, 0.3];
        s.append_and_prune(&y, &[1.0], 0.01);
        // Either copy may go (their costs tie), but only one stays.
        assert_eq!(s.len(), 1, "a duplicate at step {i} should be absorbed");
    }
    assert_eq!(s.len(), 1);
    // All the mass went onto the one atom.
    assert!((s.eval(&x)[0] - 51.0).abs() < 1e-4, "{}", s.eval(&x)[0]);
    // Even with a budget of zero, near-duplicates keep the inverse finite and usable.
    let kernel = rkhs::Gaussian::isotropic(1, 1.0).unwrap();
    let mut z = SparseExpansion::new(kernel, 1, KompParams::default()).unwrap();
    for i in 0..20 {
        z.append_and_prune(&[1e-6 * f64::from(i)], &[1.0], 0.0);
    }
    assert!(
        z.inverse_gram()
            .col_iter()
            .all(|c| c.iter().all(|v| v.is_finite()))
    );
    assert!(z.eval(&[0.0])[0].is_finite());
}

#[test]
fn automatic_refreshes_are_counted_by_cause() {
    let kernel = rkhs::Gaussian::isotropic(1, 1.0).unwrap();
    // Well-separated atoms, no interval: nothing refreshes.
    let mut f = SparseExpansion::new(kernel.clone(), 1, params()).unwrap();
    for i in 0..10 {
        f.append_and_prune(&[3.0 * f64::from(i)], &[1.0], 0.0);
    }
    assert_eq!(f.refreshes(), rkhs::Refreshes::default());
    // A kept near-duplicate (1e-4 apart: Schur complement about 1e-8) refreshes once, and an
    // explicit refresh is not counted.
    f.append_and_prune(&[1e-4], &[1.0], 0.0);
    assert_eq!(f.len(), 11);
    f.refresh().unwrap();
    assert_eq!(
        (f.refreshes().near_duplicate, f.refreshes().interval),
        (1, 0)
    );
    // An interval of 1: a refresh once the changes since the last one reach the order (at
    // least 16). Appending only, that is at order 16, and then never again within 40 atoms
    // (the order stays ahead of the count).
    let mut g = SparseExpansion::new(kernel, 1, params().refresh_interval(Some(1))).unwrap();
    for i in 0..40 {
        g.append_and_prune(&[3.0 * f64::from(i)], &[1.0], 0.0);
    }
    assert_eq!(
        (g.refreshes().near_duplicate, g.refreshes().interval),
        (0, 1)
    );
    // A clone carries the counts.
    assert_eq!(g.clone().refreshes(), g.refreshes());
}

#[test]
fn tiny_and_huge_bandwidths() {
    for sigma in [1e-6, 1e6] {
        let kernel = rkhs::Gaussian::isotropic(2, sigma).unwrap();
        let mut s = SparseExpansion::new(kernel, 1, KompParams::default()).unwrap();
        let mut r = rng(11);
        for _ in 0..200 {
            let x = [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)];
            s.append_and_prune(&x, &[r.random_range(-1.0..1.0)], 0.5);
        }
        let v = s.eval(&[0.0, 0.0])[0];
        assert!(v.is_finite());
        if sigma > 1.0 {
            // Every atom is the same function: one atom is enough.
            assert!(s.len() <= 2, "huge bandwidth kept {} atoms", s.len());
        } else {
            // Atoms do not see each other: nothing is absorbed, so only atoms whose own weight
            // exceeds the budget survive, each with its weight unchanged.
            for (_, w) in s.iter() {
                assert!(w[0] * w[0] > 0.5 - 1e-9);
            }
        }
        assert!(s.kernel().similarity(&[0.0, 0.0], &[0.5, 0.5]).is_finite());
    }
}

/// The naive removal costs: ||w_j||^2 / V_jj with V a fresh dense inverse of K + jitter I.
fn naive_removal_costs(f: &Expansion, jitter: f64) -> Vec<f64> {
    let atoms = atoms_of(f);
    let mut g = cross_gram(f.kernel(), &atoms, &atoms);
    for i in 0..atoms.len() {
        g[(i, i)] += jitter;
    }
    let v = spd_inverse(&g);
    (0..f.len())
        .map(|j| f.weight(j).iter().map(|w| w * w).sum::<f64>() / v[(j, j)])
        .collect()
}

fn assert_costs_match(s: &SparseExpansion, what: &str) {
    let want = naive_removal_costs(s.expansion(), s.params().jitter);
    let mut got = vec![f64::NAN; s.len()];
    s.removal_costs_into(&mut got);
    assert_eq!(got, s.removal_costs(), "{what}: the two tiers differ");
    let scale = want.iter().fold(0.0f64, |a, &b| a.max(b));
    let tol = 1e-9 * (1.0 + s.len() as f64) * scale;
    for (j, (a, b)) in got.iter().zip(&want).enumerate() {
        assert!((a - b).abs() <= tol, "{what}: cost {j} is {a}, naive {b}");
    }
}

#[test]
fn removal_costs_match_the_naive_formula() {
    for (n, d) in [(0, 2), (1, 1), (10, 3), (60, 4), (200, 5)] {
        let f = random_expansion(n as u64 + 40, n, d, 2, 0.9, 2.0);
        let s = SparseExpansion::from_expansion(f, params()).unwrap();
        assert_costs_match(&s, &format!("fresh, n = {n}"));
    }
    // And from the incrementally maintained inverse, after appends and removals.
    let kernel = rkhs::Gaussian::isotropic(3, 0.6).unwrap();
    let mut s = SparseExpansion::new(kernel, 2, params()).unwrap();
    let mut r = rng(8);
    for _ in 0..500 {
        let x: Vec<f64> = (0..3).map(|_| r.random_range(-2.0..2.0)).collect();
        let w = [r.random_range(-1.0..1.0), r.random_range(-1.0..1.0)];
        s.append_and_prune(&x, &w, 0.05);
    }
    assert!(
        s.len() > 30,
        "the stream should keep atoms, kept {}",
        s.len()
    );
    assert_costs_match(&s, "incremental");
    // The prune takes the cheapest first.
    let costs = s.removal_costs();
    let (cheapest, &c) = costs
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .unwrap();
    let id = s.atom_id(cheapest);
    let report = s.prune(c);
    assert_eq!((report.removed, s.last_removed()), (1, &[id][..]));
    assert_eq!(report.error_sq, c);
}

#[test]
#[should_panic(expected = "removal cost output has the wrong length")]
fn removal_costs_into_checks_the_length() {
    let f = random_expansion(1, 5, 2, 1, 0.9, 2.0);
    let s = SparseExpansion::from_expansion(f, params()).unwrap();
    s.removal_costs_into(&mut [0.0; 4]);
}

/// `norm_sq` is the plain RKHS norm (no jitter); the budget and `error_sq` are in the
/// jittered Gram norm, which `jittered_norm_sq` gives. A large jitter makes the two differ.
#[test]
fn norm_sq_has_no_jitter_and_the_budget_has_it() {
    let jitter = 0.05;
    for (n, d, m) in [(1, 1, 1), (8, 2, 3), (40, 3, 2)] {
        let f = random_expansion(n as u64 + 7, n, d, m, 0.8, 2.0);
        let atoms = atoms_of(&f);
        let k = cross_gram(f.kernel(), &atoms, &atoms);
        let w = weights_of(&f);
        let plain = (w.transpose() * &k * &w).diagonal().column_vector().sum();
        let sum_w2: f64 = f.weights().iter().map(|v| v * v).sum();
        let jittered = plain + jitter * sum_w2;
        assert!(jittered - plain > 1e-3, "the test needs a visible jitter");
        let tol = 1e-12 * (1.0 + n as f64) * jittered;

        let mut s =
            SparseExpansion::from_expansion(f, KompParams::default().jitter(jitter)).unwrap();
        assert!(
            (s.norm_sq() - plain).abs() <= tol,
            "norm_sq {} vs {plain}",
            s.norm_sq()
        );
        assert!(
            (s.jittered_norm_sq() - jittered).abs() <= tol,
            "jittered_norm_sq {} vs {jittered}",
            s.jittered_norm_sq()
        );
        // Pruning everything moves f to 0 at a cost of its jittered norm, not its plain one.
        let report = s.prune(f64::MAX);
        assert_eq!(s.len(), 0);
        assert!(
            (report.error_sq - jittered).abs() <= 1e-9 * (1.0 + n as f64) * jittered,
            "n = {n}: error_sq {} vs jittered norm {jittered} (plain {plain})",
            report.error_sq
        );
    }
}
