//! Regression tests for runs that ran away without a non-finite number: `beta = 1e6` kept
//! training at a few hundred steps per second with weights of 1e6, and a KOMP budget near zero
//! kept every sample. Both are now `Error::Diverged` with the reason; a checkpoint taken before
//! the divergence continues with other step sizes.

use knaf::{Checkpoint, Divergence, Error, Observer, Schedule, Shape, TrainConfig, Trainer};

mod common;

use common::round_env;

fn config(steps: u64) -> TrainConfig {
    TrainConfig {
        max_steps: steps,
        test_interval: 1_000,
        checkpoint_interval: 1_000,
        tests_to_pass: 0,
        seed: 3,
        ..TrainConfig::default()
    }
}

#[test]
fn a_huge_pi_step_size_is_divergence_not_a_crawl() {
    let cfg = TrainConfig {
        beta: 1e6.into(),
        ..config(5_000)
    };
    let mut t = Trainer::new(cfg, round_env(), None).unwrap();
    let e = t.run(&mut knaf::Silent).unwrap_err();
    match &e {
        Error::Diverged {
            step,
            reason: Divergence::PiWeight { value, bound, .. },
        } => {
            assert!(*step < 2_000, "caught only at step {step}");
            assert_eq!(*step, t.step());
            assert!(value.abs() > *bound);
            assert!(*bound == knaf::PI_WEIGHT_BOUND * 0.6, "bound {bound}");
        }
        other => panic!("expected a runaway pi weight, got {other:?}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("a weight of pi") && msg.contains("beta"),
        "{msg}"
    );
}

/// With beta unchanged, a runaway pi weight names the step size that is too large (before it
/// always blamed beta).
#[test]
fn a_runaway_pi_weight_names_the_step_size_furthest_above_its_default() {
    for (name, cfg) in [
        (
            "alpha",
            TrainConfig {
                alpha: 1e6.into(),
                ..config(5_000)
            },
        ),
        (
            "zeta",
            TrainConfig {
                zeta: 1e6.into(),
                ..config(5_000)
            },
        ),
    ] {
        let mut t = Trainer::new(cfg, round_env(), None).unwrap();
        let e = t.run(&mut knaf::Silent).unwrap_err();
        let msg = e.to_string();
        match &e {
            Error::Diverged {
                reason:
                    Divergence::PiWeight {
                        suspect: Some(s), ..
                    },
                ..
            } => assert_eq!(s.name, name, "{msg}"),
            other => panic!("{name}: expected a runaway pi weight, got {other:?}"),
        }
        assert!(msg.contains(&format!("{name} = 1e6")), "{msg}");
        assert!(!msg.contains("beta ="), "{msg}");
    }
}

#[test]
fn a_model_order_that_keeps_every_sample_is_divergence() {
    let cfg = TrainConfig {
        eps: 1e-12.into(),
        ..config(20_000)
    };
    let mut t = Trainer::new(cfg, round_env(), None).unwrap();
    // The default bound (2,000 atoms) takes a minute to reach; the rule is the same.
    t.set_order_bound(300);
    match t.run(&mut knaf::Silent) {
        Err(Error::Diverged {
            step,
            reason: Divergence::ModelOrder { order, bound, .. },
        }) => {
            assert_eq!(bound, 300);
            assert!(order > bound && 2 * order as u64 > step + 1);
            assert!(step < 1_000, "step {step}");
        }
        other => panic!("expected a runaway model order, got {other:?}"),
    }
}

#[test]
fn normal_step_sizes_never_trip_the_runaway_checks() {
    // Ten times the default step sizes is unusual but not runaway.
    let cfg = TrainConfig {
        alpha: 0.5.into(),
        beta: 2.5.into(),
        ..config(6_000)
    };
    let mut t = Trainer::new(cfg, round_env(), None).unwrap();
    t.run(&mut knaf::Silent).unwrap();
    assert_eq!(t.step(), 6_000);
}

/// beta = 0.25 until step 2,000, then a ramp to 1e6 by step 2,100.
fn ramp_to_divergence() -> Schedule {
    Schedule::Shaped(Shape::Linear {
        initial: 0.25,
        final_value: 1e6,
        start: 2_000,
        stop: 2_100,
    })
}

/// Keeps the last checkpoint, checking that every one it is handed is healthy.
struct Last(Option<Checkpoint>);
impl Observer for Last {
    fn checkpoint(&mut self, c: &Checkpoint) -> knaf::Result<()> {
        c.health()
            .expect("the trainer hands out healthy checkpoints only");
        self.0 = Some(c.clone());
        Ok(())
    }
}

/// The last checkpoint of an uninterrupted run of `config(steps)`.
fn checkpoint_after(steps: u64) -> Checkpoint {
    let mut t = Trainer::new(config(steps), round_env(), None).unwrap();
    let mut last = Last(None);
    t.run(&mut last).unwrap();
    last.0.unwrap()
}

#[test]
fn a_checkpoint_before_a_divergence_continues_with_a_smaller_step_size() {
    let cfg = TrainConfig {
        beta: ramp_to_divergence(),
        ..config(4_000)
    };
    let mut t = Trainer::new(cfg.clone(), round_env(), None).unwrap();
    let mut last = Last(None);
    let r = t.run(&mut last);
    assert!(
        matches!(r, Err(Error::Diverged { step, .. }) if (2_000..3_000).contains(&step)),
        "{r:?}"
    );
    let ck = last.0.unwrap();
    assert_eq!(ck.state.step, 2_000);
    // Resumed as it was, it diverges again.
    let mut again = Trainer::resume(ck.clone(), round_env()).unwrap();
    assert!(matches!(
        again.run(&mut knaf::Silent),
        Err(Error::Diverged { .. })
    ));
    // With beta = 0.1 from here on, it finishes.
    let smaller = TrainConfig {
        beta: 0.1.into(),
        ..cfg
    };
    let ck = ck.with_config(smaller.clone()).unwrap();
    let mut t = Trainer::resume(ck, round_env()).unwrap();
    t.run(&mut knaf::Silent).unwrap();
    assert_eq!(t.step(), 4_000);
    assert_eq!(t.config(), &smaller);
}

#[test]
fn a_checkpoint_with_a_runaway_weight_is_not_healthy() {
    let ck = checkpoint_after(1_000);
    assert_eq!(ck.health(), Ok(()));
    let mut sick = ck.clone();
    let mut e = sick.state.model.expansion().clone();
    e.weights_mut()[1] = 1e9;
    sick.state.model = sick.state.model.with_expansion(e).unwrap();
    assert!(matches!(
        sick.health(),
        Err(Divergence::PiWeight { action: 0, .. })
    ));
    let mut sick = ck;
    sick.state.bellman_ring[3] = f64::NAN;
    assert!(
        matches!(sick.health(), Err(Divergence::NonFinite { what, .. }) if what.contains("Bellman"))
    );
}

#[test]
fn settings_fixed_in_the_model_cannot_change_and_the_window_is_resized() {
    let ck = checkpoint_after(1_500);
    assert_eq!(ck.state.step, 1_500);
    for (cfg, field) in [
        (
            TrainConfig {
                bandwidth: vec![0.5],
                ..config(1_500)
            },
            "bandwidth",
        ),
        (
            TrainConfig {
                l0: 0.01,
                ..config(1_500)
            },
            "l0",
        ),
    ] {
        let e = ck.clone().with_config(cfg).unwrap_err();
        assert!(
            matches!(&e, Error::FixedSetting { field: f, .. } if *f == field),
            "{e}"
        );
        assert!(e.to_string().contains("cannot change on resume"), "{e}");
    }
    // A window of 100 keeps the latest 100 values of the 1,000: the same mean over them.
    let old = ck.state.clone();
    let small = ck
        .with_config(TrainConfig {
            bellman_window: 100,
            ..config(1_500)
        })
        .unwrap();
    let latest: f64 = (1_400..1_500u64)
        .map(|t| old.bellman_ring[(t % 1_000) as usize])
        .sum();
    assert_eq!(small.state.bellman_ring.len(), 100);
    assert!((small.state.bellman_sum - latest).abs() <= 1e-12 * latest.abs().max(1.0));
    assert_eq!(
        small.state.bellman_ring[(1_499 % 100) as usize],
        old.bellman_ring[499]
    );
}

/// A non-finite update names the value and the step size furthest above its default, with
/// the config field to lower (before: "a new weight is not finite").
#[test]
fn a_non_finite_update_names_its_value_and_step_size() {
    for (name, cfg) in [
        (
            "alpha",
            TrainConfig {
                alpha: 1e308.into(),
                ..config(5_000)
            },
        ),
        (
            "zeta",
            TrainConfig {
                zeta: 1e308.into(),
                ..config(5_000)
            },
        ),
    ] {
        let mut t = Trainer::new(cfg, round_env(), None).unwrap();
        let e = t.run(&mut knaf::Silent).unwrap_err();
        let msg = e.to_string();
        match &e {
            Error::Diverged {
                reason:
                    Divergence::NonFinite {
                        suspect: Some(s), ..
                    },
                ..
            } => assert_eq!(s.name, name, "{msg}"),
            other => panic!("expected a non-finite value with a suspect, got {other:?}"),
        }
        assert!(
            msg.contains("not finite") && msg.contains(&format!("{name} = 1e308")),
            "{msg}"
        );
    }
}
