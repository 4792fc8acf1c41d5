//! The held-out benchmark on a tiny synthetic suite with answers worked out by hand.

use std::path::PathBuf;

use knaf::{Controller, SimSettings};
use lab::Protocol;
use lab::heldout::{self, CONDITIONS, Cell, Entry, Outcome, SuiteWorld};
use sim2d::Pose;

/// A constant turn rate.
struct Constant(f64);

impl Controller for Constant {
    fn state_dim(&self) -> usize {
        5
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn act(&self, _s: &[f64], out: &mut [f64]) {
        out[0] = self.0;
    }
}

/// A 3 x 3 m box (walls 0.1 m thick centred on x, y = +-1.5, inner faces at +-1.45).
fn box_world(dir: &std::path::Path) -> PathBuf {
    let path = dir.join("box.toml");
    let wall = |x0: f64, y0: f64, x1: f64, y1: f64| {
        format!("[[segment]]\nx0 = {x0}\ny0 = {y0}\nx1 = {x1}\ny1 = {y1}\nthickness = 0.1\n")
    };
    let text = format!(
        "name = \"box\"\n{}{}{}{}",
        wall(-1.55, -1.5, 1.55, -1.5),
        wall(-1.55, 1.5, 1.55, 1.5),
        wall(-1.5, -1.55, -1.5, 1.55),
        wall(1.5, -1.55, 1.5, 1.55)
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn suite(dir: &std::path::Path) -> Vec<SuiteWorld> {
    vec![SuiteWorld {
        name: "box".into(),
        family: "test".into(),
        path: box_world(dir),
        starts: vec![
            Pose::new(0.0, 0.0, 0.0),
            Pose::new(0.0, 0.0, std::f64::consts::PI),
        ],
    }]
}

fn entry<'a>(name: &'a str, controller: &'a Constant, sim: &'a SimSettings) -> Entry<'a> {
    Entry {
        name,
        controller,
        sim,
        shield: None,
    }
}

/// A fresh directory for test `name`, with [`suite`] in it.
fn scratch(name: &str) -> (PathBuf, Vec<SuiteWorld>) {
    let d = std::env::temp_dir().join(format!("lab-heldout-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let worlds = suite(&d);
    (d, worlds)
}

#[test]
fn circling_never_crashes_and_driving_straight_crashes_every_84_steps() {
    let (dir, worlds) = scratch("known");
    let (circle, straight) = (Constant(0.3), Constant(0.0));
    let sim = SimSettings::default();
    let entries = [
        Entry {
            name: "circle",
            controller: &circle,
            sim: &sim,
            shield: None,
        },
        Entry {
            name: "straight",
            controller: &straight,
            sim: &sim,
            shield: None,
        },
    ];
    let protocol = Protocol {
        steps: 300,
        seed: 0,
    };
    let out = heldout::run(&worlds, &entries, &CONDITIONS[..1], protocol).unwrap();
    assert_eq!(out.cells.len(), 4);
    // Turning at 0.3 rad/s at 0.15 m/s: a circle of radius 0.5 m, 0.95 m from every wall.
    let c = out.summary(0, 0, |_| true).unwrap();
    assert_eq!((c.mean, c.driven, c.pairs), (300.0, 2, 2));
    // Straight ahead: clearance 1.45 - 0.015 n < 0.2 first at n = 84, so 3 crashes in 300
    // steps from either start, each costing the step's +1 and 200.
    let s = out.summary(1, 0, |_| true).unwrap();
    assert_eq!(s.mean, 300.0 - 3.0 * 201.0);
    assert_eq!((s.worst.crashes, s.driven), (3, 0));
    // Coverage: straight ahead along y = 0 from (0, 0) to x = 1.26 and back to the start
    // after each crash, the 0.5 m cells x in [0, 0.5), [0.5, 1), [1, 1.5); the circle of
    // diameter 1 m crosses more of them, yet few: it never leaves its 1 x 1 m square.
    let cell = |controller, start| {
        out.cells
            .iter()
            .find(|c| (c.controller, c.start) == (controller, start))
            .unwrap()
            .coverage
    };
    assert_eq!(cell(1, 0), 3);
    assert!((4..=9).contains(&cell(0, 0)), "{}", cell(0, 0));
    assert_eq!(
        c.coverage,
        (cell(0, 0) + cell(0, 1)) as f64 / 2.0,
        "the summary's mean"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A test's coverage is the number of distinct 0.5 m cells of every position it visited: for
/// a drive short enough to keep every position, those of its trajectory.
#[test]
fn coverage_counts_the_cells_of_every_position() {
    let (dir, worlds) = scratch("coverage");
    let sim = SimSettings::default();
    for turn in [0.3, 0.1, 0.0, -0.2] {
        let (r, _) = heldout::test_from(
            &Constant(turn),
            &worlds[0].path,
            worlds[0].starts[0],
            &sim,
            &CONDITIONS[0],
            Protocol::default(),
            None,
        )
        .unwrap();
        let cells: std::collections::HashSet<(i64, i64)> = r
            .trajectory
            .iter()
            .map(|&(x, y)| ((x / 0.5).floor() as i64, (y / 0.5).floor() as i64))
            .collect();
        assert_eq!(r.coverage, cells.len() as u64, "turn {turn}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn actuation_noise_is_seeded_and_changes_the_drive() {
    let (dir, worlds) = scratch("noise");
    let straight = Constant(0.0);
    let run = |cond| {
        heldout::test_from(
            &straight,
            &worlds[0].path,
            worlds[0].starts[0],
            &SimSettings::default(),
            cond,
            Protocol {
                steps: 200,
                seed: 3,
            },
            None,
        )
        .unwrap()
        .0
    };
    let clean = run(&CONDITIONS[0]);
    let noisy = run(&CONDITIONS[2]);
    assert_eq!(run(&CONDITIONS[2]).trajectory, noisy.trajectory);
    assert_ne!(clean.trajectory, noisy.trajectory);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn summaries_count_driven_pairs_per_controller_and_condition() {
    let cell = |controller, world, start, reward| Cell {
        controller,
        condition: 0,
        world,
        start,
        reward,
        crashes: 0,
        overridden: 0,
        coverage: 0,
    };
    let w = |name: &str, family: &str| SuiteWorld {
        name: name.into(),
        family: family.into(),
        path: PathBuf::new(),
        starts: vec![Pose::new(0.0, 0.0, 0.0); 2],
    };
    let out = Outcome {
        names: vec!["a".into(), "b".into()],
        shielded: vec![false, false],
        conditions: CONDITIONS[..1].to_vec(),
        worlds: vec![w("x", "open-room"), w("y", "paper")],
        cells: vec![
            cell(0, 0, 0, 1000.0),
            cell(0, 0, 1, 799.0),
            cell(0, 1, 0, 798.0),
            cell(0, 1, 1, -203.0),
            cell(1, 0, 0, 1000.0),
            cell(1, 0, 1, 1000.0),
            cell(1, 1, 0, 1000.0),
            cell(1, 1, 1, 1000.0),
        ],
        protocol: Protocol {
            steps: 1000,
            seed: 0,
        },
        worst: vec![None, None],
    };
    let a = out.summary(0, 0, |_| true).unwrap();
    assert_eq!((a.driven, a.pairs), (2, 4));
    assert_eq!(a.mean, (1000.0 + 799.0 + 798.0 - 203.0) / 4.0);
    assert_eq!(
        (a.worst.world, a.worst.start, a.worst.reward),
        (1, 1, -203.0)
    );
    assert_eq!(a.share(), 0.5);
    let held_out = out.summary(0, 0, |w| !w.is_control()).unwrap();
    assert_eq!((held_out.driven, held_out.pairs), (2, 2));
    assert_eq!(out.summary(1, 0, |_| true).unwrap().driven, 4);
    assert!(out.summary(0, 1, |_| true).is_none());
}

#[test]
fn tests_start_at_the_start_pose_whatever_resets_the_policy_trained_with() {
    let (dir, worlds) = scratch("resets");
    let circle = Constant(0.3);
    let trained_with = SimSettings {
        reset: sim2d::ResetMode::Viable,
        ..SimSettings::default()
    };
    for (start, pose) in worlds[0].starts.iter().enumerate() {
        let r = heldout::test_from(
            &circle,
            &worlds[0].path,
            *pose,
            &trained_with,
            &CONDITIONS[0],
            Protocol { steps: 10, seed: 0 },
            None,
        )
        .unwrap()
        .0;
        assert_eq!(r.trajectory[0], (pose.x, pose.y), "start {start}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn outcomes_tested_apart_and_inserted_equal_one_run_over_all() {
    let (_dir, worlds) = scratch("insert");
    let sim = SimSettings::default();
    let (a, b, c) = (Constant(0.3), Constant(0.0), Constant(-0.3));
    let entry = |name, controller| entry(name, controller, &sim);
    let conditions = &CONDITIONS[..2];
    let p = Protocol::default();
    let all = heldout::run(
        &worlds,
        &[entry("a", &a), entry("b", &b), entry("c", &c)],
        conditions,
        p,
    )
    .unwrap();
    let mut parts =
        heldout::run(&worlds, &[entry("a", &a), entry("c", &c)], conditions, p).unwrap();
    let middle = heldout::run(&worlds, &[entry("b", &b)], conditions, p).unwrap();
    parts.insert(1, middle.clone()).unwrap();
    assert_eq!(parts.names, all.names);
    assert_eq!(parts.cells, all.cells);
    let worst = |o: &Outcome| -> Vec<_> {
        o.worst
            .iter()
            .map(|w| w.as_ref().map(|w| (w.cell, w.result.trajectory.clone())))
            .collect()
    };
    assert_eq!(worst(&parts), worst(&all));
    // Driving straight crashes, circling does not: the inserted controller's cells moved too.
    assert!(
        parts.summary(1, 0, |_| true).unwrap().driven
            < parts.summary(0, 0, |_| true).unwrap().driven
    );

    let mut other = heldout::run(&worlds, &[entry("a", &a)], &CONDITIONS[..1], p).unwrap();
    assert!(other.insert(0, middle.clone()).is_err(), "other conditions");
    assert!(other.insert(5, middle).is_err(), "past the end");
}

#[test]
fn behind_the_shield_straight_ahead_never_crashes_and_the_overrides_are_counted() {
    let (dir, worlds) = scratch("shield");
    let straight = Constant(0.0);
    let sim = SimSettings::default();
    let shield = heldout::default_shield(&sim).unwrap();
    let entries = [
        Entry {
            name: "straight",
            controller: &straight,
            sim: &sim,
            shield: None,
        },
        Entry {
            name: "straight+shield",
            controller: &straight,
            sim: &sim,
            shield: Some(&shield),
        },
    ];
    let protocol = Protocol {
        steps: 600,
        seed: 0,
    };
    let out = heldout::run(&worlds, &entries, &CONDITIONS, protocol).unwrap();
    for condition in 0..CONDITIONS.len() {
        // Unshielded: a crash every 84 steps (clean; about as often with noise).
        let plain = out.summary(0, condition, |_| true).unwrap();
        assert!(plain.worst.crashes >= 5, "{plain:?}");
        assert_eq!(plain.overridden, 0);
        // Shielded, under every condition: no crash, and some commands replaced (straight
        // ahead reaches a wall within 13 s from either start), but not most of them.
        let s = out.summary(1, condition, |_| true).unwrap();
        let crashes: u64 = out
            .cells
            .iter()
            .filter(|c| c.controller == 1 && c.condition == condition)
            .map(|c| c.crashes)
            .sum();
        assert_eq!((crashes, s.mean, s.driven), (0, 600.0, 2), "{s:?}");
        assert!(s.overridden > 0 && s.overridden < 2 * 600, "{s:?}");
    }
    // The report names the share replaced and the cells visited.
    let (md, csv) = lab::report::heldout(&out);
    assert!(
        md.contains("steps the shield replaced: held-out / control"),
        "{md}"
    );
    // A share for the shielded controller (held-out / control), none for the other.
    let row = |name: &str| {
        md.lines()
            .find(|l| l.starts_with(&format!("| {name} |")))
            .unwrap()
            .to_string()
    };
    assert!(row("straight+shield").contains("% / "), "{md}");
    assert!(row("straight").ends_with("| - |"), "{md}");
    assert!(md.contains("| cells visited |"), "{md}");
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .ends_with(",overridden,coverage")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_shield_for_another_robot_is_refused() {
    let (dir, worlds) = scratch("shield-robot");
    let sim = SimSettings::default();
    let other = sim2d::Shield::new(
        &sim2d::ShieldParams::default(),
        &sim2d::RobotParams {
            speed: 0.3,
            ..sim2d::RobotParams::default()
        },
        0.2,
    )
    .unwrap();
    let e = heldout::test_from(
        &Constant(0.0),
        &worlds[0].path,
        worlds[0].starts[0],
        &sim,
        &CONDITIONS[0],
        Protocol { steps: 10, seed: 0 },
        Some(&other),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("shield") && e.contains("0.3"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_seeded_reset_restarts_the_shields_scan_noise_and_bad_noise_is_refused() {
    use knaf::Environment;
    let (dir, worlds) = scratch("shield-reseed");
    let sim = SimSettings {
        range_noise: 0.05,
        ..SimSettings::default()
    };
    let params = sim.params(0).unwrap();
    let shield = heldout::default_shield(&sim).unwrap();
    // Built with seeds 1 and 7, both reset with seed 7: the same drive, step for step.
    let drive = |built: u64| {
        let w = heldout::world_from(&worlds[0].path, worlds[0].starts[0]).unwrap();
        let env = sim2d::Env::new(w, params.clone()).unwrap();
        let mut env = knaf::Shielded::new(env, &shield, &params, 0.05, built).unwrap();
        let mut obs = vec![0.0; env.observation_dim()];
        env.reset(Some(7), &mut obs);
        let mut trace = Vec::new();
        for _ in 0..300 {
            let t = env.step(&[0.0], &mut obs);
            trace.push((obs.clone(), t.terminated));
            if t.terminated {
                env.reset(None, &mut obs);
            }
        }
        (trace, env.overrides())
    };
    let (a, b) = (drive(1), drive(7));
    assert!(a.1.0 > 0, "the shield stepped in");
    assert_eq!(a, b);
    for bad in [-0.01, f64::NAN] {
        let e = sim2d::ShieldScan::new(&shield, bad, 0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("range_noise"), "{e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The worst case an outcome keeps is its summary's worst cell, and its trajectory is that
/// test's: drawing it needs no second test.
#[test]
fn the_worst_case_kept_is_the_summarys_with_its_own_trajectory() {
    let (dir, worlds) = scratch("worst");
    let sim = SimSettings::default();
    // Left circles drive; a slight right turn crashes from one start sooner than the other.
    let (circle, drift) = (Constant(0.3), Constant(-0.05));
    let p = Protocol::default();
    let out = heldout::run(
        &worlds,
        &[entry("circle", &circle, &sim), entry("drift", &drift, &sim)],
        &CONDITIONS,
        p,
    )
    .unwrap();
    assert_eq!(out.worst.len(), 2);
    for (c, controller) in [&circle, &drift].into_iter().enumerate() {
        let s = out.summary(c, 0, |w| !w.is_control()).unwrap();
        let w = out.worst[c].as_ref().unwrap();
        assert_eq!(w.cell, s.worst, "controller {c}");
        let again = heldout::test_from(
            controller,
            &worlds[0].path,
            worlds[0].starts[s.worst.start],
            &sim,
            &CONDITIONS[0],
            p,
            None,
        )
        .unwrap()
        .0;
        assert_eq!(w.result.reward, again.reward);
        assert_eq!(w.result.trajectory, again.trajectory);
    }
    let pictures = out.worst_pictures().unwrap();
    let names: Vec<&str> = pictures.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["worst-circle.svg", "worst-drift.svg"]);
    assert!(pictures[1].1.contains("drift: worst held-out case"));
    // Control worlds keep no worst case.
    let control = vec![SuiteWorld {
        family: "paper".into(),
        ..worlds[0].clone()
    }];
    let out = heldout::run(
        &control,
        &[entry("circle", &circle, &sim)],
        &CONDITIONS[..1],
        p,
    )
    .unwrap();
    assert!(out.worst[0].is_none());
    std::fs::remove_dir_all(&dir).unwrap();
}
