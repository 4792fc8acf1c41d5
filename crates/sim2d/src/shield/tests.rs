//! Unit tests of the filter's decisions in a walled box, and of its settings' errors.

use super::*;
use crate::world::World;

fn shield() -> Shield {
    Shield::new(&ShieldParams::default(), &RobotParams::default(), 0.2).unwrap()
}

fn boxed(spawn: (f64, f64, f64), extra: &str) -> World {
    let mut text = format!(
        "name = \"box\"\nspawn = {{ x = {}, y = {}, yaw = {} }}\n",
        spawn.0, spawn.1, spawn.2
    );
    // Walls 0.2 m thick, their inner faces 2.9 m from the centre.
    for (cx, cy, length, thickness) in [
        (0.0, 3.0, 6.2, 0.2),
        (0.0, -3.0, 6.2, 0.2),
        (3.0, 0.0, 0.2, 6.2),
        (-3.0, 0.0, 0.2, 6.2),
    ] {
        text +=
            &format!("[[box]]\ncx = {cx}\ncy = {cy}\nlength = {length}\nthickness = {thickness}\n");
    }
    text += extra;
    World::from_toml_str(&text, "test").unwrap()
}

#[test]
fn open_space_passes_the_command() {
    let s = shield();
    let w = boxed((-2.0, 0.0, 0.0), "");
    let scan = s.lidar().scan(&w, w.spawn());
    let v = s.filter(&scan, 0.1, &mut s.state());
    assert_eq!(
        v,
        Verdict {
            action: 0.1,
            overridden: false,
            survival: 200
        }
    );
}

#[test]
fn a_wall_ahead_is_turned_away_from_in_time() {
    let s = shield();
    let robot = RobotParams::default();
    // 1 m from the east wall's face, facing it: straight ahead crashes within 6 s.
    let w = boxed((1.9, 0.0, 0.0), "");
    let mut state = s.state();
    let mut pose = w.spawn();
    let mut first = None;
    for k in 0..200 {
        let scan = s.lidar().scan(&w, pose);
        let v = s.filter(&scan, 0.0, &mut state);
        if v.overridden && first.is_none() {
            first = Some((k, v));
        }
        pose = pose.advance(robot.speed, v.action, robot.dt);
        assert!(
            !w.is_within(pose.x, pose.y, 0.2),
            "crashed at step {k}: {pose:?}"
        );
    }
    let (k, v) = first.expect("overridden");
    // Not at once (a turn later still clears the wall), and to a turn that clears it for the
    // whole horizon.
    assert!(k > 5, "{k} {v:?}");
    assert!(v.action.abs() > 0.05 && v.survival == 200, "{v:?}");
}

#[test]
fn straight_ahead_with_the_filter_never_crashes_in_a_furnished_box() {
    let s = shield();
    let w = boxed(
        (-2.0, -2.0, 0.7),
        "[[box]]\ncx = -0.05\ncy = -0.15\nlength = 0.9\nthickness = 0.9\n\
         [[circle]]\ncx = 1.5\ncy = 1.6\nr = 0.3\n",
    );
    let robot = RobotParams::default();
    let mut state = s.state();
    let mut pose = w.spawn();
    let mut overridden = 0;
    for _ in 0..3000 {
        let scan = s.lidar().scan(&w, pose);
        let v = s.filter(&scan, 0.0, &mut state);
        overridden += usize::from(v.overridden);
        pose = pose.advance(robot.speed, v.action, robot.dt);
        assert!(!w.is_within(pose.x, pose.y, 0.2), "crashed at {pose:?}");
    }
    assert!(overridden > 0);
    // Without the filter the same command crashes.
    let mut pose = w.spawn();
    let crashed = (0..3000).any(|_| {
        pose = pose.advance(robot.speed, 0.0, robot.dt);
        w.is_within(pose.x, pose.y, 0.2)
    });
    assert!(crashed);
}

#[test]
fn inside_the_narrow_margin_a_turn_towards_the_wall_is_replaced() {
    let s = shield();
    // 0.25 m from the east wall's face and heading north along it: the next pose is
    // inside every hit's narrow disc, so no manoeuvre clears the grid.
    let w = boxed((2.65, 0.0, std::f64::consts::FRAC_PI_2), "");
    let scan = s.lidar().scan(&w, w.spawn());
    // Turning right, towards the wall, is replaced by the nearest turn rate that does not
    // bring the robot nearer it: straight ahead.
    let v = s.filter(&scan, -0.3, &mut s.state());
    assert!(v.overridden && v.action == 0.0 && v.survival == 0, "{v:?}");
    // A turn away already is kept.
    let v = s.filter(&scan, 0.3, &mut s.state());
    assert!(!v.overridden && v.action == 0.3, "{v:?}");
}

