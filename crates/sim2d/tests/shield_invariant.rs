//! The default shield's stated invariant, as a property: without noise, a command that passes
//! at one step leaves the robot a manoeuvre that still passes at the next, unless the scan
//! shows something new.
//!
//! Exactly what is checked: in rectangular rooms of four walls (nothing can hide there: the
//! free space is convex, every wall point is in sight and there is no corner between two rays
//! to miss, so the next scan shows nothing new but the same walls sampled a step along), from
//! a random pose of the room's viability kernel (jittered within its lattice cell and yaw bin)
//! the robot drives 80 steps behind the default shield, with fresh state at the start, under
//! seeded random commands (straight ahead most of the time, so that it meets walls and the
//! shield acts). At every step whose verdict's manoeuvre clears the pass check (`survival >=
//! pass`, `pass` the [`ShieldParams::pass_fraction`] of the horizon: the command passed, or a
//! candidate that clears the whole horizon replaced it, with the wide margin), the robot
//! drives that verdict's turn rate, and at the next step, whatever the command, the filter
//! still finds a manoeuvre clear for at least `min(pass, survival - 1)` steps (a new one that
//! passes, or the one under way, whose turn rates after its first step the state keeps,
//! clear of the narrow margin: the wide discs are 2 sqrt 2 cells larger than the narrow ones,
//! which covers the grid lying differently at the next pose); and the robot never crashes.
//!
//! With wide discs as large as the narrow ones this fails within a few cases. (Among
//! obstacles that hide others, pillars or convex corners, the scan does show new things: about
//! one passing step in a hundred is followed by a shorter manoeuvre there.)

use std::f64::consts::PI;
use std::sync::OnceLock;

use proptest::prelude::*;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use sim2d::{
    Drivability, EnvParams, LatticeParams, Pose, RobotParams, Shield, ShieldParams, Verdict, World,
};

struct Case {
    shield: Shield,
    worlds: Vec<(World, Vec<Pose>)>,
}

/// A `w` x `h` m room of four walls 0.2 m thick, overlapping at the corners.
fn room(w: f64, h: f64) -> World {
    let mut text = String::from("name = \"room\"\nspawn = { x = 0.0, y = 0.0, yaw = 0.0 }\n");
    let (a, b) = (0.5 * w + 0.1, 0.5 * h + 0.1);
    for (cx, cy, length, thickness) in [
        (0.0, b, w + 0.4, 0.2),
        (0.0, -b, w + 0.4, 0.2),
        (a, 0.0, 0.2, h + 0.4),
        (-a, 0.0, 0.2, h + 0.4),
    ] {
        text +=
            &format!("[[box]]\ncx = {cx}\ncy = {cy}\nlength = {length}\nthickness = {thickness}\n");
    }
    World::from_toml_str(&text, "room").unwrap()
}

fn case() -> &'static Case {
    static CASE: OnceLock<Case> = OnceLock::new();
    CASE.get_or_init(|| {
        let env = EnvParams::default();
        let shield = Shield::for_env(&ShieldParams::default(), &env).unwrap();
        let worlds = [room(8.0, 6.0), room(3.0, 3.0), room(5.0, 2.2)]
            .into_iter()
            .map(|world| {
                let name = format!("{:?}", world.bounds());
                let kernel = Drivability::check(&world, &LatticeParams::default()).unwrap();
                let poses = kernel.viable_poses(200, 1);
                assert!(poses.len() >= 20, "{name}: {} poses", poses.len());
                (world, poses)
            })
            .collect();
        Case { shield, worlds }
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn a_passing_command_leaves_a_passing_continuation(
        which in 0usize..3, index in 0usize..200,
        dx in -0.025..0.025f64, dy in -0.025..0.025f64, dyaw in -0.05..0.05f64,
        seed in any::<u64>(),
    ) {
        let Case { shield, worlds } = case();
        let (world, poses) = &worlds[which];
        let p = poses[index % poses.len()];
        let mut pose = Pose::new(p.x + dx, p.y + dy, p.yaw + dyaw);
        let horizon = shield.params().horizon;
        let pass = (shield.params().pass_fraction * horizon as f64).ceil() as usize;
        let robot: RobotParams = *shield.robot();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut state = shield.state();
        let mut passed: Option<Verdict> = None;
        for step in 0..80 {
            let command = if rng.random_bool(0.7) { 0.0 } else { rng.random_range(-0.4..0.4) };
            let v = shield.filter(&shield.lidar().scan(world, pose), command, &mut state);
            if let Some(before) = passed {
                prop_assert!(
                    v.survival >= pass.min(before.survival - 1),
                    "step {step} at {pose:?}: {before:?} passed before, now {command} gives {v:?}"
                );
            }
            passed = (v.survival >= pass).then_some(v);
            pose = robot.step(pose, v.action);
            prop_assert!(!world.is_within(pose.x, pose.y, shield.crash_distance()), "{pose:?}");
            prop_assert!((-PI..=PI).contains(&pose.yaw));
        }
    }
}
