//! Ray distances against analytic answers: a square room, corners, circles, misses.

mod common;

use std::f64::consts::{FRAC_PI_4, PI, SQRT_2};

use common::{square_room, square_room_distance};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use sim2d::lidar::MissReading;
use sim2d::{Lidar, LidarParams, Pose, World};

/// f32 geometry: about 1e-6 relative at a few metres.
const TOL: f64 = 1e-4;

#[test]
fn straight_at_each_wall_from_the_centre() {
    let room = square_room("");
    for (k, want) in [(0, 2.0), (1, 2.0), (2, 2.0), (3, 2.0)] {
        let a = f64::from(k) * PI / 2.0;
        let t = room.cast_ray(0.0, 0.0, a.cos(), a.sin(), 20.0).unwrap();
        assert!((t - want).abs() < TOL, "angle {a}: {t}");
    }
}

#[test]
fn beams_into_the_corners() {
    let room = square_room("");
    for k in 0..4 {
        let a = FRAC_PI_4 + f64::from(k) * PI / 2.0;
        let t = room.cast_ray(0.0, 0.0, a.cos(), a.sin(), 20.0).unwrap();
        assert!((t - 2.0 * SQRT_2).abs() < TOL, "corner {k}: {t}");
    }
    // From an off-centre point straight into corner (2, 2).
    let (x, y): (f64, f64) = (0.5, -1.0);
    let a = (2.0 - y).atan2(2.0 - x);
    let t = room.cast_ray(x, y, a.cos(), a.sin(), 20.0).unwrap();
    assert!((t - (1.5_f64).hypot(3.0)).abs() < TOL);
}

#[test]
fn lidar_at_known_poses_matches_the_naive_room() {
    let room = square_room("");
    let lidar = Lidar::new(LidarParams::uniform(37, 2.0 * PI * 36.0 / 37.0)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let pose = Pose::new(
            rng.random_range(-1.7..1.7),
            rng.random_range(-1.7..1.7),
            rng.random_range(-PI..PI),
        );
        let scan = lidar.scan(&room, pose);
        for (&a, &t) in lidar.scan_angles().iter().zip(&scan) {
            let want = square_room_distance(pose.x, pose.y, pose.yaw + a);
            assert!(
                (t - want).abs() < TOL * want.max(1.0),
                "{pose:?} angle {a}: {t} vs {want}"
            );
        }
    }
}

/// Distance along a ray from `o` in direction `d` (unit) to a circle, by the quadratic.
fn ray_circle(o: [f64; 2], d: [f64; 2], c: [f64; 2], r: f64) -> Option<f64> {
    let (fx, fy) = (o[0] - c[0], o[1] - c[1]);
    let b = fx * d[0] + fy * d[1];
    let cc = fx * fx + fy * fy - r * r;
    let disc = b * b - cc;
    (disc >= 0.0)
        .then(|| -b - disc.sqrt())
        .filter(|&t| t >= 0.0)
}

#[test]
fn beams_hit_circles_where_the_quadratic_says() {
    let room = square_room("[[circle]]\ncx = 1.0\ncy = 0.5\nr = 0.4\n");
    let origin = [-1.0, -0.5];
    for k in -20..=20 {
        // Fan of rays towards the circle, some grazing, some missing it.
        let base = (0.5_f64 - origin[1]).atan2(1.0 - origin[0]);
        let a = base + f64::from(k) * 0.01;
        let d = [a.cos(), a.sin()];
        let got = room
            .cast_ray(origin[0], origin[1], d[0], d[1], 20.0)
            .unwrap();
        let want = ray_circle(origin, d, [1.0, 0.5], 0.4)
            .unwrap_or_else(|| square_room_distance(origin[0], origin[1], a));
        assert!((got - want).abs() < TOL, "k {k}: {got} vs {want}");
    }
}

