//! KNAF against hand computations, a problem with a known optimal policy, determinism,
//! checkpoint/resume, bad policy files and divergence.

use knaf::{
    Checkpoint, Environment, Error, Knaf, Observer, PiUpdate, PolicyFile, Provenance, Rates,
    TrainConfig, Trainer, Transition,
};
use rkhs::{Gaussian, Kernel};

mod common;

use common::{encode, round_env, small_model};

fn rates() -> Rates {
    Rates {
        gamma: 0.9,
        lambda: 0.1,
        alpha: 0.5,
        beta: 0.4,
        zeta: 0.3,
        eps: 0.0,
        pi_update: PiUpdate::AntiWindup,
    }
}

/// A saturated pi is not pushed further outward with anti-windup; without it, it winds up.
#[test]
fn antiwindup_keeps_pi_at_the_bound() {
    let run = |pi_update: PiUpdate| {
        let k = Gaussian::isotropic(1, 1.0).unwrap();
        let mut m = Knaf::new(k, vec![-0.3], vec![0.3], 1.0, 0.7).unwrap();
        let r = Rates {
            pi_update,
            gamma: 0.0,
            lambda: 0.0,
            alpha: 0.1,
            beta: 0.5,
            zeta: 0.0,
            eps: 0.0,
        };
        for i in 0..400 {
            let s = [0.01 * f64::from(i % 5)];
            if i < 100 {
                // Acting at the upper bound is rewarded: pi goes up to the bound.
                m.update(&s, &[0.3], 1.0, None, &r).unwrap();
            } else {
                // Then acting below it is punished: the update pushes pi up, past the bound.
                m.update(&s, &[0.0], -1.0, None, &r).unwrap();
            }
        }
        m.expansion().eval(&[0.02])[1]
    };
    let with = run(PiUpdate::AntiWindup);
    let without = run(PiUpdate::Paper);
    // One update may overshoot the bound (it is checked before the step); none goes further.
    assert!(with < 1.0, "raw pi with anti-windup: {with}");
    assert!(
        without > 2.0 && without > 3.0 * with,
        "raw pi without anti-windup should wind up: {without} (with: {with})"
    );
}

/// With an empty dictionary every quantity is known in closed form.
#[test]
fn one_update_matches_a_hand_computation_q1() {
    let k = Gaussian::isotropic(2, 1.0).unwrap();
    let mut m = Knaf::new(k.clone(), vec![-1.0], vec![1.0], 0.5, 0.7).unwrap();
    let (s, a, r, s2) = ([0.0, 0.0], [0.6], 2.0, [1.0, 0.0]);
    // Empty model: V = 0, pi = 0, L = l0 = 0.5. Q = -1/2 (0.5 * 0.6)^2 = -0.045.
    let info = m.update(&s, &a, r, Some(&s2), &rates()).unwrap();
    let delta = 2.0 + 0.045;
    assert!((info.delta - delta).abs() < 1e-12);
    assert!((info.loss - 0.5 * delta * delta).abs() < 1e-12);
    assert!(info.kept && info.removed == 0);
    let row = info.weights.to_vec();
    let w = m.expansion().weight(0).to_vec();
    // The new atom is not shrunk: its weights are the row the update appended.
    assert_eq!(row, w);
    assert_eq!(w.len(), 3);
    assert!((w[0] - 0.5 * delta).abs() < 1e-12); // alpha delta
    assert!((w[1] - 0.4 * delta * 0.25 * 0.6).abs() < 1e-12); // beta delta L L^T x
    assert!((w[2] + 0.3 * delta * 0.6 * 0.6 * 0.5).abs() < 1e-12); // -zeta delta x^2 L

    // Second step from the same state: the first atom is shrunk by (1 - lambda) and the
    // new coefficients use pi, L read after the shrink.
    let v0 = w[0];
    let (pi0, l0raw) = (w[1], w[2]);
    let q_before = v0 - 0.5 * ((l0raw + 0.5) * (0.6 - pi0)).powi(2);
    let k12 = k.similarity(&s, &s2);
    let y = 1.0 + 0.9 * v0 * k12;
    let delta2 = y - q_before;
    let info = m.update(&s, &a, 1.0, Some(&s2), &rates()).unwrap();
    assert!(
        (info.delta - delta2).abs() < 1e-12,
        "{} vs {delta2}",
        info.delta
    );
    let shr = 0.9;
    let (pi, l) = (pi0 * shr, l0raw * shr + 0.5);
    let x = 0.6 - pi;
    let w2 = m.expansion().weight(1).to_vec();
    assert!((m.expansion().weight(0)[0] - v0 * shr).abs() < 1e-12);
    assert!((w2[0] - 0.5 * delta2).abs() < 1e-12);
    assert!((w2[1] - 0.4 * delta2 * l * l * x).abs() < 1e-12);
    assert!((w2[2] + 0.3 * delta2 * x * x * l).abs() < 1e-12);
}

