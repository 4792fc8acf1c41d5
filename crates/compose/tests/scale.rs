//! Composition at scale: coinciding atoms merged, the blocked solve, the memory bound,
//! progress and cancelling.

use compose::{
    ComposeOptions, Error, Method, Progress, Shares, Solve, Stage, compose, compose_observed,
    exact_memory,
};
use knaf::{Controller, Density, Knaf};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rkhs::{Expansion, Gaussian, KompParams, SparseExpansion};

mod common;
use common::policy;

/// `p` with every atom (of its model and of its density) moved by `delta` on each coordinate.
fn shifted(p: &Knaf, delta: f64) -> Knaf {
    let moved = |e: &Expansion<Gaussian>| {
        let mut out = Expansion::new(e.kernel().clone(), e.outputs()).unwrap();
        for (atom, w) in e.iter() {
            let a: Vec<f64> = atom.iter().map(|x| x + delta).collect();
            out.push(&a, w);
        }
        SparseExpansion::from_expansion(out, KompParams::default()).unwrap()
    };
    let d = p.density();
    let density = Density::from_expansion(moved(d.expansion()), d.tolerance(), d.mass()).unwrap();
    p.clone()
        .with_expansion(moved(p.expansion()))
        .unwrap()
        .with_density(density)
}

fn action(p: &Knaf, s: &[f64]) -> f64 {
    let mut a = [0.0];
    p.act(s, &mut a);
    a[0]
}

fn states(seed: u64, count: usize) -> Vec<Vec<f64>> {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| (0..3).map(|_| r.random_range(-1.0..1.0)).collect())
        .collect()
}

/// 30 copies of a policy compose into it: its atoms once (not 30 times over, whose Gram
/// matrix no ridge as small as the default can make positive definite), its actions, and its
/// density's atoms with the weights and mass of all 30.
#[test]
fn copies_of_one_policy_compose_into_that_policy() {
    let p = policy(0.0, 0.1, 1);
    let one = compose(&[&p], &ComposeOptions::default()).unwrap();
    let c = compose(&vec![&p; 30], &ComposeOptions::default()).unwrap();
    assert_eq!(c.model_order(), one.model_order());
    for s in states(2, 200)
        .iter()
        .map(Vec::as_slice)
        .chain(p.expansion().iter().map(|(a, _)| a))
    {
        // Composing one policy gives it back within the KOMP budget; 30 copies give that.
        let (want, got) = (action(&one, s), action(&c, s));
        assert!((want - got).abs() <= 1e-12, "{got} against {want} at {s:?}");
    }
    assert_eq!(c.density().len(), p.density().len());
    assert!((c.density().mass() - 30.0 * p.density().mass()).abs() <= 1e-9 * c.density().mass());
    for s in states(3, 50) {
        let (want, got) = (30.0 * p.density().value(&s), c.density().value(&s));
        assert!(
            (want - got).abs() <= 1e-9 * (1.0 + want),
            "{got} against {want}"
        );
    }
}

/// Atoms closer than the merge tolerance are merged, farther ones are kept apart, and merge 0
/// merges only identical atoms.
#[test]
fn near_identical_atoms_merge_and_distinct_ones_do_not() {
    let p = policy(0.0, 0.1, 1);
    let n = p.density().len();
    let density_atoms = |delta: f64, merge: f64| {
        let q = shifted(&p, delta);
        let opts = ComposeOptions::default().merge(merge);
        compose(&[&p, &q], &opts).unwrap().density().len()
    };
    // 1e-7 on each of 3 coordinates at bandwidth 0.5: similarity 1 - 6e-14.
    assert_eq!(density_atoms(1e-7, 1e-9), n);
    assert_eq!(density_atoms(1e-7, 0.0), 2 * n);
    // 1e-3: similarity 1 - 6e-6, beyond the default tolerance but within 1e-4.
    assert_eq!(density_atoms(1e-3, 1e-9), 2 * n);
    assert_eq!(density_atoms(1e-3, 1e-4), n);
    assert_eq!(density_atoms(0.0, 0.0), n);
    for bad in [-1e-9, 1.0, f64::NAN] {
        let opts = ComposeOptions::default().merge(bad);
        assert!(matches!(
            compose(&[&p], &opts),
            Err(Error::InvalidMerge { .. })
        ));
    }
}

fn four() -> Vec<Knaf> {
    [(-1.0, 0.2), (-0.3, -0.1), (0.4, 0.25), (1.1, -0.2)]
        .iter()
        .enumerate()
        .map(|(i, &(c, pref))| policy(c, pref, 10 + i as u64))
        .collect()
}

/// The blend's target at `s`: sum_i g_i(s) pi_i(s) (unclipped).
fn blend(refs: &[&Knaf], s: &[f64]) -> f64 {
    let g = Shares::default().at(refs, s);
    refs.iter()
        .zip(&g)
        .map(|(p, g)| g * p.expansion().eval(s)[1])
        .sum()
}

