//! Every world validation error, and that messages name the file and the problem.

mod common;

use sim2d::error::{Item, ObstacleKind, ParamProblem, WorldProblem};
use sim2d::{CrashRule, Env, EnvParams, Error, LidarParams, ResetMode, World};

const WALL: &str = "[[box]]\nname = \"Wall_1\"\ncx = 2.0\ncy = 0.0\nlength = 2.0\nthickness = 0.15\nyaw = 1.5707963267948966\n";

fn load(body: &str) -> Result<World, Error> {
    World::from_toml_str(&format!("name = \"t\"\n{body}"), "worlds/x.toml")
}

fn problem(body: &str) -> WorldProblem {
    match load(body) {
        Err(Error::InvalidWorld { path, problem }) => {
            assert_eq!(path, "worlds/x.toml");
            problem
        }
        other => panic!("expected an invalid world, got {other:?}"),
    }
}

#[test]
fn message_names_the_file_the_obstacle_and_the_value() {
    let body = format!(
        "{WALL}{WALL}[[box]]\nname = \"Wall_7\"\ncx = 2.0\ncy = 1.0\nlength = 1.0\nthickness = -1\n"
    );
    let err = load(&body).unwrap_err();
    assert_eq!(
        err.to_string(),
        r#"worlds/x.toml: box 3 ("Wall_7"): thickness must be > 0, got -1"#
    );
}

#[test]
fn non_finite_numbers() {
    for (body, field) in [
        (
            "[[box]]\ncx = nan\ncy = 0.0\nlength = 1.0\nthickness = 0.1\n",
            "cx",
        ),
        ("[[circle]]\ncx = 1.0\ncy = inf\nr = 0.1\n", "cy"),
        (
            "[[segment]]\nx0 = 1.0\ny0 = 0.0\nx1 = -inf\ny1 = 0.0\nthickness = 0.1\n",
            "x1",
        ),
        (
            "[[polygon]]\npoints = [[1.0, 0.0], [2.0, nan], [2.0, 1.0]]\n",
            "points",
        ),
    ] {
        match problem(body) {
            WorldProblem::NonFinite {
                field: f,
                item: Item::Obstacle(_),
                ..
            } => {
                assert_eq!(f, field);
            }
            p => panic!("{body}: {p:?}"),
        }
    }
    assert!(matches!(
        problem(&format!("[spawn]\nx = nan\ny = 0.0\n{WALL}")),
        WorldProblem::NonFinite {
            item: Item::Spawn,
            field: "x",
            ..
        }
    ));
}

#[test]
fn non_positive_sizes() {
    for (body, kind, field) in [
        (
            "[[box]]\ncx = 1.0\ncy = 0.0\nlength = 0.0\nthickness = 0.1\n",
            ObstacleKind::Box,
            "length",
        ),
        (
            "[[circle]]\ncx = 1.0\ncy = 1.0\nr = -0.5\n",
            ObstacleKind::Circle,
            "r",
        ),
        (
            "[[segment]]\nx0 = 1.0\ny0 = 0.0\nx1 = 2.0\ny1 = 0.0\nthickness = 0.0\n",
            ObstacleKind::Segment,
            "thickness",
        ),
        (
            "[[segment]]\nx0 = 1.0\ny0 = 0.0\nx1 = 1.0\ny1 = 0.0\nthickness = 0.1\n",
            ObstacleKind::Segment,
            "length",
        ),
    ] {
        match problem(body) {
            WorldProblem::NonPositive {
                item: Item::Obstacle(id),
                field: f,
                ..
            } => {
                assert_eq!((id.kind, id.index, f), (kind, 1, field));
            }
            p => panic!("{body}: {p:?}"),
        }
    }
}

#[test]
fn no_obstacles() {
    assert_eq!(problem(""), WorldProblem::NoObstacles);
}

#[test]
fn bad_polygons() {
    assert!(matches!(
        problem("[[polygon]]\npoints = [[1.0, 0.0], [2.0, 0.0], [1.0, 0.0]]\n"),
        WorldProblem::TooFewPoints { count: 2, .. }
    ));
    assert!(matches!(
        problem("[[polygon]]\npoints = [[1.0, 0.0], [2.0, 1.0], [2.0, 0.0], [1.0, 1.0]]\n"),
        WorldProblem::SelfIntersecting {
            first: 1,
            second: 3,
            ..
        }
    ));
    assert!(matches!(
        problem("[[polygon]]\npoints = [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]\n"),
        WorldProblem::ZeroArea { .. }
    ));
}