#[test]
fn one_update_matches_a_hand_computation_q2_and_l_stays_lower_triangular() {
    let k = Gaussian::isotropic(1, 1.0).unwrap();
    let mut m = Knaf::new(k, vec![-1.0, -1.0], vec![1.0, 1.0], 0.5, 0.7).unwrap();
    let a = [0.4, -0.2];
    let info = m.update(&[0.0], &a, 1.0, None, &rates()).unwrap();
    // L = 0.5 I: t = L^T x = 0.5 x; Q = -1/2 |t|^2; terminal: y = r.
    let q = -0.5 * (0.25 * (0.16 + 0.04));
    let delta = 1.0 - q;
    assert!((info.delta - delta).abs() < 1e-12);
    let w = m.expansion().weight(0).to_vec();
    assert_eq!(w.len(), 1 + 2 + 3);
    // pi: beta delta L L^T x = beta delta 0.25 x.
    assert!((w[1] - 0.4 * delta * 0.25 * 0.4).abs() < 1e-12);
    assert!((w[2] - 0.4 * delta * 0.25 * -0.2).abs() < 1e-12);
    // L (lower triangle L00, L10, L11): -zeta delta x_i (L^T x)_j.
    let t = [0.2, -0.1];
    assert!((w[3] + 0.3 * delta * a[0] * t[0]).abs() < 1e-12);
    assert!((w[4] + 0.3 * delta * a[1] * t[0]).abs() < 1e-12);
    assert!((w[5] + 0.3 * delta * a[1] * t[1]).abs() < 1e-12);
    // The dense L has a zero upper triangle.
    let l = m.l_matrix(&[0.3]);
    assert_eq!(l[1], 0.0);
    assert!(l[0] != 0.0 && l[2] != 0.0 && l[3] != 0.0);
}

/// x' = x + u, reward -(x')^2: the optimal policy is u = -x (within the bounds).
#[derive(Clone)]
struct Steer {
    x: f64,
    t: u32,
    seed: u64,
}

impl Environment for Steer {
    fn observation_dim(&self) -> usize {
        1
    }
    fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-1.0], vec![1.0])
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f64]) {
        if let Some(s) = seed {
            self.seed = s;
        }
        // A deterministic pseudo-random start in [-0.8, 0.8].
        self.seed = self
            .seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.x = ((self.seed >> 11) as f64 / (1u64 << 53) as f64) * 1.6 - 0.8;
        self.t = 0;
        obs[0] = self.x;
    }
    fn step(&mut self, a: &[f64], obs: &mut [f64]) -> Transition {
        self.x = (self.x + a[0]).clamp(-2.0, 2.0);
        self.t += 1;
        obs[0] = self.x;
        Transition {
            reward: -self.x * self.x,
            terminated: false,
            truncated: self.t >= 10,
        }
    }
}

