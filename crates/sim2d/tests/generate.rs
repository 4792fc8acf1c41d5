//! Generated worlds: every family gives loading, closed, drivable worlds; generation is a pure
//! function of its inputs; bad parameters are named errors; and the drivability check tells
//! drivable worlds from undrivable ones and keeps a real robot out of crashes.

use std::f64::consts::TAU;

use proptest::prelude::*;
use sim2d::error::GenProblem;
use sim2d::{
    Drivability, Env, EnvParams, Error, Family, FamilyParams, LatticeParams, Pose, World, generate,
};

/// Independent re-check of a generated world, from its file text only.
fn check_world_file(family: Family, seed: u64, text: &str) {
    let world = World::from_toml_str(text, "generated.toml").expect("the file loads");
    let source = world.source().expect("a source line");
    let prefix = format!("generated: family={family} seed={seed} params=");
    assert!(source.starts_with(&prefix), "source {source:?}");
    assert!(world.spawn_region().is_some(), "a spawn region");
    let spawn = world.spawn();
    assert!(world.clearance(spawn.x, spawn.y) >= 0.25, "spawn clearance");
    let [x0, y0, x1, y1] = world.bounds();
    let range = (x1 - x0).hypot(y1 - y0) + 1.0;
    for i in 0..360 {
        let a = TAU * f64::from(i) / 360.0;
        assert!(
            world
                .cast_ray(spawn.x, spawn.y, a.cos(), a.sin(), range)
                .is_some(),
            "{family} seed {seed}: the ray at {i} degrees escapes"
        );
    }
    let d = Drivability::check(&world, &LatticeParams::default()).unwrap();
    let r = d.report();
    assert!(r.enclosed, "{family} seed {seed}: not enclosed");
    assert!(r.spawn_viable, "{family} seed {seed}: spawn not viable");
    assert!(r.viable_fraction > 0.2, "{family} seed {seed}: {r:?}");
}

fn gen_and_check(family: Family, seed: u64) {
    let g = generate("t", &FamilyParams::defaults(family), seed)
        .unwrap_or_else(|e| panic!("{family} seed {seed}: {e}"));
    check_world_file(family, seed, &g.to_toml());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2))]

    /// Every family's defaults make a valid world, whatever the seed.
    #[test]
    fn every_family_makes_valid_worlds(seed in any::<u64>()) {
        for family in Family::ALL {
            gen_and_check(family, seed);
        }
    }
}

#[test]
fn same_seed_same_bytes_other_seed_other_world() {
    for family in Family::ALL {
        let p = FamilyParams::defaults(family);
        let a = generate("w", &p, 1).unwrap();
        let b = generate("w", &p, 1).unwrap();
        let c = generate("w", &p, 2).unwrap();
        assert_eq!(a.to_toml(), b.to_toml(), "{family}");
        assert_ne!(
            (
                &a.spec.boxes,
                &a.spec.polygons,
                &a.spec.circles,
                a.spec.spawn
            ),
            (
                &c.spec.boxes,
                &c.spec.polygons,
                &c.spec.circles,
                c.spec.spawn
            ),
            "{family}: seeds 1 and 2 gave the same world"
        );
    }
}

#[test]
fn parameters_change_the_world_and_are_recorded() {
    let mut p = FamilyParams::defaults(Family::CorridorLoop);
    p.set("lane_width", 1.7).unwrap();
    let g = generate("w", &p, 5).unwrap();
    assert!(g.to_toml().contains("lane_width=1.7"));
    let d = generate("w", &FamilyParams::defaults(Family::CorridorLoop), 5).unwrap();
    assert_ne!(g.spec.polygons, d.spec.polygons);
}

fn problem(e: Error) -> GenProblem {
    match e {
        Error::Generate(p) => p,
        other => panic!("expected a generation error, got {other}"),
    }
}

#[test]
fn params_help_lists_every_parameter_of_every_family() {
    for family in Family::ALL {
        let help = family.params_help();
        let mut lines = help.lines();
        assert_eq!(lines.next(), Some(format!("{family} parameters:").as_str()));
        let rows: Vec<&str> = lines.collect();
        assert_eq!(rows.len(), family.params_info().len(), "{help}");
        for (row, p) in rows.iter().zip(family.params_info()) {
            assert!(
                row.starts_with(&format!("  {:<14} default {}", p.name, p.default)),
                "{row}"
            );
            assert_eq!(row.contains(" whole "), p.integer, "{row}");
            assert!(row.ends_with(p.doc.trim()), "{row}");
        }
    }
    let help = Family::OpenRoom.params_help();
    assert!(help.starts_with(
        "open-room parameters:\n  width          default 6      [3, 8]           Room width (inside the walls), metres.\n"
    ), "{help}");
    assert!(help.contains(
        "\n  cylinders      default 5      [0, 16] whole    Cylinders to place (fewer if they do not fit).\n"
    ), "{help}");
}

