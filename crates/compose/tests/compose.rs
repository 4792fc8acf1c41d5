//! Composition: identity on one policy, agreement where a policy dominates, determinism,
//! mismatch errors.

use compose::{ComposeOptions, Error, Method, Mixture, Resolution, Shares, Switching, compose};
use knaf::{Controller, Knaf};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rkhs::{Gaussian, Kernel};

/// rkhs's naive references (fresh Gram matrices): `distance_sq`.
#[path = "../../rkhs/tests/common/mod.rs"]
mod rkhs_common;

use rkhs_common::distance_sq;

mod common;
use common::policy;

/// The shares by their definition, written out for the tests: g_i ∝ rho_i(s) exp(V_i(s) / T)
/// with the dictionary proxy rho_i(s) = sum_n k(d_n, s) over policy i's own atoms.
fn reference_shares(policies: &[&Knaf], s: &[f64], t: f64) -> Vec<f64> {
    let k = policies[0].kernel();
    let raw: Vec<f64> = policies
        .iter()
        .map(|p| {
            let rho: f64 = p.expansion().iter().map(|(d, _)| k.similarity(d, s)).sum();
            let v = p.expansion().eval(s)[0];
            rho * if t.is_infinite() { 1.0 } else { (v / t).exp() }
        })
        .collect();
    let total: f64 = raw.iter().sum();
    raw.iter().map(|x| x / total).collect()
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

#[test]
fn composing_one_policy_returns_it_within_the_budget() {
    let p = policy(2.0, 0.2, 1);
    assert!(
        p.model_order() > 10,
        "the test policy should have a real dictionary: {}",
        p.model_order()
    );
    for method in [
        Method::default(),
        Method::sequential(),
        Method::LeastSquares,
    ] {
        let eps = 0.5;
        let c = compose(&[&p], &ComposeOptions::default().method(method).eps(eps)).unwrap();
        let d = distance_sq(c.expansion(), p.expansion());
        assert!(
            d <= eps + 1e-6,
            "{method:?}: squared distance {d} > eps {eps}"
        );
    }
}

#[test]
fn where_a_policy_dominates_the_composite_acts_like_it() {
    let a = policy(1.0, 0.25, 2);
    let b = policy(4.0, -0.25, 3);
    // Refined: exact up to the final compression; the paper's single pass: close.
    for (refine, tol) in [(true, 0.02), (false, 0.05)] {
        let c = compose(
            &[&a, &b],
            &ComposeOptions::default()
                .method(Method::Sequential {
                    resolution: Resolution::Dictionary,
                    seed: 0,
                    refine,
                })
                .eps(1e-3),
        )
        .unwrap();
        let mut checked = 0;
        for (owner, p) in [&a, &b].into_iter().enumerate() {
            let other = if owner == 0 { &b } else { &a };
            for (atom, _) in p.expansion().iter() {
                if p.density().value(atom) > 10.0 * other.density().value(atom) {
                    let want = p.policy(atom)[0];
                    let got = c.policy(atom)[0];
                    assert!(
                        (want - got).abs() <= tol,
                        "refine {refine}: action {got} vs {want} at an atom of policy {owner}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 20, "too few dominated atoms checked: {checked}");
        // The composite is a complete model: its density covers both.
        assert!((c.density().mass() - a.density().mass() - b.density().mass()).abs() < 1e-9);
        // Switching acts exactly like the densest policy.
        let sw = Switching::new(&[&a, &b], Resolution::Normalized).unwrap();
        let mut out = [0.0];
        sw.act(a.expansion().atom(0), &mut out);
        assert_eq!(out[0], a.policy(a.expansion().atom(0))[0]);
    }
}

#[test]
fn composition_is_deterministic_for_a_seed() {
    let a = policy(1.0, 0.25, 4);
    let b = policy(2.0, -0.25, 5);
    let enc = |m: &Knaf| rkhs::file::encode(knaf::POLICY_KIND, 1, m).unwrap();
    // The visiting order matters for the paper's single pass.
    let seq = |resolution, seed, refine| {
        ComposeOptions::default().method(Method::Sequential {
            resolution,
            seed,
            refine,
        })
    };
    let o = seq(Resolution::Dictionary, 7, false);
    let x = compose(&[&a, &b], &o).unwrap();
    let y = compose(&[&a, &b], &o).unwrap();
    assert!(enc(&x) == enc(&y));
    let z = compose(&[&a, &b], &seq(Resolution::Dictionary, 8, false)).unwrap();
    assert!(
        enc(&x) != enc(&z),
        "the visiting order should matter for overlapping policies"
    );
    // Every resolution composes; refined composites do not depend on the order at all (up
    // to rounding).
    for r in [
        Resolution::Dictionary,
        Resolution::Learned,
        Resolution::Normalized,
    ] {
        let p = compose(&[&a, &b], &seq(r, 7, true)).unwrap();
        let q = compose(&[&a, &b], &seq(r, 99, true)).unwrap();
        let x = [1.5, 1.5, 1.5];
        assert!((p.value(&x) - q.value(&x)).abs() < 1e-6 * (1.0 + p.value(&x).abs()));
    }
}

/// The blend fits, at every pooled atom, the policies' whole outputs mixed by their shares; where
/// one policy has (nearly) all the share, the composite acts like it.
#[test]
fn the_blend_is_the_shares_mixture_at_every_pooled_atom() {
    let a = policy(1.0, 0.25, 2);
    let b = policy(2.0, -0.25, 3);
    let (pa, pb) = (&a, &b);
    for t in [f64::INFINITY, 100.0, 0.5] {
        let shares = Shares::default().temperature(t);
        let opts = ComposeOptions::default()
            .method(Method::Blend(shares))
            .eps(0.0);
        let c = compose(&[pa, pb], &opts).unwrap();
        assert_eq!(c.model_order(), a.model_order() + b.model_order());
        let (mut both, mut dominated) = (0, 0);
        for (atom, _) in a.expansion().iter().chain(b.expansion().iter()) {
            let g = shares.at(&[pa, pb], atom);
            let want = reference_shares(&[pa, pb], atom, t);
            assert!(close(&g, &want, 1e-9), "T {t}: shares {g:?} vs {want:?}");
            let (fa, fb) = (a.expansion().eval(atom), b.expansion().eval(atom));
            let got = c.expansion().eval(atom);
            for o in 0..got.len() {
                let want = g[0] * fa[o] + g[1] * fb[o];
                assert!(
                    (got[o] - want).abs() <= 1e-5 * (1.0 + want.abs()),
                    "T {t}, output {o}: {} vs the mixture {want}",
                    got[o]
                );
            }
            if g[0].min(g[1]) > 0.2 {
                both += 1;
            }
            for (i, p) in [pa, pb].into_iter().enumerate() {
                if g[i] > 0.99 {
                    let (want, got) = (p.policy(atom)[0], c.policy(atom)[0]);
                    assert!((want - got).abs() <= 0.01, "{got} vs {want}");
                    dominated += 1;
                }
            }
        }
        assert!(
            both > 10,
            "T {t}: the policies should overlap: {both} atoms"
        );
        assert!(
            dominated > 10,
            "T {t}: too few dominated atoms: {dominated}"
        );
    }
    // A lower temperature shifts the shares toward the policy that expects more reward.
    let x = [1.5, 1.5, 1.5];
    let hi = usize::from(b.value(&x) > a.value(&x));
    let s = |t: f64| Shares::default().temperature(t).at(&[pa, pb], &x);
    assert!(
        s(0.5)[hi] > s(f64::INFINITY)[hi] + 0.01,
        "{:?} vs {:?}",
        s(0.5),
        s(f64::INFINITY)
    );
}

/// The run-time mixture acts with the share-weighted sum of the unclipped policies, clipped; of
/// one policy it is that policy.
#[test]
fn the_mixture_mixes_the_actions_by_their_shares() {
    let a = policy(1.0, 0.25, 2);
    let b = policy(2.0, -0.25, 3);
    let shares = Shares::default();
    let mix = Mixture::new(&[&a, &b], shares).unwrap();
    let alone = Mixture::new(&[&a], shares).unwrap();
    let mut r = ChaCha8Rng::seed_from_u64(11);
    let (mut out, mut one, mut mixed) = ([0.0], [0.0], 0);
    for _ in 0..200 {
        let s: Vec<f64> = (0..3).map(|_| r.random_range(0.0..3.0)).collect();
        let g = reference_shares(&[&a, &b], &s, shares.temperature);
        assert!(
            close(&g, &mix.shares(&s), 1e-9),
            "{g:?} vs {:?}",
            mix.shares(&s)
        );
        let raw = g[0] * a.expansion().eval(&s)[1] + g[1] * b.expansion().eval(&s)[1];
        mix.act(&s, &mut out);
        assert!(
            (out[0] - raw.clamp(-0.3, 0.3)).abs() < 1e-9,
            "{} vs {raw}",
            out[0]
        );
        alone.act(&s, &mut one);
        assert!((one[0] - a.policy(&s)[0]).abs() < 1e-12);
        mixed += usize::from(g[0].min(g[1]) > 0.1);
    }
    assert!(
        mixed > 20,
        "too few states where both policies speak: {mixed}"
    );
    let c = Knaf::new(
        Gaussian::isotropic(3, 0.75).unwrap(),
        vec![-0.3],
        vec![0.3],
        0.01,
        0.7,
    )
    .unwrap();
    assert!(matches!(
        Mixture::new(&[&a, &c], shares),
        Err(Error::Mismatch { .. })
    ));
    assert!(matches!(
        Mixture::new(&[&a], shares.temperature(-1.0)),
        Err(Error::InvalidTemperature { value: -1.0 })
    ));
}

/// The blend does not depend on the number of threads.
#[test]
fn the_blend_is_the_same_on_any_number_of_threads() {
    let a = policy(1.0, 0.25, 4);
    let b = policy(2.0, -0.25, 5);
    let enc = |m: &Knaf| rkhs::file::encode(knaf::POLICY_KIND, 1, m).unwrap();
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| compose(&[&a, &b], &ComposeOptions::default()).unwrap())
    };
    let one = enc(&run(1));
    assert!(one == enc(&run(2)));
    assert!(one == enc(&run(4)));
}

#[test]
fn mismatched_policies_are_named_errors() {
    let a = policy(1.0, 0.0, 6);
    let mk = |bw: Vec<f64>, low: f64, high: f64, q: usize, l0: f64| {
        Knaf::new(
            Gaussian::new(bw).unwrap(),
            vec![low; q],
            vec![high; q],
            l0,
            0.7,
        )
        .unwrap()
    };
    let cases = [
        (mk(vec![0.75; 3], -0.3, 0.3, 1, 0.01), "kernel bandwidths"),
        (mk(vec![0.5; 4], -0.3, 0.3, 1, 0.01), "state dimension"),
        (mk(vec![0.5; 3], -0.3, 0.3, 2, 0.01), "action dimension"),
        (mk(vec![0.5; 3], -0.5, 0.3, 1, 0.01), "action bounds"),
        (mk(vec![0.5; 3], -0.3, 0.3, 1, 0.02), "l0"),
    ];
    for (b, what) in cases {
        match compose(&[&a, &b], &ComposeOptions::default()) {
            Err(Error::Mismatch {
                index: 1, what: w, ..
            }) => assert_eq!(w, what),
            other => panic!("expected a {what} mismatch, got {other:?}"),
        }
    }
    assert!(matches!(
        compose(&[], &ComposeOptions::default()),
        Err(Error::Empty)
    ));
    let blend =
        |t| ComposeOptions::default().method(Method::Blend(Shares::default().temperature(t)));
    type IsExpected = fn(&Error) -> bool;
    let cases: [(ComposeOptions, IsExpected); 6] = [
        (
            ComposeOptions::default().eps(f64::NAN),
            |e| matches!(e, Error::InvalidEps { value } if value.is_nan()),
        ),
        (ComposeOptions::default().eps(-1.0), |e| {
            matches!(e, Error::InvalidEps { value: -1.0 })
        }),
        (ComposeOptions::default().ridge(-1e-9), |e| {
            matches!(e, Error::InvalidRidge { value: -1e-9 })
        }),
        (ComposeOptions::default().ridge(f64::INFINITY), |e| {
            matches!(e, Error::InvalidRidge { .. })
        }),
        (blend(0.0), |e| {
            matches!(e, Error::InvalidTemperature { value: 0.0 })
        }),
        (
            blend(f64::NAN),
            |e| matches!(e, Error::InvalidTemperature { value } if value.is_nan()),
        ),
    ];
    for (opts, is) in cases {
        match compose(&[&a], &opts) {
            Err(e) if is(&e) => {}
            other => panic!("{opts:?}: wrong result {other:?}"),
        }
    }
    // Infinite temperature (shares by density alone) and ridge 0 (exact interpolation) are
    // valid.
    compose(&[&a], &blend(f64::INFINITY).ridge(0.0)).unwrap();
}

/// Nearest picks the policy whose own atom is closest to the state, even where another policy's
/// dictionary-sum proxy is larger; compose rejects it (every pooled atom is its own nearest).
#[test]
fn nearest_switches_to_the_closest_atom_and_compose_rejects_it() {
    let a = policy(1.0, 0.25, 2);
    let b = policy(4.0, -0.25, 3);
    let sw = Switching::new(&[&a, &b], Resolution::Nearest).unwrap();
    let mut checked = 0;
    for (owner, p) in [&a, &b].into_iter().enumerate() {
        for (atom, _) in p.expansion().iter() {
            // An atom is its own nearest atom (similarity 1), unless the other policy has
            // an atom at the very same place.
            let other = if owner == 0 { &b } else { &a };
            if other.expansion().max_similarity(atom) < 1.0 {
                assert_eq!(sw.choose(atom), owner);
                checked += 1;
            }
        }
    }
    assert!(checked > 20, "too few atoms checked: {checked}");
    // A policy overlapping a: at one of its atoms inside a's crowd, the proxy prefers a but
    // the nearest atom is its own.
    let b = policy(1.5, -0.25, 3);
    let sw = Switching::new(&[&a, &b], Resolution::Nearest).unwrap();
    let mut found = false;
    for (atom, _) in b.expansion().iter() {
        let near_a = a.expansion().max_similarity(atom);
        if a.proxy_density(atom) > b.proxy_density(atom) && near_a < 0.99 {
            assert_eq!(sw.choose(atom), 1);
            let proxy = Switching::new(&[&a, &b], Resolution::Dictionary).unwrap();
            assert_eq!(proxy.choose(atom), 0);
            found = true;
            break;
        }
    }
    let nearest = Resolution::Nearest;
    for method in [
        Method::Blend(Shares::default().resolution(nearest)),
        Method::Sequential {
            resolution: nearest,
            seed: 0,
            refine: true,
        },
    ] {
        let err = compose(&[&a, &b], &ComposeOptions::default().method(method)).unwrap_err();
        assert!(matches!(err, Error::NearestAtPooledAtoms), "{err}");
        assert!(err.to_string().contains("Nearest"), "{err}");
    }
    // The run-time mixture takes it.
    Mixture::new(&[&a, &b], Shares::default().resolution(nearest)).unwrap();
    assert!(
        found,
        "no state where the proxy and the nearest atom disagree"
    );
}

/// Composing many policies does not depend on their order, up to rounding: the outputs at 100
/// probe states agree to 1e-6 of the largest output. Without compression (eps 0) the composite
/// is the unique ridged interpolant of the blend's targets. With the default budget the greedy
/// prune sees the same removal costs in either order (up to rounding), so it removes the same
/// atoms unless two costs tie to rounding; were that to happen, the two composites could still
/// differ by up to 2 sqrt(eps) (each is within sqrt(eps) of the interpolant in RKHS norm), and
/// this test would say so.
#[test]
fn composing_many_policies_does_not_depend_on_their_order() {
    let policies: Vec<Knaf> = (0..6)
        .map(|i| {
            policy(
                1.0 + 0.4 * i as f64,
                if i % 2 == 0 { 0.2 } else { -0.2 },
                20 + i,
            )
        })
        .collect();
    let forward: Vec<&Knaf> = policies.iter().collect();
    let shuffled: Vec<&Knaf> = [3, 0, 5, 1, 4, 2].iter().map(|&i| &policies[i]).collect();
    let mut r = ChaCha8Rng::seed_from_u64(31);
    let probes: Vec<Vec<f64>> = (0..100)
        .map(|_| (0..3).map(|_| r.random_range(0.5..3.5)).collect())
        .collect();
    for eps in [0.0, 3.0] {
        let opts = ComposeOptions::default().eps(eps);
        let a = compose(&forward, &opts).unwrap();
        let b = compose(&shuffled, &opts).unwrap();
        let scale = probes
            .iter()
            .flat_map(|x| a.expansion().eval(x))
            .fold(1.0f64, |m, v| m.max(v.abs()));
        let tol = 1e-6 * scale;
        assert_eq!(a.model_order(), b.model_order(), "eps {eps}");
        for x in &probes {
            let (fa, fb) = (a.expansion().eval(x), b.expansion().eval(x));
            for o in 0..fa.len() {
                assert!(
                    (fa[o] - fb[o]).abs() <= tol,
                    "eps {eps}, output {o} at {x:?}: {} vs {} (tolerance {tol})",
                    fa[o],
                    fb[o]
                );
            }
        }
        let (ma, mb) = (a.density().mass(), b.density().mass());
        assert!((ma - mb).abs() <= 1e-9 * ma, "masses {ma} vs {mb}");
    }
}

#[test]
fn the_composite_density_is_the_sum_of_the_densities() {
    let policies: Vec<Knaf> = (0..3)
        .map(|i| policy(1.0 + 0.7 * i as f64, 0.1, 40 + i))
        .collect();
    let refs: Vec<&Knaf> = policies.iter().collect();
    let c = compose(&refs, &ComposeOptions::default()).unwrap();
    let atoms: usize = policies.iter().map(|p| p.density().len()).sum();
    assert_eq!(
        c.density().len(),
        atoms,
        "every component's density atom is kept"
    );
    let mut r = ChaCha8Rng::seed_from_u64(41);
    for _ in 0..50 {
        let x: Vec<f64> = (0..3).map(|_| r.random_range(0.5..3.5)).collect();
        let want: f64 = policies.iter().map(|p| p.density().value(&x)).sum();
        let got = c.density().value(&x);
        assert!(
            (got - want).abs() <= 1e-12 * (1.0 + want),
            "{got} against {want} at {x:?}"
        );
    }
}

/// The weighted blend: weights of 1 are `compose` bit for bit; at every pooled atom the
/// composite is the mixture with shares w_i g_i renormalised; bad weights are named errors.
#[test]
fn the_weighted_blend_scales_each_policys_shares() {
    use compose::compose_weighted;
    let a = policy(1.0, 0.25, 2);
    let b = policy(2.0, -0.25, 3);
    let (pa, pb) = (&a, &b);
    let opts = ComposeOptions::default().eps(0.0);
    let plain = compose(&[pa, pb], &opts).unwrap();
    let ones = compose_weighted(&[pa, pb], &opts, &[1.0, 1.0]).unwrap();
    assert_eq!(
        plain.expansion().iter().collect::<Vec<_>>(),
        ones.expansion().iter().collect::<Vec<_>>()
    );
    let w = [1.0, 0.1];
    let c = compose_weighted(&[pa, pb], &opts, &w).unwrap();
    let mut moved = 0;
    for (atom, _) in a.expansion().iter().chain(b.expansion().iter()) {
        let g = Shares::default().at(&[pa, pb], atom);
        let total = w[0] * g[0] + w[1] * g[1];
        let h = [w[0] * g[0] / total, w[1] * g[1] / total];
        let (fa, fb) = (a.expansion().eval(atom), b.expansion().eval(atom));
        let got = c.expansion().eval(atom);
        for o in 0..got.len() {
            let want = h[0] * fa[o] + h[1] * fb[o];
            assert!(
                (got[o] - want).abs() <= 1e-5 * (1.0 + want.abs()),
                "output {o}: {} vs {want}",
                got[o]
            );
        }
        moved += usize::from((h[0] - g[0]).abs() > 0.05);
    }
    assert!(
        moved > 10,
        "the weights should move the shares: {moved} atoms"
    );
    for (bad, what) in [
        (vec![1.0], "1 weights for 2 policies"),
        (vec![1.0, -1.0], "finite and >= 0"),
        (vec![1.0, f64::NAN], "finite and >= 0"),
        (vec![0.0, 0.0], "all are 0"),
    ] {
        let e = compose_weighted(&[pa, pb], &opts, &bad).unwrap_err();
        assert!(matches!(e, Error::InvalidWeights { .. }), "{e}");
        assert!(e.to_string().contains(what), "{e}");
    }
    let seq = ComposeOptions::default().method(Method::LeastSquares);
    let e = compose_weighted(&[pa, pb], &seq, &[1.0, 0.5]).unwrap_err();
    assert!(e.to_string().contains("only the blend"), "{e}");
    assert!(compose_weighted(&[pa, pb], &seq, &[2.0, 2.0]).is_ok());
}