impl knaf::Resumable for Steer {
    fn save_state(&self) -> Vec<f64> {
        vec![self.x, f64::from(self.t), self.seed as f64]
    }
    fn restore_state(&mut self, s: &[f64]) -> knaf::Result<()> {
        self.x = s[0];
        self.t = s[1] as u32;
        Ok(())
    }
}

fn steer_config() -> TrainConfig {
    TrainConfig {
        bandwidth: vec![0.3],
        gamma: 0.5,
        alpha: 0.3.into(),
        beta: 0.3.into(),
        zeta: 0.01.into(),
        l0: 1.0,
        eps: 1e-3.into(),
        noise: 0.3.into(),
        max_steps: 30_000,
        test_interval: 5_000,
        test_steps: 100,
        tests_to_pass: 0,
        checkpoint_interval: 10_000,
        noise_correlation: 0.0,
        ..TrainConfig::default()
    }
}

#[test]
fn a_problem_with_a_known_optimal_policy_is_learned() {
    let env = Steer {
        x: 0.0,
        t: 0,
        seed: 1,
    };
    let mut t = Trainer::new(steer_config(), env, None).unwrap();
    t.run(&mut knaf::Silent).unwrap();
    let m = t.model();
    let mut worst: f64 = 0.0;
    for i in 0..=16 {
        let x = -0.8 + 0.1 * f64::from(i);
        worst = worst.max((m.policy(&[x])[0] + x).abs());
    }
    assert!(
        worst < 0.15,
        "pi(x) should be close to -x: worst error {worst}"
    );
    assert!(m.model_order() < 200, "model order {}", m.model_order());
}

fn small_config(steps: u64) -> TrainConfig {
    TrainConfig {
        max_steps: steps,
        test_interval: 2_000,
        checkpoint_interval: 1_500,
        seed: 42,
        // The settings the golden digest was first pinned with.
        l0: 0.01,
        noise_correlation: 0.0,
        ..TrainConfig::default()
    }
}

/// Records the step of every checkpoint handed over.
#[derive(Default)]
struct CheckpointSteps(Vec<u64>);

impl knaf::Observer for CheckpointSteps {
    fn checkpoint(&mut self, c: &knaf::Checkpoint) -> knaf::Result<()> {
        self.0.push(c.state.step);
        Ok(())
    }
}

#[test]
fn each_checkpoint_is_handed_over_once_including_the_last() {
    // Ends on a checkpoint step (3,000 = 2 x 1,500), then between two.
    for (steps, want) in [
        (3_000, vec![1_500, 3_000]),
        (3_100, vec![1_500, 3_000, 3_100]),
    ] {
        let mut t = Trainer::new(small_config(steps), round_env(), None).unwrap();
        let mut seen = CheckpointSteps::default();
        t.run(&mut seen).unwrap();
        assert_eq!(seen.0, want, "checkpoint steps of a {steps}-step run");
    }
}

