//! Regression: worlds the simulator cannot represent were accepted: polygon points with a third
//! coordinate (silently dropped), coordinates and sizes beyond `f32` (`cx = 1e300`,
//! `r = 1e39`, spawn `x = 1e300`), and outlines of any length (checked in quadratic time).

use sim2d::error::{Item, WorldProblem};
use sim2d::world::{MAX_COORDINATE, MAX_NONCONVEX_POLYGON_POINTS, MAX_POLYGON_POINTS};
use sim2d::{Error, World};

const WALL: &str = "[[box]]\ncx = 2.0\ncy = 0.0\nlength = 2.0\nthickness = 0.15\n";

fn load(body: &str) -> Result<World, Error> {
    World::from_toml_str(&format!("name = \"t\"\n{body}"), "worlds/x.toml")
}

#[test]
fn points_need_exactly_two_coordinates() {
    for body in [
        "[[polygon]]\npoints = [[0.0, 0.0, 5.0], [1.0, 0.0], [0.0, 1.0]]\n",
        "[[polygon]]\npoints = [[0.0, 0.0], [1.0], [0.0, 1.0]]\n",
        "[[polygon]]\npoints = [[0.0, 0.0], [1.0, 0.0], []]\n",
    ] {
        match load(body) {
            Err(Error::Parse { path, message }) => {
                assert_eq!(path, "worlds/x.toml");
                assert!(message.contains("pair [x, y]"), "{message}");
            }
            r => panic!("{body}: {r:?}"),
        }
    }
    let e = load(&format!(
        "{WALL}[spawn_region]\nrect = {{ xmin = -1.0, ymin = -1.0, xmax = 1.0, ymax = 1.0 }}\nyaw_range = [0.0, 1.0, 2.0]\n"
    ))
    .unwrap_err();
    assert!(matches!(e, Error::Parse { .. }), "{e}");
    // Two coordinates still load.
    load("[[polygon]]\npoints = [[1.0, 1.0], [2.0, 1.0], [1.0, 2.0]]\n").unwrap();
}

#[test]
fn numbers_beyond_what_f32_resolves_are_rejected_by_field() {
    let cases = [
        ("[[circle]]\ncx = 1e300\ncy = 0.0\nr = 1.0\n", "cx"),
        ("[[circle]]\ncx = 3.0\ncy = 0.0\nr = 1e39\n", "r"),
        (&format!("[spawn]\nx = 1e300\ny = 0.0\n{WALL}"), "x"),
        (
            &format!("[spawn]\nx = 0.0\ny = 0.0\nyaw = 1e300\n{WALL}"),
            "yaw",
        ),
        (
            "[[box]]\ncx = 2.0\ncy = 0.0\nlength = 2.0\nthickness = 0.15\nyaw = 1e20\n",
            "yaw",
        ),
        (
            "[[box]]\ncx = 2.0\ncy = 0.0\nlength = 1e5\nthickness = 0.15\n",
            "length",
        ),
        (
            "[[segment]]\nx0 = 2.0\ny0 = 0.0\nx1 = 2.0\ny1 = 2e4\nthickness = 0.15\n",
            "y1",
        ),
        (
            "[[polygon]]\npoints = [[1.0, 1.0], [2e4, 1.0], [1.0, 2.0]]\n",
            "points",
        ),
        (
            &format!("{WALL}[spawn_region]\ndisc = {{ cx = 0.0, cy = 0.0, r = 1e38 }}\n"),
            "disc.r",
        ),
    ];
    for (body, field) in cases {
        let e = load(body).unwrap_err();
        match e.world_problem() {
            Some(WorldProblem::OutOfRange { field: f, .. }) => assert_eq!(*f, field, "{body}"),
            p => panic!("{body}: {p:?}"),
        }
        let msg = e.to_string();
        assert!(msg.starts_with("worlds/x.toml: "), "{msg}");
        assert!(msg.len() < 200, "{msg}");
    }
    let e = load("[[circle]]\ncx = 1e300\ncy = 0.0\nr = 1.0\n").unwrap_err();
    assert_eq!(
        e.to_string(),
        "worlds/x.toml: circle 1: cx must be within -10000 and 10000 m (the simulator computes in f32), got 1e300"
    );
    // At the limit is fine.
    load(&format!(
        "[[circle]]\ncx = {MAX_COORDINATE}\ncy = 0.0\nr = 1.0\n"
    ))
    .unwrap();
}