#[test]
fn bad_settings_are_named() {
    let robot = RobotParams::default();
    let with = |change: fn(&mut ShieldParams)| {
        let mut p = ShieldParams::default();
        change(&mut p);
        p
    };
    for (p, name) in [
        (with(|p| p.rays = 0), "shield rays"),
        (with(|p| p.horizon = 1), "shield horizon"),
        (with(|p| p.cell = 0.0), "shield cell"),
        (with(|p| p.margin = -0.1), "shield margin"),
        // Settings whose tables would not fit in memory are refused before anything of
        // their size is allocated.
        (with(|p| p.rays = 1_000_000_000), "shield rays"),
        (with(|p| p.horizon = 1_000_000), "shield horizon"),
        (with(|p| p.cell = 1e-300), "obstacle grid"),
        (with(|p| p.margin = 1e300), "obstacle grid"),
        (
            with(|p| {
                p.horizon = 5000;
                p.candidates = 64;
                p.cell = 0.5;
            }),
            "manoeuvre table",
        ),
    ] {
        let e = Shield::new(&p, &robot, 0.2).unwrap_err().to_string();
        assert!(e.contains(name), "{e}");
    }
    // A huge crash distance too.
    let e = Shield::new(&ShieldParams::default(), &robot, 1e300)
        .unwrap_err()
        .to_string();
    assert!(e.contains("obstacle grid"), "{e}");
}

/// A dead-end lane 1.2 m wide (inner faces at y = +-0.6), closed 2 m ahead of the robot at
/// the origin facing +x and open 3 m behind it: too narrow to turn round in.
fn lane() -> World {
    let mut text = String::from("name = \"lane\"\nspawn = { x = 0.0, y = 0.0, yaw = 0.0 }\n");
    for (cx, cy, length, thickness) in [
        (0.0, 0.7, 6.0, 0.2),
        (0.0, -0.7, 6.0, 0.2),
        (2.1, 0.0, 0.2, 1.6),
    ] {
        text +=
            &format!("[[box]]\ncx = {cx}\ncy = {cy}\nlength = {length}\nthickness = {thickness}\n");
    }
    World::from_toml_str(&text, "test").unwrap()
}

/// The verdicts on `command` at the lane's spawn under the defaults changed by `change`.
fn in_lane(command: f64, change: impl Fn(&mut ShieldParams)) -> Verdict {
    let mut p = ShieldParams::default();
    change(&mut p);
    let s = Shield::new(&p, &RobotParams::default(), 0.2).unwrap();
    let w = lane();
    let scan = s.lidar().scan(&w, w.spawn());
    s.filter(&scan, command, &mut s.state())
}

#[test]
fn a_shorter_pass_fraction_passes_what_is_clear_that_long() {
    // No manoeuvre clears 20 s in the lane (the best, 12.4 s); straight ahead's more than 5.
    let full = in_lane(0.0, |p| p.pass_fraction = 1.0);
    assert!(full.overridden && full.survival < 200, "{full:?}");
    let default = in_lane(0.0, |_| {});
    assert!(default.overridden && default.survival < 150, "{default:?}");
    let short = in_lane(0.0, |p| p.pass_fraction = 0.25);
    assert!(!short.overridden && short.survival >= 50, "{short:?}");
    // Not a pass for everything: nothing clears 13 s.
    let longer = in_lane(0.0, |p| p.pass_fraction = 0.65);
    assert!(longer.overridden, "{longer:?}");
}

#[test]
fn a_fine_replacement_changes_the_command_less() {
    let coarse = in_lane(-0.2, |_| {});
    let fine = in_lane(-0.2, |p| p.fine = true);
    assert!(coarse.overridden && fine.overridden);
    // The candidates are multiples of 0.075 rad/s: -0.3 is the nearest that lasts longest;
    // a level between candidates, -0.28125, lasts as long.
    assert_eq!(coarse.action, -0.3);
    assert!((fine.action + 0.28125).abs() < 1e-12, "{fine:?}");
    assert_eq!(fine.survival, coarse.survival);
}

#[test]
fn a_pass_fraction_outside_0_1_is_refused() {
    for bad in [0.0, -0.5, 1.01, f64::NAN, f64::INFINITY] {
        let p = ShieldParams {
            pass_fraction: bad,
            ..ShieldParams::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("shield pass_fraction"), "{bad}: {e}");
    }
    let p = ShieldParams {
        pass_fraction: 1.0,
        ..ShieldParams::default()
    };
    assert!(p.validate().is_ok());
}