#[test]
fn same_seed_same_policy_bytes_with_one_thread_or_many() {
    let run = || {
        let mut t = Trainer::new(small_config(4_000), round_env(), None).unwrap();
        t.run(&mut knaf::Silent).unwrap();
        encode(t.model())
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(run);
    let many: Vec<Vec<u8>> = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap()
        .install(|| {
            use rayon::prelude::*;
            (0..3).into_par_iter().map(|_| run()).collect()
        });
    for m in many {
        assert!(
            m == one,
            "a run in a 4-thread pool differs from the 1-thread run"
        );
    }
    let mut other = small_config(4_000);
    other.seed = 43;
    let mut t = Trainer::new(other, round_env(), None).unwrap();
    t.run(&mut knaf::Silent).unwrap();
    assert!(
        encode(t.model()) != one,
        "another seed should give another policy"
    );
}

#[test]
fn checkpoint_and_resume_equal_an_uninterrupted_run() {
    resume_equals_uninterrupted(small_config(4_500));
}

#[test]
fn resume_with_correlated_noise_equals_an_uninterrupted_run() {
    // The checkpoint (at step 1,500, mid-episode) must carry the noise process's state.
    let cfg = TrainConfig {
        noise_correlation: 0.9,
        ..small_config(4_500)
    };
    resume_equals_uninterrupted(cfg.clone());
    // And the correlation changes the run.
    let mut white = Trainer::new(small_config(3_000), round_env(), None).unwrap();
    white.run(&mut knaf::Silent).unwrap();
    let mut ar = Trainer::new(
        TrainConfig {
            max_steps: 3_000,
            ..cfg
        },
        round_env(),
        None,
    )
    .unwrap();
    ar.run(&mut knaf::Silent).unwrap();
    assert!(encode(white.model()) != encode(ar.model()));
}

fn resume_equals_uninterrupted(cfg: TrainConfig) {
    struct Grab(Option<Checkpoint>);
    impl Observer for Grab {
        fn checkpoint(&mut self, c: &Checkpoint) -> knaf::Result<()> {
            if self.0.is_none() {
                self.0 = Some(c.clone());
            }
            Ok(())
        }
    }
    let mut full = Trainer::new(cfg, round_env(), None).unwrap();
    let mut grab = Grab(None);
    full.run(&mut grab).unwrap();
    let ck = grab.0.unwrap();
    assert_eq!(ck.state.step, 1_500);
    // Through a file, as `--resume` does.
    let path = std::env::temp_dir().join(format!("knaf-ck-{}.knaf", std::process::id()));
    ck.save(&path).unwrap();
    let ck = Checkpoint::load(&path).unwrap();
    let mut resumed = Trainer::resume(ck, round_env()).unwrap();
    resumed.run(&mut knaf::Silent).unwrap();
    assert_eq!(resumed.step(), full.step());
    assert!(
        encode(resumed.model()) == encode(full.model()),
        "resumed run differs"
    );
    assert_eq!(resumed.episodes(), full.episodes());
}

#[test]
fn bad_policy_files_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("knaf-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let m = small_model();
    let good = dir.join("good.knaf");
    PolicyFile {
        model: m.clone(),
        provenance: Provenance::default(),
    }
    .save(&good)
    .unwrap();
    assert!(PolicyFile::load(&good).is_ok());
    let bytes = std::fs::read(&good).unwrap();
    // The bytes in memory are the file's, and read back the same way.
    let file = PolicyFile::load(&good).unwrap();
    assert_eq!(file.to_bytes().unwrap(), bytes);
    let again = PolicyFile::from_bytes(&bytes, std::path::Path::new("<pickle>")).unwrap();
    assert_eq!(again.to_bytes().unwrap(), bytes);
    let e = PolicyFile::from_bytes(&bytes[..bytes.len() / 2], std::path::Path::new("<pickle>"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("<pickle>") && e.contains("truncated"), "{e}");
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("truncated", bytes[..bytes.len() / 2].to_vec()),
        (
            "not an rkhs file",
            b"definitely not a policy file at all, no".to_vec(),
        ),
        ("checksum", {
            let mut b = bytes.clone();
            let n = b.len();
            b[n - 3] ^= 0xff;
            b
        }),
        (
            "holds a \"EXPANSN\"",
            rkhs::file::encode(rkhs::file::EXPANSION_KIND, 1, m.expansion().expansion()).unwrap(),
        ),
    ];
    for (want, b) in cases {
        let p = dir.join("bad.knaf");
        std::fs::write(&p, b).unwrap();
        let e = PolicyFile::load(&p).unwrap_err().to_string();
        assert!(
            e.contains("bad.knaf") && e.contains(want),
            "expected {want:?} in {e:?}"
        );
    }
    // Older checkpoints (version 1 without the noise state, version 2 with its fields
    // written out one by one) are refused by name, not misread: here any payload under
    // their headers.
    for v in [1, 2] {
        let old = dir.join("old-checkpoint.knaf");
        std::fs::write(
            &old,
            rkhs::file::encode(knaf::CHECKPOINT_KIND, v, &m).unwrap(),
        )
        .unwrap();
        let e = Checkpoint::load(&old).unwrap_err().to_string();
        assert!(
            e.contains("old-checkpoint.knaf")
                && e.contains(&format!("version {v} predates this build's version 4")),
            "{e}"
        );
    }
    // So is a version-1 policy file (its config was TOML text), naming both versions.
    let old = dir.join("old-policy.knaf");
    std::fs::write(&old, rkhs::file::encode(knaf::POLICY_KIND, 1, &m).unwrap()).unwrap();
    let e = PolicyFile::load(&old).unwrap_err().to_string();
    assert!(
        e.contains("old-policy.knaf")
            && e.contains("policy format version 1 predates this build's version 3"),
        "{e}"
    );
    let e = PolicyFile::load(&dir.join("missing.knaf"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.knaf"), "{e}");
    // A policy for a 5-D state does not run in a 1-D environment.
    let mut env = Steer {
        x: 0.0,
        t: 0,
        seed: 0,
    };
    assert!(matches!(
        knaf::evaluate(&m, &mut env, 10, 0),
        Err(Error::Mismatch { .. })
    ));
}

#[test]
fn divergence_stops_the_run_and_names_the_step() {
    let cfg = TrainConfig {
        alpha: 1e300.into(),
        max_steps: 10_000,
        ..small_config(10_000)
    };
    let mut t = Trainer::new(cfg, round_env(), None).unwrap();
    match t.run(&mut knaf::Silent) {
        Err(Error::Diverged {
            step,
            reason: knaf::Divergence::NonFinite { what, .. },
        }) => {
            assert!(step > 0 && step < 10_000, "step {step}");
            // The step of the update that failed, which was not counted.
            assert_eq!(step, t.step());
            assert!(!what.is_empty());
        }
        other => panic!("expected divergence, got {other:?}"),
    }
    // The model alone says what was not finite, without a step it does not know.
    let mut m = t.into_model();
    let s = [1.0; 5];
    let rates = TrainConfig {
        alpha: 1e300.into(),
        ..small_config(1)
    }
    .rates(0);
    let mut e = None;
    for _ in 0..10 {
        if let Err(err) = m.update(&s, &[0.0], 1e300, Some(&s), &rates) {
            e = Some(err);
            break;
        }
    }
    assert!(matches!(e, Some(Error::NonFinite { .. })), "{e:?}");
}

#[test]
fn config_files_reject_unknown_keys_and_bad_values() {
    let dir = std::env::temp_dir().join(format!("knaf-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("c.toml");
    let load = |text: &str| {
        std::fs::write(&p, text).unwrap();
        TrainConfig::load(&p)
    };
    let e = load("alpha = 0.1\nalpah = 0.2\n").unwrap_err().to_string();
    assert!(e.contains("c.toml") && e.contains("alpah"), "{e}");
    for (text, field) in [
        ("gamma = 1.5\n", "gamma"),
        (
            "eps = { kind = \"linear\", initial = 3.0, final = 1.0, start = 10, stop = 5 }\n",
            "stop",
        ),
        ("noise_correlation = 1.0\n", "noise_correlation"),
    ] {
        let e = load(text).unwrap_err().to_string();
        assert!(e.contains(field), "{text}: {e}");
    }
    let c =
        load("noise = { kind = \"power\", initial = 0.2, t0 = 1000.0, power = 0.5 }\n").unwrap();
    assert!((c.noise.at(3000) - 0.1).abs() < 1e-12);
}

#[test]
fn configs_default_toml_is_exactly_the_default_config() {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/default.toml");
    assert_eq!(TrainConfig::load(&p).unwrap(), TrainConfig::default());
    // Every key is written out, the [sim] table's included, so that the file documents them.
    let text = std::fs::read_to_string(&p).unwrap();
    let table: toml::Table = toml::from_str(&text).unwrap();
    let written: toml::Table = toml::from_str(&TrainConfig::default().to_toml()).unwrap();
    for (k, v) in &written {
        assert!(table.contains_key(k), "configs/default.toml lacks {k}");
        if let toml::Value::Table(sub) = v {
            for k2 in sub.keys() {
                assert!(
                    table[k].as_table().unwrap().contains_key(k2),
                    "configs/default.toml lacks {k}.{k2}"
                );
            }
        }
    }
}

#[test]
fn configs_generalist_toml_loads_with_viable_resets_and_otherwise_the_default_task() {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/generalist.toml");
    let c = TrainConfig::load(&p).unwrap();
    assert_eq!(c.sim.reset, sim2d::ResetMode::Viable);
    let default_task = knaf::SimSettings {
        reset: sim2d::ResetMode::Viable,
        profile: sim2d::SensorProfile::SectorMin,
        ..knaf::SimSettings::default()
    };
    assert_eq!(c.sim, default_task);
}

#[test]
fn the_paper_config_is_the_default_with_the_papers_l0_update_and_noise() {
    let p = TrainConfig::paper();
    assert_eq!(
        (p.l0, p.pi_update, p.noise_correlation),
        (0.01, PiUpdate::Paper, 0.0)
    );
    let d = TrainConfig::default();
    assert_eq!(
        TrainConfig {
            l0: d.l0,
            pi_update: d.pi_update,
            noise_correlation: d.noise_correlation,
            ..p.clone()
        },
        d
    );
    // The paper's robot values (SPEC.md): gamma, step sizes, lambda, bandwidth, budget, noise.
    assert_eq!(
        (p.gamma, p.lambda, p.bandwidth.clone()),
        (0.99, 1e-6, vec![0.75])
    );
    for (s, v) in [
        (&p.alpha, 0.25),
        (&p.beta, 0.25),
        (&p.zeta, 0.001),
        (&p.eps, 3.0),
        (&p.noise, 0.2),
    ] {
        assert_eq!(s.at(0), v);
        assert_eq!(s.at(1_000_000), v);
    }
    p.validate().unwrap();
}

#[test]
fn autotraits() {
    fn check<T: Send + Sync>() {}
    check::<Knaf>();
    check::<PolicyFile>();
}

/// A golden digest of a tiny seeded run: any change to the numerics (kernel, KOMP, update,
/// simulator, random streams) changes it. Results are bit-identical across machines (explicit
/// fused multiply-adds, no thread-dependent reductions; faer's Cholesky in the refreshes may pick
/// CPU-specific kernels, so a machine without FMA could differ); when a
/// change to the numerics is intended, update the constant and say why in the commit.
#[test]
fn golden_digest_of_a_tiny_seeded_run() {
    let mut t = Trainer::new(small_config(3_000), round_env(), None).unwrap();
    t.run(&mut knaf::Silent).unwrap();
    let bytes = encode(t.model());
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in &bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    let summary = (t.model().model_order(), t.episodes().len(), bytes.len());
    assert_eq!(
        (h, summary),
        (15_958_679_834_841_808_133, (14, 19, 2008)),
        "golden digest changed"
    );
}

/// `act_into` reuses similarity rows between acting and updating; it must give the same bits
/// as `policy_into` and leave `update` unchanged, whether or not the dictionary changed in
/// between (atoms kept, pruned, or episodes restarting elsewhere).
#[test]
fn acting_with_cached_similarities_matches_the_plain_policy_bit_for_bit() {
    let k = Gaussian::new(vec![0.4, 0.4]).unwrap();
    let mut cached = Knaf::new(k.clone(), vec![-1.0], vec![1.0], 0.5, 0.3).unwrap();
    let mut plain = cached.clone();
    let mut r = Rates {
        eps: 0.02,
        ..rates()
    };
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut s = [0.0, 0.0];
    let (mut kept, mut unchanged) = (0, 0);
    for step in 0..600 {
        // Move the budget around so that some steps keep the new atom and some prune.
        r.eps = if step % 50 < 25 { 0.002 } else { 0.2 };
        let (mut a1, mut a2) = ([0.0], [0.0]);
        cached.act_into(&s, &mut a1);
        plain.policy_into(&s, &mut a2);
        assert_eq!(a1[0].to_bits(), a2[0].to_bits(), "action at step {step}");
        let a = [(a1[0] + 0.6 * (uniform() - 0.5)).clamp(-1.0, 1.0)];
        let s_next = [s[0] + 0.2 * a[0], s[1] + 0.1 * (uniform() - 0.5)];
        let terminal = s_next[0].abs() > 1.5;
        let reward = 1.0 - s_next[0] * s_next[0];
        let next = (!terminal).then_some(&s_next[..]);
        let i1 = cached.update(&s, &a, reward, next, &r).unwrap();
        let i2 = plain.update(&s, &a, reward, next, &r).unwrap();
        assert_eq!(
            i1.delta.to_bits(),
            i2.delta.to_bits(),
            "delta at step {step}"
        );
        assert_eq!(i1.weights, i2.weights, "weights at step {step}");
        kept += usize::from(i1.kept);
        unchanged += usize::from(i1.removed == 1 && !i1.kept);
        // Restart away from s' now and then, so the cached row does not match.
        s = if terminal || step % 37 == 0 {
            [uniform() - 0.5, uniform() - 0.5]
        } else {
            s_next
        };
    }
    assert!(
        kept > 20 && unchanged > 20,
        "kept {kept}, unchanged {unchanged}"
    );
    assert_eq!(encode(&cached), encode(&plain));
}

#[test]
fn the_sim_table_names_sim2d_profiles_and_crash_rules() {
    let dir = std::env::temp_dir().join(format!("knaf-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("sim.toml");
    std::fs::write(
        &p,
        "[sim]\nprofile = \"gym-gazebo\"\ncrash = { rule = \"scan-below\", distance = 0.25 }\n",
    )
    .unwrap();
    let c = TrainConfig::load(&p).unwrap();
    assert_eq!(c.sim.profile, sim2d::SensorProfile::GymGazebo);
    assert_eq!(c.sim.crash, sim2d::CrashRule::ScanBelow { distance: 0.25 });
    let params = c.sim.params(0).unwrap();
    assert_eq!(params.crash(), c.sim.crash);
    // The form before sim2d's types were used directly is refused by name.
    std::fs::write(&p, "[sim]\ncrash = \"scan\"\ncrash_distance = 0.2\n").unwrap();
    let e = TrainConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("sim.toml") && e.contains("crash"), "{e}");
    // A bad distance is an error when the config is loaded (and when the environment is
    // built from settings made in code).
    std::fs::write(
        &p,
        "[sim]\ncrash = { rule = \"clearance\", distance = -1.0 }\n",
    )
    .unwrap();
    let e = TrainConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("sim.crash.distance"), "{e}");
    let mut c = TrainConfig::default();
    c.sim.crash = sim2d::CrashRule::Clearance { distance: -1.0 };
    assert!(c.sim.params(0).is_err());
}

#[test]
fn policy_files_keep_their_simulator_settings_and_config() {
    let dir = std::env::temp_dir().join(format!("knaf-prov-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut cfg = small_config(100);
    cfg.sim = knaf::SimSettings {
        profile: sim2d::SensorProfile::GymGazebo,
        crash: sim2d::CrashRule::ScanBelow { distance: 0.25 },
        range_noise: 0.01,
        ..knaf::SimSettings::default()
    };
    cfg.alpha = knaf::Schedule::Shaped(knaf::Shape::Power {
        initial: 0.5,
        t0: 100.0,
        power: 0.5,
    });
    // KOMP parameters set when building are saved with the model.
    let komp = rkhs::KompParams::default()
        .jitter(1e-8)
        .refresh_interval(Some(16));
    let m = Knaf::builder(Gaussian::isotropic(5, 0.75).unwrap(), vec![-0.3], vec![0.3])
        .l0(0.01)
        .komp(komp)
        .build()
        .unwrap();
    let trained = dir.join("trained.knaf");
    PolicyFile {
        model: m.clone(),
        provenance: Provenance::trained("a world", 100, cfg.clone()),
    }
    .save(&trained)
    .unwrap();
    let p = PolicyFile::load(&trained).unwrap();
    assert_eq!(p.sim_settings(), &cfg.sim);
    assert_eq!(p.config(), Some(&cfg));
    assert_eq!(p.model.expansion().params(), &komp);
    assert_eq!(p.model.l0(), 0.01);
    assert_eq!(p.provenance.seed, cfg.seed);
    assert_eq!(p.provenance.steps, 100);
    // A composite records the simulator settings but no training config.
    let composite = dir.join("composite.knaf");
    PolicyFile {
        model: m.clone(),
        provenance: Provenance::composite("1 + 2", 7, cfg.sim.clone()),
    }
    .save(&composite)
    .unwrap();
    let p = PolicyFile::load(&composite).unwrap();
    assert_eq!(p.sim_settings(), &cfg.sim);
    assert_eq!(p.config(), None);
    // Settings that contradict the recorded config are refused.
    let mut provenance = Provenance::trained("a world", 100, cfg.clone());
    provenance.sim = knaf::SimSettings::default();
    let bad = dir.join("contradiction.knaf");
    PolicyFile {
        model: m,
        provenance,
    }
    .save(&bad)
    .unwrap();
    let e = PolicyFile::load(&bad).unwrap_err().to_string();
    assert!(
        e.contains("contradiction.knaf") && e.contains("simulator settings"),
        "{e}"
    );
}

#[test]
fn version_2_policy_files_still_load_with_no_setting_changes() {
    // Version 2's layout: the provenance without `changes`, the config as TOML text.
    #[derive(serde::Serialize)]
    struct ProvenanceV2 {
        source: String,
        seed: u64,
        steps: u64,
        crate_version: String,
        sim: knaf::SimSettings,
        config: Option<String>,
    }
    #[derive(serde::Serialize)]
    struct PolicyV2 {
        model: Knaf,
        provenance: ProvenanceV2,
    }
    let cfg = small_config(100);
    let m = small_model();
    let v2 = PolicyV2 {
        model: m.clone(),
        provenance: ProvenanceV2 {
            source: "a world".into(),
            seed: cfg.seed,
            steps: 100,
            crate_version: "0.1.0".into(),
            sim: cfg.sim.clone(),
            config: Some(cfg.to_toml()),
        },
    };
    let dir = std::env::temp_dir().join(format!("knaf-v2-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("v2.knaf");
    std::fs::write(
        &path,
        rkhs::file::encode(knaf::POLICY_KIND, 2, &v2).unwrap(),
    )
    .unwrap();
    let p = PolicyFile::load(&path).unwrap();
    assert_eq!(encode(&p.model), encode(&m));
    assert_eq!(p.config(), Some(&cfg));
    assert_eq!(p.provenance.steps, 100);
    assert!(p.provenance.changes.is_empty());
    // The current version keeps the changes.
    let mut provenance = Provenance::trained("a world", 100, cfg.clone());
    provenance.changes.push(knaf::SettingChange {
        step: 50,
        field: "beta".into(),
        old: "0.25".into(),
        new: "0.1".into(),
    });
    PolicyFile {
        model: m,
        provenance: provenance.clone(),
    }
    .save(&path)
    .unwrap();
    assert_eq!(PolicyFile::load(&path).unwrap().provenance, provenance);
}
