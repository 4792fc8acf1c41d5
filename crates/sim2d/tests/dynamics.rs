//! Unicycle integration against the closed form, crash detection at contact, rewards, step
//! limits and determinism.

mod common;

use std::f64::consts::PI;

use common::{repo_path, square_room};
use sim2d::pose::wrap_angle;
use sim2d::{CrashRule, Env, EnvParams, Pose, ResetMode, SensorProfile, World};

/// The textbook closed form of a constant-(v, w) arc, w != 0.
fn arc(p: Pose, v: f64, w: f64, t: f64) -> Pose {
    let yaw = p.yaw + w * t;
    Pose::new(
        p.x + v / w * (yaw.sin() - p.yaw.sin()),
        p.y - v / w * (yaw.cos() - p.yaw.cos()),
        wrap_angle(yaw),
    )
}

fn close(a: Pose, b: Pose, tol: f64) -> bool {
    (a.x - b.x).abs() < tol && (a.y - b.y).abs() < tol && wrap_angle(a.yaw - b.yaw).abs() < tol
}

#[test]
fn steps_follow_the_closed_form_arc() {
    let start = Pose::new(0.3, -0.2, 0.7);
    for &(v, w) in &[(0.15, 0.3), (0.15, -0.3), (1.0, 2.5), (0.15, 0.01)] {
        let mut p = start;
        for k in 1..=400 {
            p = p.advance(v, w, 0.1);
            let want = arc(start, v, w, 0.1 * f64::from(k));
            assert!(
                close(p, want, 1e-9),
                "v {v} w {w} step {k}: {p:?} vs {want:?}"
            );
        }
    }
}

#[test]
fn straight_line_and_tiny_turn_rates_are_stable() {
    let start = Pose::new(1.0, 2.0, -0.4);
    let p = (0..100).fold(start, |p, _| p.advance(0.15, 0.0, 0.1));
    let d = 0.15 * 10.0;
    assert!(close(
        p,
        Pose::new(1.0 + d * (-0.4f64).cos(), 2.0 + d * (-0.4f64).sin(), -0.4),
        1e-12
    ));
    // w = 1e-9: the closed form v/w (...) loses digits; the series form must not.
    let q = start.advance(0.15, 1e-9, 0.1);
    let r = start.advance(0.15, 0.0, 0.1);
    assert!((q.x - r.x).abs() < 1e-12 && (q.y - r.y).abs() < 1e-12);
    // Just either side of the series cut-off agree with the closed form.
    for w in [0.999, 1.001, 1.0, 0.3, 0.01] {
        let a = start.advance(0.15, w, 0.1);
        assert!(close(a, arc(start, 0.15, w, 0.1), 1e-14), "w {w}");
    }
}

#[test]
fn fine_euler_integration_converges_to_the_arc() {
    let start = Pose::new(0.0, 0.0, 0.0);
    let (v, w, dt) = (0.15, 0.3, 0.1);
    let n = 100_000;
    let h = dt / f64::from(n);
    let mut e = start;
    for _ in 0..n {
        e = Pose::new(
            e.x + v * h * e.yaw.cos(),
            e.y + v * h * e.yaw.sin(),
            e.yaw + w * h,
        );
    }
    assert!(close(start.advance(v, w, dt), e, 1e-7));
}

#[test]
fn env_clips_the_action_and_matches_the_arc() {
    let world = World::load(repo_path("worlds/round.toml")).unwrap();
    let mut env = Env::new(world, EnvParams::default()).unwrap();
    env.reset(Some(1));
    for _ in 0..10 {
        let s = env.step(5.0); // clipped to 0.3
        assert!(!s.terminated);
        assert_eq!(s.reward, 1.0);
    }
    let want = arc(Pose::default(), 0.15, 0.3, 1.0);
    assert!(
        close(env.pose(), want, 1e-12),
        "{:?} vs {want:?}",
        env.pose()
    );
    assert_eq!(env.action_bounds().low, vec![-0.3]);
    assert_eq!(env.action_bounds().high, vec![0.3]);
    assert_eq!(env.observation_dim(), 5);
    assert_eq!(env.observation_bounds().high, vec![20.0; 5]);
}