/// What every cell of the grid is by definition, stamped disc by disc from every hit (none
/// skipped): the answer [`Shield::status`] must give, worked out lazily from its buckets.
fn stamped(s: &Shield, scan: &[f64]) -> Vec<u32> {
    let side = 2 * s.half + 1;
    let mut out = vec![CLEAR; (side * side) as usize];
    let h = s.params.cell;
    for (&r, &(c, sn)) in scan.iter().zip(&s.ray_dirs) {
        if !r.is_finite() || r > s.reach || r >= s.lidar.params().max_range {
            continue;
        }
        let (ax, ay) = (
            (r * c / h).round() as i64 + s.half,
            (r * sn / h).round() as i64 + s.half,
        );
        for (table, value) in [(&s.strict, WIDE), (&s.lenient, NARROW)] {
            let rad = (table.len() / 2) as i64;
            for dy in -rad..=rad {
                let w = table[(dy + rad) as usize];
                for dx in -w..=w {
                    let (x, y) = (ax + dx, ay + dy);
                    if (0..side).contains(&x) && (0..side).contains(&y) {
                        let v = &mut out[(y * side + x) as usize];
                        *v = (*v).max(value);
                    }
                }
            }
        }
    }
    out
}

#[test]
fn every_cell_is_what_stamping_every_disc_gives() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let world = boxed(
        (0.0, 0.0, 0.0),
        "[[box]]\ncx = 1.0\ncy = 0.4\nlength = 0.3\nthickness = 0.3\n\
         [[box]]\ncx = -1.2\ncy = -1.5\nlength = 1.0\nthickness = 0.1\n",
    );
    // Small cells (more of them per disc) and the default; scans of the box from random
    // poses, and random ranges with misses and non-finite readings among them.
    for cell in [0.03, 0.017] {
        let s = Shield::new(
            &ShieldParams {
                cell,
                ..ShieldParams::default()
            },
            &RobotParams::default(),
            0.2,
        )
        .unwrap();
        let mut state = s.state();
        for k in 0..8 {
            let scan: Vec<f64> = if k % 2 == 0 {
                let pose = Pose::new(
                    rng.random_range(-2.5..2.5),
                    rng.random_range(-2.5..2.5),
                    rng.random_range(-PI..PI),
                );
                s.lidar().scan(&world, pose)
            } else {
                (0..s.lidar().scan_len())
                    .map(|_| match rng.random_range(0..20) {
                        0 => f64::INFINITY,
                        1 => f64::NAN,
                        2 => 25.0,
                        _ => rng.random_range(0.0..4.0),
                    })
                    .collect()
            };
            s.mark(&scan, &mut state);
            let want = stamped(&s, &scan);
            let narrow = want.iter().filter(|&&v| v == NARROW).count();
            assert!(
                narrow > 0 && narrow < want.len(),
                "scan {k}: {narrow} narrow cells"
            );
            // Asked in a scrambled order, twice (the second answers come from the memo).
            let mut order: Vec<usize> = (0..want.len()).collect();
            for i in (1..order.len()).rev() {
                order.swap(i, rng.random_range(0..=i));
            }
            for _ in 0..2 {
                for &c in &order {
                    assert_eq!(s.status(&mut state.grid, c), want[c], "cell {c}, scan {k}");
                }
            }
        }
    }
}

/// A corridor 1.2 m wide along +x (inner faces at y = +-0.6) that bends left into a leg
/// 1.2 m wide going up (inner faces at x = 0.5 and 1.7): too narrow to turn round in
/// anywhere. The robot at `(-0.4, -0.3)`, near the floor, faces the bend.
fn bend() -> World {
    let mut text = String::from("name = \"bend\"\nspawn = { x = -0.4, y = -0.3, yaw = 0.0 }\n");
    for (cx, cy, length, thickness) in [
        // The horizontal leg's floor, its ceiling up to the bend, its closed end.
        (-0.6, -0.7, 4.8, 0.2),
        (-1.25, 0.7, 3.5, 0.2),
        (-3.1, 0.0, 0.2, 1.6),
        // The vertical leg's outer and inner walls, and its closed top.
        (1.8, 2.15, 0.2, 5.9),
        (0.4, 2.65, 0.2, 4.1),
        (1.1, 5.1, 1.6, 0.2),
    ] {
        text +=
            &format!("[[box]]\ncx = {cx}\ncy = {cy}\nlength = {length}\nthickness = {thickness}\n");
    }
    World::from_toml_str(&text, "test").unwrap()
}

#[test]
fn manoeuvres_round_a_corner_pass_what_follows_the_bend() {
    let w = bend();
    let at = |corners: bool| {
        let p = ShieldParams {
            pass_fraction: 1.0,
            corners,
            ..ShieldParams::default()
        };
        let s = Shield::new(&p, &RobotParams::default(), 0.2).unwrap();
        let scan = s.lidar().scan(&w, w.spawn());
        s.filter(&scan, 0.0, &mut s.state())
    };
    // Straight ahead leads to a pose from which no manoeuvre of one or two turn rates stays
    // clear for 20 s (the best, 19 s); one that goes on, turns through 45 or 90 degrees and
    // goes straight up the leg does.
    let plain = at(false);
    assert!(
        plain.overridden && plain.survival < 200,
        "without corners: {plain:?}"
    );
    let corners = at(true);
    assert!(!corners.overridden && corners.action == 0.0, "{corners:?}");
    assert_eq!(corners.survival, 200, "{corners:?}");
}