/// The blocked solve with every policy a block: near the blend at every pooled atom; with one
/// block, the exact solve.
#[test]
fn the_blocked_solve_fits_the_blend_and_one_block_is_exact() {
    let policies = four();
    let refs: Vec<&Knaf> = policies.iter().collect();
    let sizes: Vec<usize> = policies.iter().map(Knaf::model_order).collect();
    let largest = *sizes.iter().max().unwrap();
    let blocked = ComposeOptions::default().solve(Solve::Blocked { atoms: largest });
    let c = compose(&refs, &blocked).unwrap();
    let atoms: Vec<&[f64]> = policies
        .iter()
        .flat_map(|p| p.expansion().iter().map(|(a, _)| a))
        .collect();
    let gap = |c: &Knaf| {
        atoms
            .iter()
            .map(|s| (c.expansion().eval(s)[1] - blend(&refs, s)).abs())
            .sum::<f64>()
            / atoms.len() as f64
    };
    // The policies' actions span 0.6. Measured: blocked 5.0e-5 (a single sweep 5.9e-5),
    // exact (after its KOMP compression) 1.3e-5; blocks each fitted to the blend on their own,
    // without the other blocks' part of the residual, 4.2e-4.
    let blocked_gap = gap(&c);
    assert!(blocked_gap <= 2e-4, "blocked: mean gap {blocked_gap}");
    let exact = compose(&refs, &ComposeOptions::default().solve(Solve::Exact)).unwrap();
    assert!(gap(&exact) <= 1e-4, "exact: mean gap {}", gap(&exact));

    let total: usize = sizes.iter().sum();
    let one_block = ComposeOptions::default().solve(Solve::Blocked { atoms: total });
    let c1 = compose(&refs, &one_block).unwrap();
    for s in states(7, 100) {
        let (want, got) = (exact.expansion().eval(&s), c1.expansion().eval(&s));
        for (w, g) in want.iter().zip(&got) {
            assert!((w - g).abs() <= 1e-6 * (1.0 + w.abs()), "{g} against {w}");
        }
    }

    let others = [Method::LeastSquares, Method::sequential()];
    for method in others {
        let opts = ComposeOptions::default()
            .method(method)
            .solve(Solve::blocked());
        assert!(matches!(
            compose(&refs, &opts),
            Err(Error::BlockedNeedsBlend)
        ));
    }
    let zero = ComposeOptions::default().solve(Solve::Blocked { atoms: 0 });
    assert!(matches!(compose(&refs, &zero), Err(Error::InvalidBlock)));
}

/// The blocked solve gives the same bytes on any number of threads.
#[test]
fn the_blocked_solve_is_the_same_on_any_number_of_threads() {
    let policies = four();
    let refs: Vec<&Knaf> = policies.iter().collect();
    let opts = ComposeOptions::default().solve(Solve::Blocked { atoms: 1 });
    let enc = |m: &Knaf| rkhs::file::encode(knaf::POLICY_KIND, 1, m).unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| compose(&refs, &opts).unwrap())
    };
    let one = enc(&run(1));
    assert!(one == enc(&run(2)));
    assert!(one == enc(&run(3)));
}

/// A solve beyond the memory limit is an error before it allocates; the default solve goes
/// blocked instead, within the limit.
#[test]
fn a_solve_beyond_the_memory_limit_is_refused_up_front() {
    let policies = four();
    let refs: Vec<&Knaf> = policies.iter().collect();
    let n: usize = policies.iter().map(Knaf::model_order).sum();
    let limit = exact_memory(n) - 1;
    let exact = ComposeOptions::default()
        .solve(Solve::Exact)
        .memory_limit(limit);
    match compose(&refs, &exact) {
        Err(e @ Error::TooLarge { .. }) => {
            let Error::TooLarge {
                atoms,
                bytes,
                blocked,
                ..
            } = e
            else {
                unreachable!()
            };
            assert_eq!((atoms, bytes, blocked), (n, exact_memory(n), false));
            let text = e.to_string();
            assert!(
                text.contains("exact solve") && text.contains("MiB"),
                "{text}"
            );
        }
        other => panic!("expected TooLarge, got {other:?}"),
    }
    let auto = ComposeOptions::default().memory_limit(limit);
    let c = compose(&refs, &auto).unwrap();
    let exact = compose(&refs, &ComposeOptions::default()).unwrap();
    assert!(
        c.expansion().weights() != exact.expansion().weights(),
        "went blocked"
    );
    // The least-squares baseline has no blocked solve: refused too.
    let ls = auto.method(Method::LeastSquares);
    assert!(matches!(compose(&refs, &ls), Err(Error::TooLarge { .. })));
    // A block beyond the limit.
    let tiny = ComposeOptions::default().memory_limit(1000);
    assert!(matches!(
        compose(&refs, &tiny),
        Err(Error::TooLarge { blocked: true, .. })
    ));
}

/// Progress comes stage by stage, within its totals, and the observer can stop the work.
#[test]
fn progress_is_reported_and_the_observer_can_cancel() {
    let policies = four();
    let refs: Vec<&Knaf> = policies.iter().collect();
    let weights = vec![1.0; refs.len()];
    for solve in [Solve::Exact, Solve::Blocked { atoms: 1 }] {
        let opts = ComposeOptions::default().solve(solve);
        let mut seen: Vec<Progress> = Vec::new();
        compose_observed(&refs, &opts, &weights, &mut |p| {
            seen.push(*p);
            true
        })
        .unwrap();
        assert_eq!(
            seen.first().map(|p| p.stage),
            Some(Stage::Targets),
            "{solve:?}"
        );
        assert!(seen.iter().any(|p| p.stage == Stage::Solve), "{solve:?}");
        assert!(seen.iter().all(|p| p.done <= p.total));
        let first_solve = seen.iter().position(|p| p.stage == Stage::Solve).unwrap();
        assert!(seen[first_solve..].iter().all(|p| p.stage == Stage::Solve));
        for stop in [Stage::Targets, Stage::Solve] {
            let r = compose_observed(&refs, &opts, &weights, &mut |p| p.stage != stop);
            assert!(matches!(r, Err(Error::Cancelled)), "{solve:?} at {stop:?}");
        }
    }
}
