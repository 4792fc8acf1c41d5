//! Training with the shield in the loop (`[shielded_training]`, issue 23 part 3): the robot
//! executes the shield's commands, the model also learns a penalised terminal transition for
//! each command the shield replaced, the periodic tests run the policy alone, and a resumed
//! run continues bit for bit.

mod common;

use std::path::{Path, PathBuf};

use common::{encode, round_env};
use knaf::{
    Checkpoint, Environment, Error, Observer, ShieldedTraining, TrainConfig, Trainer, Transition,
};

fn config(steps: u64, penalty: Option<f64>) -> TrainConfig {
    TrainConfig {
        max_steps: steps,
        test_interval: 1_000,
        test_steps: 300,
        checkpoint_interval: 700,
        tests_to_pass: 0,
        seed: 7,
        shielded_training: penalty.map(|penalty| ShieldedTraining { penalty }),
        ..TrainConfig::default()
    }
}

/// Writes a world file into `dir`: a square box of half-side `half` metres with the spawn at
/// the centre facing east, and a wall across the box `wall` metres east of the spawn (none
/// for `None`).
fn boxed_world(dir: &Path, name: &str, half: f64, wall: Option<f64>) -> PathBuf {
    let side = |n: &str, x0: f64, y0: f64, x1: f64, y1: f64| {
        format!(
            "[[segment]]\nname = \"{n}\"\nx0 = {x0}\ny0 = {y0}\nx1 = {x1}\ny1 = {y1}\n\
             thickness = 0.1\n\n"
        )
    };
    let h = half;
    let mut text = format!(
        "name = \"{name}\"\nsource = \"knaf shielded-training test\"\n\n[spawn]\nx = 0.0\n\
         y = 0.0\nyaw = 0.0\n\n"
    );
    text += &side("south", -h, -h, h, -h);
    text += &side("east", h, -h, h, h);
    text += &side("north", h, h, -h, h);
    text += &side("west", -h, h, -h, -h);
    if let Some(x) = wall {
        text += &side("across", x, -h, x, h);
    }
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn env_of(world: &Path) -> sim2d::Env {
    sim2d::Env::from_file(world, sim2d::EnvParams::builder().build().unwrap()).unwrap()
}

#[test]
fn the_table_is_optional_its_penalty_checked_and_written_only_when_given() {
    let dir = tempfile::tempdir().unwrap();
    let load = |text: &str| {
        let path = dir.path().join("c.toml");
        std::fs::write(&path, text).unwrap();
        TrainConfig::load(&path)
    };
    let c = load("[shielded_training]\n").unwrap();
    assert_eq!(
        c.shielded_training,
        Some(ShieldedTraining { penalty: -200.0 })
    );
    assert!(c.to_toml().contains("[shielded_training]"));
    assert_eq!(load(&c.to_toml()).unwrap(), c);
    let c = load("[shielded_training]\npenalty = -50.0\n").unwrap();
    assert_eq!(c.shielded_training.unwrap().penalty, -50.0);
    let plain = TrainConfig::default();
    assert!(!plain.to_toml().contains("shielded_training"));
    for bad in ["5.0", "nan", "-inf"] {
        let e = load(&format!("[shielded_training]\npenalty = {bad}\n"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("c.toml: shielded_training.penalty: must be finite and <= 0"),
            "{bad}: {e}"
        );
    }
    let e = load("[shielded_training]\npenalti = -1.0\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("penalti"), "{e}");
    // A config built in code gets the same check.
    let e = config(10, Some(1.0)).validate().unwrap_err().to_string();
    assert!(e.contains("shielded_training.penalty"), "{e}");
}

/// In an open box the shield never replaces a command of a short run: the shielded run learns
/// exactly what the unshielded one does (no penalised transition without a replacement).
#[test]
fn a_run_whose_commands_the_shield_never_replaces_learns_as_an_unshielded_one() {
    let dir = tempfile::tempdir().unwrap();
    // A 200 m box with a wall 19.9 m behind the spawn, so that the lidar (20 m) sees
    // something (a spawn that sees nothing is refused).
    let world = boxed_world(dir.path(), "open", 100.0, Some(-19.9));
    let mut plain = Trainer::new(config(2_000, None), env_of(&world), None).unwrap();
    plain.run(&mut knaf::Silent).unwrap();
    let mut shielded = Trainer::new(config(2_000, Some(-200.0)), env_of(&world), None).unwrap();
    shielded.run(&mut knaf::Silent).unwrap();
    assert_eq!(shielded.state().interventions, 0);
    assert!(encode(shielded.model()) == encode(plain.model()));
    assert_eq!(shielded.episodes(), plain.episodes());
}

/// With a wall a metre ahead of the spawn the shield soon replaces a command. Up to that step
/// the shielded runs learn exactly what the unshielded one does; at that step, and only then,
/// they also learn the penalised transition, which pulls the value of its state down by about
/// the step size times the penalty (more for a harsher one). Over a longer run the
/// replacements are counted per episode.
#[test]
fn replaced_commands_are_learned_with_the_penalty_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let world = boxed_world(dir.path(), "walled", 3.0, Some(1.0));
    let env = env_of(&world);
    let run = |steps, penalty| {
        let mut t = Trainer::new(config(steps, penalty), env.clone(), None).unwrap();
        t.run(&mut knaf::Silent).unwrap();
        t
    };
    // The first step whose command the shield replaces (counts only grow with the steps).
    let (mut lo, mut hi) = (0, 400);
    assert!(run(hi, Some(-200.0)).state().interventions > 0);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if run(mid, Some(-200.0)).state().interventions > 0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    assert!(
        hi > 1,
        "the first command was replaced: the world does not test this"
    );
    let before = [None, Some(-200.0), Some(-20.0)].map(|p| encode(run(hi - 1, p).model()));
    assert!(before[0] == before[1] && before[1] == before[2]);
    let s = run(hi - 1, None).state().obs.clone();
    let [plain, harsh, mild] = [None, Some(-200.0), Some(-20.0)].map(|p| run(hi, p));
    assert_eq!(harsh.state().interventions, 1);
    let v = |t: &Trainer<sim2d::Env>| t.model().value(&s);
    let (v_plain, v_harsh, v_mild) = (v(&plain), v(&harsh), v(&mild));
    let alpha = 0.25;
    assert!(
        v_harsh < v_mild - 0.5 * alpha * 180.0 && v_mild < v_plain - 0.5 * alpha * 20.0,
        "V(s): penalty -200 {v_harsh}, -20 {v_mild}, unshielded {v_plain}"
    );

    let (plain, shielded) = (run(3_000, None), run(3_000, Some(-200.0)));
    let st = shielded.state();
    assert!(st.interventions > 0);
    let per_episode: u64 = shielded.episodes().iter().map(|e| e.interventions).sum();
    assert_eq!(per_episode + st.episode_interventions, st.interventions);
    // The tests count them too, each since the one before (the last test is the last step).
    let per_test: u64 = shielded.tests().iter().map(|t| t.interventions).sum();
    assert_eq!(per_test, st.interventions);
    assert!(plain.tests().iter().all(|t| t.interventions == 0));
    assert!(plain.episodes().iter().all(|e| e.interventions == 0));
    assert_eq!(plain.state().interventions, 0);
}

/// The periodic tests (and `test_now`) drive the policy alone: the trainer's test environment
/// is not behind the shield.
#[test]
fn the_tests_run_the_policy_without_the_shield() {
    let dir = tempfile::tempdir().unwrap();
    let world = boxed_world(dir.path(), "blocked", 3.0, Some(0.45));
    let env = env_of(&world);
    let mut t = Trainer::new(config(1_000, Some(-200.0)), env.clone(), None).unwrap();
    t.run(&mut knaf::Silent).unwrap();
    let alone = knaf::evaluate(t.model(), &mut env.clone(), 300, 7).unwrap();
    let shield = sim2d::Shield::for_env(&sim2d::ShieldParams::default(), env.params()).unwrap();
    let mut behind = knaf::Shielded::new(env.clone(), &shield, env.params(), 0.0, 7).unwrap();
    let shielded = knaf::evaluate(t.model(), &mut behind, 300, 7).unwrap();
    assert!(behind.overrides().0 > 0, "the shield had nothing to do");
    assert_ne!(alone, shielded);
    assert_eq!(t.test_now().unwrap(), alone);
    let last = t.tests().last().unwrap();
    assert_eq!((last.reward, last.crashes), (alone.reward, alone.crashes));
}

/// Checkpoints taken mid-episode, the shield's manoeuvre under way, resume to the bytes of
/// the uninterrupted run, intervention counts included: in the Round world and in a box with
/// a wall where the shield replaces commands all the time.
#[test]
fn a_shielded_run_resumes_bit_for_bit() {
    struct Grab(Option<Checkpoint>);
    impl Observer for Grab {
        fn checkpoint(&mut self, c: &Checkpoint) -> knaf::Result<()> {
            if self.0.is_none() {
                self.0 = Some(c.clone());
            }
            Ok(())
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let walled = env_of(&boxed_world(dir.path(), "walled", 3.0, Some(1.0)));
    let cases = [(round_env(), 1_500), (walled.clone(), 300), (walled, 1_100)];
    for (env, interval) in cases {
        let cfg = TrainConfig {
            checkpoint_interval: interval,
            ..config(3_000, Some(-200.0))
        };
        let mut full = Trainer::new(cfg, env.clone(), None).unwrap();
        let mut grab = Grab(None);
        full.run(&mut grab).unwrap();
        assert!(full.state().interventions > 0);
        let ck = grab.0.unwrap();
        assert!(
            ck.state.episode_steps > 0,
            "the checkpoint is at an episode's start"
        );
        let path = dir.path().join("ck.knaf");
        ck.save(&path).unwrap();
        let mut resumed = Trainer::resume(Checkpoint::load(&path).unwrap(), env).unwrap();
        resumed.run(&mut knaf::Silent).unwrap();
        assert_eq!(resumed.step(), full.step());
        assert!(
            encode(resumed.model()) == encode(full.model()),
            "resumed at {interval}: the model differs"
        );
        assert_eq!(resumed.episodes(), full.episodes());
        assert_eq!(resumed.state().interventions, full.state().interventions);
    }
}

/// An environment with no robot has nothing for a shield to scan.
#[test]
fn an_environment_without_a_robot_is_refused_naming_the_table() {
    #[derive(Clone)]
    struct Line;
    impl Environment for Line {
        fn observation_dim(&self) -> usize {
            1
        }
        fn action_bounds(&self) -> (Vec<f64>, Vec<f64>) {
            (vec![-1.0], vec![1.0])
        }
        fn reset(&mut self, _seed: Option<u64>, obs: &mut [f64]) {
            obs[0] = 0.0;
        }
        fn step(&mut self, _a: &[f64], obs: &mut [f64]) -> Transition {
            obs[0] = 0.0;
            Transition {
                reward: 0.0,
                terminated: false,
                truncated: false,
            }
        }
    }
    impl knaf::Resumable for Line {
        fn save_state(&self) -> Vec<f64> {
            Vec::new()
        }
        fn restore_state(&mut self, _s: &[f64]) -> knaf::Result<()> {
            Ok(())
        }
    }
    let cfg = TrainConfig {
        bandwidth: vec![0.5],
        ..config(10, Some(-200.0))
    };
    match Trainer::new(cfg, Line, None) {
        Err(e @ Error::Config { what, .. }) => {
            assert_eq!(what, "shielded_training");
            assert!(e.to_string().contains("robot"), "{e}");
        }
        other => panic!("expected a config error, got {:?}", other.map(|_| ())),
    }
}

/// `configs/generalist.toml` is `configs/generalist-unshielded.toml` plus the table and the
/// episode limit that shielded training needs.
#[test]
fn the_generalist_config_is_the_unshielded_one_with_the_table() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let plain = TrainConfig::load(&dir.join("generalist-unshielded.toml")).unwrap();
    let shielded = TrainConfig::load(&dir.join("generalist.toml")).unwrap();
    assert_eq!(
        shielded,
        TrainConfig {
            shielded_training: Some(ShieldedTraining::default()),
            episode_steps: Some(2000),
            ..plain
        }
    );
}