/// A wall whose face is the line x = 1 (box from x = 1 to 1.2).
fn wall_at_one() -> World {
    World::from_toml_str(
        "name = \"wall\"\n[[box]]\ncx = 1.1\ncy = 0.0\nlength = 0.2\nthickness = 10.0\n",
        "wall.toml",
    )
    .unwrap()
}

#[test]
fn crash_just_before_and_just_after_contact() {
    let mut env = Env::new(wall_at_one(), EnvParams::default()).unwrap();
    // The crash distance is 0.2: contact at x = 0.8.
    for (x, crashed) in [(0.79, false), (0.7999, false), (0.8001, true), (0.81, true)] {
        env.set_pose(Pose::new(x, 0.0, 0.0));
        assert_eq!(env.is_crashed(), crashed, "x = {x}");
    }
    // Facing away (the wall behind the robot) is still a crash under the default rule...
    env.set_pose(Pose::new(0.81, 0.0, PI));
    assert!(env.is_crashed());
    // ...but not under the upstream scan rule, whose 270 degree fan misses the back.
    let scan_rule = EnvParams::builder()
        .profile(SensorProfile::GymGazebo)
        .crash(CrashRule::ScanBelow { distance: 0.2 })
        .build()
        .unwrap();
    let mut upstream = Env::new(wall_at_one(), scan_rule).unwrap();
    upstream.set_pose(Pose::new(0.81, 0.0, PI));
    assert!(!upstream.is_crashed());
    upstream.set_pose(Pose::new(0.81, 0.0, 0.0));
    assert!(upstream.is_crashed());
}

#[test]
fn driving_into_a_wall_crashes_on_the_predicted_step() {
    let mut env = Env::new(wall_at_one(), EnvParams::default()).unwrap();
    env.reset(Some(0));
    // 0.015 m per step from x = 0: the centre passes x = 0.8 on step ceil(0.8 / 0.015) = 54.
    let mut total = 0.0;
    let mut steps = 0;
    loop {
        let s = env.step(0.0);
        steps += 1;
        total += s.reward;
        if s.terminated {
            assert_eq!(s.reward, -200.0);
            break;
        }
        assert!(steps < 100);
    }
    assert_eq!(steps, 54);
    assert_eq!(total, 53.0 - 200.0);
    assert!((env.pose().x - 0.81).abs() < 1e-12);
    assert!(env.is_done());
}

#[test]
#[should_panic(expected = "call reset")]
fn stepping_after_a_crash_is_a_bug() {
    let mut env = Env::new(wall_at_one(), EnvParams::default()).unwrap();
    env.set_pose(Pose::new(0.799, 0.0, 0.0));
    assert!(env.step(0.0).terminated);
    let _ = env.step(0.0);
}

#[test]
fn step_limit_truncates() {
    let params = EnvParams::builder().max_steps(Some(3)).build().unwrap();
    let mut env = Env::new(square_room(""), params).unwrap();
    env.reset(None);
    let outcomes: Vec<_> = (0..3).map(|_| env.step(0.1)).collect();
    assert!(!outcomes[1].truncated);
    assert!(outcomes[2].truncated && !outcomes[2].terminated);
    env.reset(None);
    assert_eq!(env.episode_steps(), 0);
}

fn rollout(env: &mut Env, seed: u64) -> Vec<(Pose, Vec<f64>, f64)> {
    let mut out = Vec::new();
    let mut obs = env.reset(Some(seed));
    for k in 0..600 {
        // A simple wall follower: turn away from the nearer side.
        let a = if obs[0] < obs[4] { 0.3 } else { -0.3 } * if k % 7 == 0 { -1.0 } else { 1.0 };
        let s = env.step(a);
        out.push((env.pose(), s.observation.clone(), s.reward));
        obs = if s.terminated || s.truncated {
            env.reset(None)
        } else {
            s.observation
        };
    }
    out
}

