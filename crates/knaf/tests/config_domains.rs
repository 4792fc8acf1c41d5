//! Regression: config values outside their domain were accepted (`eps = 0`, negative `beta`,
//! `range_noise = nan`, `bellman_window = 1e18`, ...), the wrong field was blamed (`floor =
//! nan` reported as a bad `decay`), and messages printed hundreds of digits without the file.

use knaf::{Domain, Error, Schedule, Shape, TrainConfig};

/// Loads `body` from a config file and returns the error message (which must name the file).
fn load_error(body: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad-config.toml");
    std::fs::write(&path, body).unwrap();
    let e = TrainConfig::load(&path).expect_err(body).to_string();
    assert!(
        e.starts_with(&path.display().to_string()),
        "{body}: no file in {e:?}"
    );
    e
}

/// `body` is rejected naming `field` (after the file name), and the message is short.
fn rejects(body: &str, field: &str) -> String {
    let e = load_error(body);
    assert!(
        e.contains(&format!(": {field}: ")),
        "{body}: expected field {field} in {e:?}"
    );
    assert!(e.len() < 300, "{body}: long message {e:?}");
    e
}

#[test]
fn every_field_out_of_its_domain_is_rejected_by_name() {
    let cases = [
        ("eps = 0.0", "eps"),
        ("eps = -1.0", "eps"),
        ("beta = -0.25", "beta"),
        ("zeta = -0.001", "zeta"),
        ("alpha = -0.5", "alpha"),
        ("noise = -0.2", "noise"),
        ("l0 = -0.01", "l0"),
        ("l0 = 0.0", "l0"),
        ("l0 = inf", "l0"),
        ("gamma = 1.0", "gamma"),
        ("lambda = -1e-6", "lambda"),
        ("noise_correlation = 1.0", "noise_correlation"),
        ("density_tolerance = 0.0", "density_tolerance"),
        ("test_steps = 0", "test_steps"),
        ("test_steps = 1000000000", "test_steps"),
        ("test_interval = 0", "test_interval"),
        ("checkpoint_interval = 0", "checkpoint_interval"),
        ("bellman_window = 0", "bellman_window"),
        ("bellman_window = 1000000000000000000", "bellman_window"),
        ("bandwidth = []", "bandwidth"),
        ("bandwidth = [0.75, -1.0]", "bandwidth[1]"),
        ("bandwidth = [1e-200]", "bandwidth[0]"),
        ("[sim]\nrange_noise = -1.0", "sim.range_noise"),
        ("[sim]\nrange_noise = nan", "sim.range_noise"),
        ("[sim]\nspeed = -0.15", "sim.speed"),
        ("[sim]\ndt = 0.0", "sim.dt"),
        ("[sim]\nmax_turn_rate = nan", "sim.max_turn_rate"),
        ("[sim]\nmax_range = -20.0", "sim.max_range"),
        (
            "[sim]\ncrash = { rule = \"clearance\", distance = -0.2 }",
            "sim.crash.distance",
        ),
        (
            "alpha = { kind = \"exponential\", initial = 0.5, decay = 0.9, floor = nan }",
            "alpha.floor",
        ),
        (
            "alpha = { kind = \"exponential\", initial = 0.5, decay = 1.5 }",
            "alpha.decay",
        ),
        (
            "beta = { kind = \"linear\", initial = 0.5, final = -0.1, start = 0, stop = 10 }",
            "beta.final",
        ),
        (
            "beta = { kind = \"linear\", initial = 0.5, final = 0.1, start = 10, stop = 10 }",
            "beta.stop",
        ),
        (
            "zeta = { kind = \"power\", initial = 0.1, t0 = 0.0, power = 1.0 }",
            "zeta.t0",
        ),
        (
            "zeta = { kind = \"power\", initial = 0.1, t0 = 1.0, power = -1.0 }",
            "zeta.power",
        ),
        // The budget decays to 0 without a floor.
        (
            "eps = { kind = \"exponential\", initial = 3.0, decay = 0.999 }",
            "eps.floor",
        ),
        // A power law that underflows to 0 before the last step.
        (
            "eps = { kind = \"power\", initial = 3.0, t0 = 1.0, power = 100.0 }",
            "eps",
        ),
    ];
    for (body, field) in cases {
        rejects(body, field);
    }
}