#[test]
fn bad_parameters_are_named_errors() {
    assert!(matches!(
        "maze".parse::<Family>(),
        Err(GenProblem::UnknownFamily { name, .. }) if name == "maze"
    ));
    let mut p = FamilyParams::defaults(Family::CorridorLoop);
    let e = p.set("lane", 1.0).unwrap_err();
    assert!(matches!(&e, GenProblem::UnknownParam { name, .. } if name == "lane"));
    assert!(
        e.to_string().contains("lane_width"),
        "lists the known names: {e}"
    );
    let e = p.set("lane_width", 0.6).unwrap_err();
    assert_eq!(
        e,
        GenProblem::OutOfRange {
            family: "corridor-loop",
            name: "lane_width",
            value: 0.6,
            min: 1.0,
            max: 2.0
        }
    );
    assert!(e.to_string().contains("[1, 2]"), "{e}");
    assert!(matches!(
        p.set("corners", 6.5),
        Err(GenProblem::BadValue {
            name: "corners",
            ..
        })
    ));
    assert!(matches!(
        p.set_str("size", "big"),
        Err(GenProblem::BadValue { name: "size", .. })
    ));
    assert!(matches!(
        p.set_str("sise", "big"),
        Err(GenProblem::UnknownParam { .. })
    ));
    // Impossible together, each in range.
    let mut j = FamilyParams::defaults(Family::Junctions);
    j.set("pocket", 2.5).unwrap();
    j.set("pitch", 2.5).unwrap();
    let e = problem(generate("w", &j, 0).unwrap_err());
    assert!(
        matches!(e, GenProblem::Infeasible { name: "pitch", .. }),
        "{e}"
    );
    let mut z = FamilyParams::defaults(Family::Zigzag);
    z.set("bend_deg", 60.0).unwrap();
    assert!(matches!(
        problem(generate("w", &z, 0).unwrap_err()),
        GenProblem::Infeasible {
            name: "bend_deg",
            ..
        }
    ));
    // A field set directly, bypassing `set`, is still checked.
    let FamilyParams::OpenRoom(mut o) = FamilyParams::defaults(Family::OpenRoom) else {
        unreachable!()
    };
    o.gap = 0.3;
    assert!(matches!(
        problem(generate("w", &FamilyParams::OpenRoom(o), 0).unwrap_err()),
        GenProblem::OutOfRange { name: "gap", .. }
    ));
}

/// A closed square loop: an island `[-a, a]^2` inside walls whose inner faces are at
/// `+-(a + lane)`; spawn on the south lane heading east.
fn square_loop(a: f64, lane: f64) -> World {
    let b = a + lane;
    let t = 0.15;
    let text = format!(
        r#"
name = "square-loop"
[spawn]
x = 0.0
y = {south}
yaw = 0.0
[[polygon]]
points = [[{na}, {na}], [{a}, {na}], [{a}, {a}], [{na}, {a}]]
[[box]]
cx = 0.0
cy = {sy}
length = {len}
thickness = {t}
[[box]]
cx = 0.0
cy = {ny}
length = {len}
thickness = {t}
[[box]]
cx = {sy}
cy = 0.0
length = {len}
thickness = {t}
yaw = 1.5707963267948966
[[box]]
cx = {ny}
cy = 0.0
length = {len}
thickness = {t}
yaw = 1.5707963267948966
"#,
        south = -(a + 0.5 * lane),
        na = -a,
        sy = -(b + 0.5 * t),
        ny = b + 0.5 * t,
        len = 2.0 * b + 2.0 * t,
    );
    World::from_toml_str(&text, "square-loop.toml").unwrap()
}

/// A closed box room `[0, length] x [-width/2, width/2]`, spawn at x = 1 heading +x (toward
/// the far end).
fn dead_end_room(length: f64, width: f64) -> World {
    let (hw, t) = (0.5 * width, 0.15);
    let mut text = String::from("name = \"dead-end\"\n[spawn]\nx = 1.0\ny = 0.0\nyaw = 0.0\n");
    // South, north, west, east: centre lines from (x0, y0) to (x1, y1).
    for (x0, y0, x1, y1) in [
        (-t, -hw - 0.5 * t, length + t, -hw - 0.5 * t),
        (-t, hw + 0.5 * t, length + t, hw + 0.5 * t),
        (-0.5 * t, -hw - t, -0.5 * t, hw + t),
        (length + 0.5 * t, -hw - t, length + 0.5 * t, hw + t),
    ] {
        text +=
            &format!("[[segment]]\nx0 = {x0}\ny0 = {y0}\nx1 = {x1}\ny1 = {y1}\nthickness = {t}\n");
    }
    World::from_toml_str(&text, "dead-end.toml").unwrap()
}