#[test]
fn same_seed_same_trajectory() {
    let mut text = std::fs::read_to_string(repo_path("worlds/maze.toml")).unwrap();
    text.push_str(
        "\n[spawn_region]\nrect = { xmin = -1.0, ymin = -0.5, xmax = 1.0, ymax = 0.5 }\n",
    );
    let world = World::from_toml_str(&text, "maze+region").unwrap();
    let params = EnvParams::builder()
        .reset(ResetMode::SpawnRegion)
        .range_noise(0.01, 42)
        .build()
        .unwrap();
    let mut a = Env::new(world.clone(), params.clone()).unwrap();
    let mut b = Env::new(world, params).unwrap();
    let ra = rollout(&mut a, 9);
    assert_eq!(ra, rollout(&mut b, 9));
    assert_eq!(
        ra,
        rollout(&mut a, 9),
        "reset(Some(seed)) restarts everything"
    );
    assert_ne!(ra, rollout(&mut b, 10));
    // Random resets start off the spawn pose and clear of obstacles.
    let p = ra[0].0;
    assert!(p != Pose::default());
}

#[test]
fn random_resets_stay_in_the_region_and_clear() {
    let room = square_room(
        "[spawn_region]\ndisc = { cx = 0.0, cy = 0.0, r = 1.9 }\nyaw_range = [0.0, 1.0]\n[[circle]]\ncx = 0.0\ncy = 1.0\nr = 0.5\n",
    );
    let params = EnvParams::builder()
        .reset(ResetMode::SpawnRegion)
        .build()
        .unwrap();
    let mut env = Env::new(room, params).unwrap();
    env.reset(Some(5));
    for _ in 0..500 {
        env.reset(None);
        let p = env.pose();
        assert!(p.x.hypot(p.y) <= 1.9 + 1e-12);
        assert!((0.0..=1.0).contains(&p.yaw));
        assert!(env.clearance() >= 0.2);
        assert!(!env.is_crashed());
    }
}

#[test]
fn step_into_agrees_with_step() {
    let world = World::load(repo_path("worlds/circuit2.toml")).unwrap();
    let mut a = Env::new(world.clone(), EnvParams::default()).unwrap();
    let mut b = Env::new(world, EnvParams::default()).unwrap();
    let mut obs = vec![0.0; b.observation_dim()];
    assert_eq!(a.reset(Some(3)), {
        b.reset_into(Some(3), &mut obs);
        obs.clone()
    });
    for k in 0..200 {
        let act = (f64::from(k) * 0.1).sin();
        let s = a.step(act);
        let o = b.step_into(act, &mut obs);
        assert_eq!(s.observation, obs);
        assert_eq!(
            (s.reward, s.terminated, s.truncated),
            (o.reward, o.terminated, o.truncated)
        );
        if o.done() {
            break;
        }
    }
    assert_eq!(a.scan(), b.scan());
}

#[test]
fn step_crash_flag_equals_the_exact_check_over_long_runs() {
    // `step_into` skips the clearance query while a Lipschitz lower bound says the robot is
    // clear; it must flag exactly the steps the exact check flags.
    for name in ["maze", "circuit1"] {
        let world = World::load(repo_path(&format!("worlds/{name}.toml"))).unwrap();
        let mut env = Env::new(world, EnvParams::default()).unwrap();
        let mut obs = env.reset(Some(0));
        let mut crashes = 0;
        for k in 0..20_000u32 {
            let a = if obs[0] < obs[4] { 0.3 } else { -0.3 } * if k % 11 == 0 { -1.0 } else { 1.0 };
            let s = env.step(a);
            assert_eq!(s.terminated, env.is_crashed(), "{name} step {k}");
            assert_eq!(s.terminated, env.clearance() < 0.2, "{name} step {k}");
            obs = s.observation;
            if s.terminated {
                crashes += 1;
                obs = env.reset(None);
            }
        }
        assert!(crashes > 0, "{name}: the test should see crashes");
    }
}