#[test]
fn small_numbers_are_printed_short() {
    let e = load("[[circle]]\ncx = 3.0\ncy = 0.0\nr = -1e-200\n").unwrap_err();
    assert_eq!(
        e.to_string(),
        "worlds/x.toml: circle 1: r must be > 0, got -1e-200"
    );
}

#[test]
fn polygons_have_a_point_limit_and_large_ones_load() {
    let ring = |n: usize| {
        let pts: Vec<String> = (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                format!("[{}, {}]", 5.0 + t.cos(), t.sin())
            })
            .collect();
        format!("[[polygon]]\npoints = [{}]\n", pts.join(", "))
    };
    // A 50,000-corner outline: about 1.2e9 segment tests for the quadratic check.
    let w = load(&ring(50_000)).unwrap();
    assert_eq!(w.obstacles().len(), 1);
    // And it is solid: parry alone would merge its nearly straight corners away.
    assert!(w.contains(5.0, 0.0) && w.contains(5.9, 0.0) && !w.contains(6.1, 0.0));
    match load(&ring(MAX_POLYGON_POINTS + 1))
        .unwrap_err()
        .world_problem()
    {
        Some(WorldProblem::TooManyPoints {
            item: Item::Obstacle(_),
            count,
            max,
            convex: true,
        }) => assert_eq!((*count, *max), (MAX_POLYGON_POINTS + 1, MAX_POLYGON_POINTS)),
        p => panic!("{p:?}"),
    }
    // A non-convex outline (a cog) has its own, smaller limit.
    let cog = |n: usize| {
        let pts: Vec<String> = (0..n)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / n as f64;
                let r = if i % 2 == 0 { 1.0 } else { 0.7 };
                format!("[{}, {}]", 5.0 + r * t.cos(), r * t.sin())
            })
            .collect();
        format!("[[polygon]]\npoints = [{}]\n", pts.join(", "))
    };
    load(&cog(200)).unwrap();
    let e = load(&cog(MAX_NONCONVEX_POLYGON_POINTS + 2)).unwrap_err();
    assert!(
        matches!(
            e.world_problem(),
            Some(WorldProblem::TooManyPoints { convex: false, .. })
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .contains("non-convex polygon may have at most 2000 points"),
        "{e}"
    );
}

#[test]
fn sizes_below_what_f32_resolves_are_rejected_by_field() {
    for (body, field) in [
        ("[[circle]]\ncx = 2.0\ncy = 0.0\nr = 1e-50\n", "r"),
        (
            "[[box]]\ncx = 2.0\ncy = 0.0\nlength = 2.0\nthickness = 1e-9\n",
            "thickness",
        ),
        (
            "[[segment]]\nx0 = 2.0\ny0 = 0.0\nx1 = 2.0\ny1 = 1e-7\nthickness = 0.15\n",
            "length",
        ),
    ] {
        let e = load(body).unwrap_err();
        match &e {
            Error::InvalidWorld { problem, .. } => match problem {
                WorldProblem::TooSmall { field: f, min, .. } => {
                    assert_eq!((*f, *min), (field, sim2d::world::MIN_SIZE), "{e}")
                }
                other => panic!("{body}: {other:?}"),
            },
            other => panic!("{body}: {other:?}"),
        }
        assert!(e.to_string().contains("worlds/x.toml"), "{e}");
    }
    // The smallest size is accepted.
    load(&format!(
        "[[circle]]\ncx = 2.0\ncy = 0.0\nr = {}\n",
        sim2d::world::MIN_SIZE
    ))
    .unwrap();
}
