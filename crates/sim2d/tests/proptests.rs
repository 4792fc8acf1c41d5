//! Invariants under random poses: ranges never exceed the max range, and the crash flag agrees
//! with the distance to the nearest obstacle.

mod common;

use std::f64::consts::PI;
use std::sync::OnceLock;

use proptest::prelude::*;
use sim2d::{Env, EnvParams, Lidar, LidarParams, Pose, World};

fn maze() -> &'static World {
    static MAZE: OnceLock<World> = OnceLock::new();
    MAZE.get_or_init(|| World::load(common::repo_path("worlds/maze.toml")).unwrap())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn ray_distance_never_beyond_max_range(
        x in -3.0..6.0f64, y in -6.0..3.0f64, yaw in -PI..PI, max_range in 0.05..25.0f64,
        beams in 1usize..40,
    ) {
        let w = maze();
        let lidar = Lidar::new(LidarParams::uniform(beams, 1.5 * PI).max_range(max_range)).unwrap();
        for r in lidar.scan(w, Pose::new(x, y, yaw)) {
            prop_assert!((0.0..=max_range).contains(&r), "range {r} vs max {max_range}");
        }
        let mut hits = vec![None; beams];
        lidar.cast_rays(w, Pose::new(x, y, yaw), &mut hits);
        for h in hits.into_iter().flatten() {
            prop_assert!(h <= max_range);
        }
    }

    #[test]
    fn crash_flag_agrees_with_clearance(x in -2.2..5.5f64, y in -5.2..2.5f64, yaw in -PI..PI) {
        let w = maze();
        let mut env = Env::new(w.clone(), EnvParams::default()).unwrap();
        env.set_pose(Pose::new(x, y, yaw));
        let d = env.clearance();
        // f32 geometry: skip the 1e-5 band around the threshold.
        prop_assume!((d - 0.2).abs() > 1e-5);
        prop_assert_eq!(env.is_crashed(), d < 0.2);
        prop_assert_eq!(w.is_within(x, y, 0.5), d < 0.5);
        // No ray can be shorter than the clearance (outside obstacles).
        if d > 0.0 {
            for &r in env.scan() {
                prop_assert!(r >= d - 1e-5, "range {r} below clearance {d}");
            }
        }
    }

    #[test]
    fn fast_ray_cast_equals_parrys_compound_cast(
        x in -3.0..6.0f64, y in -6.0..3.0f64, a in -PI..PI, max_range in 0.05..25.0f64,
    ) {
        let w = maze();
        let (dx, dy) = (a.cos(), a.sin());
        let fast = w.cast_ray(x, y, dx, dy, max_range);
        let reference = w.cast_ray_compound(x, y, dx, dy, max_range);
        match (fast, reference) {
            (Some(f), Some(r)) => prop_assert!((f - r).abs() < 1e-5, "{f} vs {r}"),
            (f, r) => prop_assert_eq!(f, r),
        }
    }
}
