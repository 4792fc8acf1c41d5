//! `episode_steps`: training episodes truncated after so many steps; absent, nothing
//! changes in the config's bytes; 0 is refused naming the key.

use knaf::{Environment, SimSettings, TrainConfig};

fn world() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../worlds/round.toml")
}

#[test]
fn episodes_are_truncated_after_episode_steps() {
    let mut env = SimSettings::default()
        .env_with_limit(&world(), 0, Some(30))
        .unwrap();
    let mut obs = vec![0.0; Environment::observation_dim(&env)];
    Environment::reset(&mut env, Some(0), &mut obs);
    for step in 1..=30 {
        // A gentle turn from the spawn of Round: no crash in 3 s.
        let t = Environment::step(&mut env, &[0.05], &mut obs);
        assert!(!t.terminated, "step {step}");
        assert_eq!(t.truncated, step == 30, "step {step}");
    }
    let plain = SimSettings::default().env(&world(), 0).unwrap();
    let mut plain = plain;
    Environment::reset(&mut plain, Some(0), &mut obs);
    for _ in 0..30 {
        assert!(!Environment::step(&mut plain, &[0.05], &mut obs).truncated);
    }
}

#[test]
fn episode_steps_zero_is_refused_and_absent_writes_nothing() {
    let dir = std::env::temp_dir().join(format!("knaf-episode-steps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let e = TrainConfig::load(&file("zero.toml", "episode_steps = 0\n"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("zero.toml") && e.contains("episode_steps"),
        "{e}"
    );
    let text = TrainConfig::default().to_toml();
    assert!(!text.contains("episode_steps"), "{text}");
    let c = TrainConfig::load(&file("two.toml", "episode_steps = 2000\n")).unwrap();
    assert_eq!(c.episode_steps, Some(2000));
    assert!(c.to_toml().contains("episode_steps = 2000"));
    std::fs::remove_dir_all(&dir).unwrap();
}