#[test]
fn spawn_inside_or_too_close() {
    // Inside the wall.
    match problem(&format!("[spawn]\nx = 2.0\ny = 0.0\n{WALL}")) {
        WorldProblem::SpawnTooClose {
            clearance, nearest, ..
        } => {
            assert_eq!(clearance, 0.0);
            assert_eq!(nearest.name.as_deref(), Some("Wall_1"));
        }
        p => panic!("{p:?}"),
    }
    // Wall face at x = 1.925: 0.19 m away is too close, 0.21 m is fine.
    assert!(matches!(
        problem(&format!("[spawn]\nx = 1.735\ny = 0.0\n{WALL}")),
        WorldProblem::SpawnTooClose { .. }
    ));
    let err = load(&format!("[spawn]\nx = 1.735\ny = 0.0\n{WALL}")).unwrap_err();
    assert!(
        err.to_string()
            .starts_with("worlds/x.toml: spawn pose (1.735, 0)"),
        "{err}"
    );
    assert!(err.to_string().contains(r#"box 1 ("Wall_1")"#), "{err}");
    assert!(load(&format!("[spawn]\nx = 1.715\ny = 0.0\n{WALL}")).is_ok());
    // A larger crash distance in the env re-checks the spawn pose.
    let world = load(&format!("[spawn]\nx = 1.5\ny = 0.0\n{WALL}")).unwrap();
    let params = EnvParams::builder()
        .crash(CrashRule::Clearance { distance: 0.5 })
        .build()
        .unwrap();
    assert!(matches!(
        Env::new(world, params).unwrap_err().world_problem(),
        Some(WorldProblem::SpawnTooClose { .. })
    ));
}

#[test]
fn bad_spawn_regions() {
    assert_eq!(
        problem(&format!("[spawn_region]\n{WALL}")),
        WorldProblem::SpawnRegionShape
    );
    assert_eq!(
        problem(&format!(
            "[spawn_region]\nrect = {{ xmin = 0.0, ymin = 0.0, xmax = 1.0, ymax = 1.0 }}\ndisc = {{ cx = 0.0, cy = 0.0, r = 1.0 }}\n{WALL}"
        )),
        WorldProblem::SpawnRegionShape
    );
    assert!(matches!(
        problem(&format!(
            "[spawn_region]\nrect = {{ xmin = 1.0, ymin = 0.0, xmax = 0.0, ymax = 1.0 }}\n{WALL}"
        )),
        WorldProblem::EmptyRange { field: "x", .. }
    ));
    assert!(matches!(
        problem(&format!(
            "[spawn_region]\ndisc = {{ cx = 0.0, cy = 0.0, r = 1.0 }}\nyaw_range = [1.0, -1.0]\n{WALL}"
        )),
        WorldProblem::EmptyRange {
            field: "yaw_range",
            ..
        }
    ));
    assert!(matches!(
        problem(&format!(
            "[spawn_region]\ndisc = {{ cx = 0.0, cy = 0.0, r = 0.0 }}\n{WALL}"
        )),
        WorldProblem::NonPositive {
            item: Item::SpawnRegion,
            ..
        }
    ));
    // A region entirely inside the wall: nothing passes the crash check.
    assert!(matches!(
        problem(&format!(
            "[spawn_region]\nrect = {{ xmin = 1.95, ymin = -0.5, xmax = 2.05, ymax = 0.5 }}\n{WALL}"
        )),
        WorldProblem::SpawnRegionBlocked { .. }
    ));
    // Random resets without a region.
    let world = load(WALL).unwrap();
    let params = EnvParams::builder()
        .reset(ResetMode::SpawnRegion)
        .build()
        .unwrap();
    assert_eq!(
        Env::new(world, params).unwrap_err().world_problem(),
        Some(&WorldProblem::NoSpawnRegion)
    );
}

#[test]
fn parse_errors_name_the_file() {
    // Unknown field (a typo).
    let err = load("[[box]]\ncx = 2.0\ncy = 0.0\nlength = 2.0\nthicknes = 0.15\n").unwrap_err();
    assert!(matches!(err, Error::Parse { .. }));
    let msg = err.to_string();
    assert!(msg.starts_with("worlds/x.toml: "), "{msg}");
    assert!(msg.contains("thicknes"), "{msg}");
    // Wrong type, missing field, bad syntax.
    for body in [
        "[[circle]]\ncx = \"one\"\ncy = 0.0\nr = 1.0\n",
        "[[circle]]\ncx = 1.0\nr = 1.0\n",
        "[[circle]\ncx = 1.0\n",
        "[spawn]\nx = 0.0\ny = 0.0\nz = 1.0\n",
    ] {
        assert!(matches!(load(body), Err(Error::Parse { .. })), "{body}");
    }
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let err = World::load("/nonexistent/world.toml").unwrap_err();
    assert!(matches!(err, Error::Io { .. }));
    assert!(err.to_string().starts_with("/nonexistent/world.toml: "));
}

#[test]
fn bad_parameters() {
    let cases = [
        EnvParams::builder().speed(f64::NAN).build(),
        EnvParams::builder().speed(-1.0).build(),
        EnvParams::builder().max_turn_rate(0.0).build(),
        EnvParams::builder().dt(-0.1).build(),
        EnvParams::builder().max_steps(Some(0)).build(),
        EnvParams::builder().max_range(-1.0).build(),
        EnvParams::builder().range_noise(-0.1, 0).build(),
        EnvParams::builder()
            .crash(CrashRule::Clearance { distance: 0.0 })
            .build(),
        EnvParams::builder().rewards(f64::INFINITY, -200.0).build(),
        EnvParams::builder()
            .lidar(LidarParams::paper().observation(vec![9]))
            .build(),
    ];
    for (k, c) in cases.into_iter().enumerate() {
        assert!(matches!(c, Err(Error::InvalidParam(_))), "case {k}: {c:?}");
    }
    let err = EnvParams::builder().dt(-0.1).build().unwrap_err();
    assert_eq!(
        err.to_string(),
        "invalid parameter: dt must be > 0, got -0.1"
    );
    assert!(matches!(
        EnvParams::builder().max_steps(Some(0)).build(),
        Err(Error::InvalidParam(ParamProblem::ZeroStepLimit))
    ));
}

#[test]
fn the_four_worlds_and_the_examples_load() {
    for (name, boxes, circles) in [
        ("round", 8, 1),
        ("maze", 12, 4),
        ("circuit1", 9, 0),
        ("circuit2", 12, 0),
    ] {
        let w = World::load(common::repo_path(&format!("worlds/{name}.toml"))).unwrap();
        assert_eq!(w.name(), name);
        let count = |k| w.obstacles().iter().filter(|o| o.id.kind == k).count();
        assert_eq!(
            (count(ObstacleKind::Box), count(ObstacleKind::Circle)),
            (boxes, circles)
        );
        assert_eq!(w.spawn(), sim2d::Pose::default());
        assert!(w.source().unwrap().starts_with("erlerobot/gym-gazebo"));
    }
    let dir = common::repo_path("worlds/examples");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            World::load(&path).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 1);
}

/// A spawn from which a full scan sees nothing (the robot outside every wall, or farther than
/// the lidar's range from them) is refused by `Env::new`, naming the pose and the range; a
/// wall within range passes.
#[test]
fn a_spawn_that_sees_nothing_is_refused() {
    let world = |x: f64| {
        sim2d::World::from_toml_str(
            &format!(
                "name = \"far\"\n[spawn]\nx = 0.0\ny = 0.0\nyaw = 0.0\n[[segment]]\nx0 = {x}\ny0 = -1.0\nx1 = {x}\ny1 = 1.0\nthickness = 0.1\n"
            ),
            "far.toml",
        )
        .unwrap()
    };
    let e = sim2d::Env::new(world(25.0), sim2d::EnvParams::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("far.toml") && e.contains("sees no obstacle") && e.contains("20 m"),
        "{e}"
    );
    assert!(sim2d::Env::new(world(10.0), sim2d::EnvParams::default()).is_ok());
}

/// A world file that is not UTF-8 is a parse error naming the file, not an I/O error.
#[test]
fn a_world_file_that_is_not_utf8_is_a_parse_error() {
    let dir = std::env::temp_dir().join(format!("sim2d-utf8-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("latin1.toml");
    std::fs::write(&path, b"name = \"caf\xe9\"\n").unwrap();
    let e = sim2d::World::load(&path).unwrap_err();
    assert!(matches!(e, sim2d::Error::Parse { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("latin1.toml") && msg.contains("not UTF-8") && msg.contains("offset 11"),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