#[test]
fn a_beam_that_hits_nothing_reads_max_range() {
    // One pillar; rays pointing away from it hit nothing.
    let world = World::from_toml_str(
        "name = \"pillar\"\n[[circle]]\ncx = 3.0\ncy = 0.0\nr = 0.5\n",
        "pillar.toml",
    )
    .unwrap();
    assert_eq!(world.cast_ray(0.0, 0.0, -1.0, 0.0, 20.0), None);
    assert!((world.cast_ray(0.0, 0.0, 1.0, 0.0, 20.0).unwrap() - 2.5).abs() < TOL);
    // A hit beyond max range is a miss too.
    assert_eq!(world.cast_ray(0.0, 0.0, 1.0, 0.0, 2.0), None);

    let lidar = Lidar::new(LidarParams::with_angles(vec![0.0, PI]).max_range(7.5)).unwrap();
    let scan = lidar.scan(&world, Pose::default());
    assert!((scan[0] - 2.5).abs() < TOL);
    assert_eq!(scan[1], 7.5);

    let mut hits = vec![Some(0.0); 2];
    lidar.cast_rays(&world, Pose::default(), &mut hits);
    assert!(hits[0].is_some());
    assert_eq!(hits[1], None);

    // The gym-gazebo convention: a miss is +inf in the scan and 6 in the observation.
    let inf = Lidar::new(
        LidarParams::with_angles(vec![0.0, PI])
            .miss(MissReading::Infinity)
            .observation(vec![1, 0]),
    )
    .unwrap();
    let scan = inf.scan(&world, Pose::default());
    assert_eq!(scan[1], f64::INFINITY);
    let mut obs = [0.0; 2];
    inf.observe_into(&scan, &mut obs);
    assert_eq!(obs[0], 6.0);
    assert!((obs[1] - 2.5).abs() < TOL);
    // And NaN reads 0.
    inf.observe_into(&[f64::NAN, 1.0], &mut obs);
    assert_eq!(obs, [1.0, 0.0]);
}

#[test]
fn polygons_concave_and_convex_block_rays() {
    // An L-shaped polygon in the room, written clockwise on purpose.
    let room = square_room(
        "[spawn]\nx = -1.5\ny = -1.5\n[[polygon]]\nname = \"L\"\npoints = [[0.0, 0.0], [0.0, 1.0], [0.5, 1.0], [0.5, 0.5], [1.0, 0.5], [1.0, 0.0]]\n",
    );
    // From the left, at y = 0.75, the L's upright face is at x = 0.
    let t = room.cast_ray(-1.0, 0.75, 1.0, 0.0, 20.0).unwrap();
    assert!((t - 1.0).abs() < TOL);
    // From the right at y = 0.75 the ray passes the notch and hits x = 0.5.
    let t = room.cast_ray(1.5, 0.75, -1.0, 0.0, 20.0).unwrap();
    assert!((t - 1.0).abs() < TOL);
    // Inside the notch's corner is free; inside the arms is solid.
    assert!(!room.contains(0.75, 0.75));
    assert!(room.contains(0.25, 0.75));
    assert!(room.contains(0.75, 0.25));
    assert!((room.clearance(0.75, 0.75) - 0.25).abs() < TOL);
}

#[test]
fn rays_from_inside_an_obstacle_hit_at_zero() {
    let room =
        square_room("[spawn]\nx = -1.5\ny = -1.5\n[[circle]]\ncx = 0.0\ncy = 0.0\nr = 0.5\n");
    assert_eq!(room.cast_ray(0.1, 0.0, 1.0, 0.0, 20.0), Some(0.0));
    assert_eq!(room.clearance(0.1, 0.0), 0.0);
}

#[test]
fn non_finite_queries_do_not_panic() {
    let room = square_room("");
    assert!(room.clearance(f64::NAN, 0.0).is_nan());
    assert_eq!(room.cast_ray(f64::NAN, 0.0, 1.0, 0.0, 20.0), None);
    assert!(!room.is_within(f64::INFINITY, 0.0, 0.2));
}