#[test]
fn a_wide_loop_is_drivable_and_a_narrow_one_is_not() {
    let params = LatticeParams::default();
    let wide = Drivability::check(&square_loop(1.5, 1.4), &params).unwrap();
    assert!(wide.report().spawn_viable, "{:?}", wide.report());
    assert!(wide.report().enclosed);
    let narrow = Drivability::check(&square_loop(1.5, 0.6), &params).unwrap();
    assert!(!narrow.report().spawn_viable, "{:?}", narrow.report());
    assert_eq!(narrow.report().viable_states, 0);
    assert!(narrow.report().free_states > 0, "the lane has free states");
}

#[test]
fn a_dead_end_too_tight_to_turn_in_is_not_drivable() {
    let params = LatticeParams::default();
    // 1 m wide: a U-turn needs a 1 m circle plus the crash distance on both sides.
    let tight = Drivability::check(&dead_end_room(6.0, 1.0), &params).unwrap();
    assert!(!tight.report().spawn_viable, "{:?}", tight.report());
    assert!(tight.report().enclosed);
    // 2.2 m wide: the robot can circle.
    let roomy = Drivability::check(&dead_end_room(6.0, 2.2), &params).unwrap();
    assert!(roomy.report().spawn_viable, "{:?}", roomy.report());
}

#[test]
fn an_open_world_is_not_enclosed() {
    // The square loop's south wall removed: the free space leaks off the lattice.
    let w = World::from_toml_str(
        "name = \"open\"\n[spawn]\nx = 0.0\ny = 0.0\n[[box]]\ncx = 0.0\ncy = 1.0\nlength = 4.0\nthickness = 0.15\n",
        "open.toml",
    )
    .unwrap();
    let d = Drivability::check(&w, &LatticeParams::default()).unwrap();
    assert!(!d.report().enclosed);
}

/// Drives the real simulator with the kernel's own controller: at each transition, the turn
/// rate of the nearest lattice state's safe transition closest to straight.
fn kernel_drive(world: &World, d: &Drivability, start: Pose, transitions: usize) -> usize {
    let mut env = Env::new(world.clone(), EnvParams::default()).unwrap();
    env.reset(None);
    env.set_pose(start);
    for t in 0..transitions {
        let rates = d.viable_turn_rates(env.pose());
        assert!(!rates.is_empty(), "left the kernel at transition {t}");
        let w = rates
            .iter()
            .copied()
            .min_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap();
        for _ in 0..d.params().steps {
            if env.step(w).terminated {
                return t;
            }
        }
    }
    transitions
}

#[test]
fn the_kernel_keeps_a_real_robot_driving() {
    for (family, seed) in [(Family::Zigzag, 3), (Family::Junctions, 4)] {
        let g = generate("w", &FamilyParams::defaults(family), seed).unwrap();
        let d = &g.drivability;
        let mut starts = d.viable_poses(3, 9);
        starts.push(g.world.spawn());
        for start in starts {
            assert!(d.is_viable(start));
            assert_eq!(
                kernel_drive(&g.world, d, start, 120),
                120,
                "{family} from {start:?}"
            );
        }
    }
}

#[test]
fn viable_poses_are_distinct_seeded_and_viable() {
    let d = Drivability::check(&square_loop(1.5, 1.4), &LatticeParams::default()).unwrap();
    let a = d.viable_poses(20, 4);
    assert_eq!(a, d.viable_poses(20, 4));
    assert_ne!(a, d.viable_poses(20, 5));
    assert_eq!(a.len(), 20);
    for (i, p) in a.iter().enumerate() {
        assert!(d.is_viable(*p));
        assert!(a[..i].iter().all(|q| q != p), "repeated pose");
    }
    assert_eq!(
        d.viable_poses(usize::MAX, 0).len(),
        d.report().viable_states
    );
}

#[test]
fn bad_lattice_parameters_are_errors() {
    let w = square_loop(1.5, 1.4);
    let p = LatticeParams {
        cell: 0.001,
        ..LatticeParams::default()
    };
    let e = Drivability::check(&w, &p).unwrap_err();
    assert!(e.to_string().contains("cell"), "{e}");
}