#[test]
fn messages_use_short_numbers() {
    let e = rejects("bandwidth = [1e-200]", "bandwidth[0]");
    assert!(e.ends_with("got 1e-200"), "{e}");
    let e = rejects("bellman_window = 1000000000000000000", "bellman_window");
    assert!(e.ends_with("got 1e18"), "{e}");
    let e = rejects("[sim]\nrange_noise = nan", "sim.range_noise");
    assert!(e.ends_with("got NaN"), "{e}");
    let e = rejects(
        "alpha = { kind = \"exponential\", initial = 0.5, decay = 0.9, floor = nan }",
        "alpha.floor",
    );
    assert!(!e.contains("decay"), "{e}");
}

#[test]
fn configs_built_in_code_get_the_same_checks() {
    let cfg = TrainConfig {
        eps: 0.0.into(),
        ..TrainConfig::default()
    };
    match cfg.validate() {
        Err(Error::ConfigValue { field, .. }) => assert_eq!(field, "eps"),
        r => panic!("{r:?}"),
    }
    let mut cfg = TrainConfig::default();
    cfg.sim.range_noise = f64::NAN;
    match cfg.validate() {
        Err(Error::ConfigValue { field, .. }) => assert_eq!(field, "sim.range_noise"),
        r => panic!("{r:?}"),
    }
    // The simulator settings alone refuse to build an environment too.
    assert!(cfg.sim.params(0).is_err());
    let cfg = TrainConfig {
        bellman_window: u64::MAX,
        ..TrainConfig::default()
    };
    assert!(cfg.validate().is_err());
}

#[test]
fn valid_configs_still_load() {
    TrainConfig::default().validate().unwrap();
    TrainConfig::paper().validate().unwrap();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    for f in std::fs::read_dir(root).unwrap() {
        let path = f.unwrap().path();
        TrainConfig::load(&path).unwrap_or_else(|e| panic!("{e}"));
    }
    // Domain edges that are allowed: zero step sizes and noise, a floor of 0 where 0 is
    // allowed, a power law whose limit is 0 but never reached.
    let cfg = TrainConfig {
        alpha: 0.0.into(),
        noise: 0.0.into(),
        zeta: Schedule::Shaped(Shape::Exponential {
            initial: 0.001,
            decay: 0.999,
            floor: 0.0,
        }),
        eps: Schedule::Shaped(Shape::Power {
            initial: 3.0,
            t0: 1e4,
            power: 0.5,
        }),
        ..TrainConfig::default()
    };
    cfg.validate().unwrap();
}

#[test]
fn domains_contain_what_they_say() {
    assert!(Domain::Positive.contains(1e-300));
    assert!(!Domain::Positive.contains(0.0));
    assert!(Domain::NonNegative.contains(0.0));
    assert!(!Domain::NonNegative.contains(-0.0 - 1e-300));
    for d in [Domain::Finite, Domain::NonNegative, Domain::Positive] {
        assert!(!d.contains(f64::NAN));
        assert!(!d.contains(f64::INFINITY));
    }
}

/// A `[shield]` table sets the shield a policy runs behind: every key optional, unknown keys
/// and values out of their domain refused naming the field; without it the config writes no
/// table, so it reads (and hashes) as before.
#[test]
fn a_shield_table_is_optional_checked_and_written_only_when_given() {
    let dir = std::env::temp_dir().join(format!("knaf-shield-table-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let load = |text: &str| {
        let path = dir.join("c.toml");
        std::fs::write(&path, text).unwrap();
        TrainConfig::load(&path)
    };
    let c = load("[shield]\nhorizon = 50\n").unwrap();
    let shield = c.shield.clone().unwrap();
    assert_eq!(shield.horizon, 50);
    assert_eq!(shield.rays, sim2d::ShieldParams::default().rays);
    assert_eq!(c.shield_params(), shield);
    assert!(c.to_toml().contains("[shield]"));
    assert_eq!(load(&c.to_toml()).unwrap(), c);
    let plain = TrainConfig::default();
    assert!(!plain.to_toml().contains("shield"));
    assert_eq!(plain.shield_params(), sim2d::ShieldParams::default());
    let e = load("[shield]\nhorizn = 50\n").unwrap_err().to_string();
    assert!(e.contains("horizn"), "{e}");
    let e = load("[shield]\nmargin = -1.0\n").unwrap_err().to_string();
    assert!(e.contains("margin"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
