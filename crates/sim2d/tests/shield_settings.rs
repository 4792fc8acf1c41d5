//! The shield's settings as a `[shield]` table, their validation, the check against an
//! environment, and `ShieldScan` filtering exactly as the hand-written scan-noise-filter loop.

mod common;

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use sim2d::{
    CrashRule, EnvParams, Family, FamilyParams, Lidar, Shield, ShieldParams, ShieldScan, generate,
};

/// A config file's shape: a `[shield]` table among others.
#[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    #[serde(default)]
    shield: ShieldParams,
}

#[test]
fn settings_round_trip_through_a_toml_table() {
    let mut p = ShieldParams::default();
    p.rays = 180;
    p.max_range = 12.5;
    p.horizon = 150;
    p.margin = 0.05;
    p.candidates = 7;
    p.cell = 0.04;
    p.unseen_is_free = true;
    let text = toml::to_string(&Config { shield: p.clone() }).unwrap();
    assert!(text.contains("[shield]"), "{text}");
    let back: Config = toml::from_str(&text).unwrap();
    assert_eq!(back.shield, p);
    // An absent table and an empty one are the defaults; a partial one keeps the rest.
    let none: Config = toml::from_str("").unwrap();
    assert_eq!(none.shield, ShieldParams::default());
    let empty: Config = toml::from_str("[shield]\n").unwrap();
    assert_eq!(empty.shield, ShieldParams::default());
    let partial: Config = toml::from_str("[shield]\nhorizon = 120\n").unwrap();
    assert_eq!(partial.shield.horizon, 120);
    assert_eq!(partial.shield.rays, ShieldParams::default().rays);
}

#[test]
fn an_unknown_key_is_refused_naming_it() {
    let e = common::parse_error::<Config>("[shield]\nhorizn = 120\n");
    assert!(e.contains("horizn"), "{e}");
}

#[test]
fn each_out_of_domain_setting_is_refused_naming_it() {
    for (table, name) in [
        ("rays = 0", "shield rays"),
        ("rays = 65536", "shield rays"),
        ("candidates = 1", "shield candidates"),
        ("candidates = 65", "shield candidates"),
        ("horizon = 1", "shield horizon"),
        ("horizon = 10001", "shield horizon"),
        ("cell = 0.0", "shield cell"),
        ("cell = nan", "shield cell"),
        ("max_range = -1.0", "shield max_range"),
        ("max_range = inf", "shield max_range"),
        ("margin = -0.01", "shield margin"),
        ("margin = nan", "shield margin"),
    ] {
        let c: Config = toml::from_str(&format!("[shield]\n{table}\n")).unwrap();
        let e = c.shield.validate().unwrap_err().to_string();
        assert!(e.contains(name), "{table}: {e}");
        // Building refuses them with the same message.
        let env = EnvParams::default();
        let built = Shield::for_env(&c.shield, &env).unwrap_err().to_string();
        assert_eq!(built, e, "{table}");
    }
    ShieldParams::default().validate().unwrap();
    // A negative count is a parse error naming the key.
    let e = common::parse_error::<Config>("[shield]\nrays = -3\n");
    assert!(e.contains("rays"), "{e}");
}

#[test]
fn a_shield_for_another_robot_or_crash_distance_is_refused_naming_the_setting() {
    let env = EnvParams::default();
    let shield = Shield::for_env(&ShieldParams::default(), &env).unwrap();
    shield.check_env(&env).unwrap();
    assert_eq!(shield.robot(), env.robot());
    assert_eq!(shield.crash_distance(), env.crash().distance());
    for (other, field) in [
        (EnvParams::builder().speed(0.2).build().unwrap(), "speed"),
        (
            EnvParams::builder().max_turn_rate(0.5).build().unwrap(),
            "max_turn_rate",
        ),
        (EnvParams::builder().dt(0.05).build().unwrap(), "dt"),
        (EnvParams::builder().radius(0.2).build().unwrap(), "radius"),
        (
            EnvParams::builder()
                .crash(CrashRule::Clearance { distance: 0.25 })
                .build()
                .unwrap(),
            "crash distance",
        ),
    ] {
        let e = shield.check_env(&other).unwrap_err();
        assert!(
            matches!(
                &e,
                sim2d::Error::InvalidParam(sim2d::error::ParamProblem::ShieldMismatch { field: f, .. })
                    if *f == field
            ),
            "{e:?}"
        );
        assert!(e.to_string().contains(field), "{e}");
    }
}

#[test]
fn a_bad_scan_noise_is_refused_naming_it() {
    let shield = Shield::for_env(&ShieldParams::default(), &EnvParams::default()).unwrap();
    for noise in [-0.01, f64::NAN, f64::INFINITY] {
        let e = ShieldScan::new(&shield, noise, 0).unwrap_err().to_string();
        assert!(e.contains("shield range_noise"), "{e}");
    }
}

/// The reference: the shield's lidar scans, the noise is added from the generator seeded
/// with `seed ^ 0x5348_4945_4c44`, the filter decides.
#[test]
fn shield_scan_decides_exactly_as_the_hand_written_loop() {
    let g = generate("loop", &FamilyParams::defaults(Family::CorridorLoop), 5).unwrap();
    let env = EnvParams::default();
    let shield = Shield::for_env(&ShieldParams::default(), &env).unwrap();
    let robot = *env.robot();
    for (noise, seed) in [(0.0, 3), (0.02, 3), (0.02, 4)] {
        let mut scan = ShieldScan::new(&shield, noise, seed).unwrap();
        let noisy = Lidar::new(shield.lidar().params().clone().noise(noise, 0)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5348_4945_4c44);
        let mut state = shield.state();
        let (mut a, mut b) = (g.world.spawn(), g.world.spawn());
        let mut overridden = 0;
        for k in 0..600 {
            // Every 200 steps a new episode: reseeded and forgotten on both sides.
            if k % 200 == 0 && k > 0 {
                scan.reset();
                scan.reseed(seed + k);
                state.reset();
                rng = ChaCha8Rng::seed_from_u64((seed + k) ^ 0x5348_4945_4c44);
            }
            let command = if k % 50 < 25 { 0.0 } else { -0.3 };
            let v = scan.filter(&shield, &g.world, a, command);
            let mut reference = shield.lidar().scan(&g.world, b);
            if noise > 0.0 {
                noisy.add_noise(&mut rng, &mut reference);
            }
            assert_eq!(scan.scan(), &reference[..], "noise {noise} step {k}");
            let w = shield.filter(&reference, command, &mut state);
            assert_eq!(v, w, "noise {noise} step {k}");
            overridden += usize::from(v.overridden);
            a = robot.step(a, v.action);
            b = robot.step(b, w.action);
        }
        assert!(overridden > 0, "noise {noise}: the shield never acted");
    }
}
