//! The gym-gazebo profile's scan at spawn in the paper's four worlds against the reference
//! scans in `tests/data/` (copied from the reference-world data; see each file's
//! `attribution`).
//!
//! Tolerance, 1e-4 m for the 20 published ranges: the reference values are rounded to 4
//! decimals (+-5e-5) and parry2d works in f32 (about 1e-6 relative at these 0.5-6 m ranges,
//! i.e. < 1e-5 m). Our scan reproduces Gazebo's publish step (40 rays, 20 ranges, each the
//! linear interpolation between its two nearest rays), so no slack is needed for the
//! interpolation itself; the largest difference measured is 5e-5 m, the rounding. Without the
//! interpolation the published ranges would be off by up to 0.5 m at depth edges (maze range
//! 4: 4.5086 interpolated vs 5.025 for a ray straight at -78.16 degrees), which the second
//! check below pins: single rays cast straight at the observation angles must match the
//! reference's `obs5_direct_ray` within 1e-3 m (those angles are given to 0.01 degree, which
//! moves a hit up to ~4e-4 m at a grazing wall).

use std::path::PathBuf;

use sim2d::{Env, EnvParams, Lidar, LidarParams, SensorProfile, World};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn check(world_name: &str) {
    let world = World::load(repo().join(format!("worlds/{world_name}.toml"))).unwrap();
    let data: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join(format!("tests/data/{world_name}_scan_at_spawn.json")),
        )
        .unwrap(),
    )
    .unwrap();
    let want: Vec<f64> = serde_json::from_value(data["ranges20"].clone()).unwrap();
    let want_obs: Vec<f64> = serde_json::from_value(data["obs5_interpolated"].clone()).unwrap();
    let clearance = data["spawn_clearance_m"].as_f64().unwrap();

    let want_direct: Vec<f64> = serde_json::from_value(data["obs5_direct_ray"].clone()).unwrap();
    let angles: Vec<f64> = serde_json::from_value(data["obs5_angles_deg"].clone()).unwrap();

    let lidar = Lidar::profile(SensorProfile::GymGazebo);
    let got = lidar.scan(&world, world.spawn());
    assert_eq!(got.len(), 20);
    for (j, (&g, &w)) in got.iter().zip(&want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-4,
            "{world_name}: range {j}: got {g:.5}, reference {w:.4}"
        );
    }

    let direct = Lidar::new(LidarParams::with_angles(
        angles.iter().map(|a| a.to_radians()).collect(),
    ))
    .unwrap();
    let mut hits = vec![None; 5];
    direct.cast_rays(&world, world.spawn(), &mut hits);
    for (k, (h, &w)) in hits.iter().zip(&want_direct).enumerate() {
        let g = h.expect("closed world: every ray hits");
        assert!(
            (g - w).abs() <= 1e-3,
            "{world_name}: direct ray {k}: got {g:.5}, reference {w:.4}"
        );
    }

    let params = EnvParams::builder()
        .profile(SensorProfile::GymGazebo)
        .build()
        .unwrap();
    let mut env = Env::new(world, params).unwrap();
    let obs = env.reset(Some(0));
    for (k, (&g, &w)) in obs.iter().zip(&want_obs).enumerate() {
        assert!(
            (g - w).abs() <= 1e-4,
            "{world_name}: beam {k}: got {g}, reference {w}"
        );
    }
    assert!(
        (env.clearance() - clearance).abs() < 1e-3,
        "{world_name}: clearance {} vs {clearance}",
        env.clearance()
    );
}

#[test]
fn round() {
    check("round");
}

#[test]
fn maze() {
    check("maze");
}

#[test]
fn circuit1() {
    check("circuit1");
}

#[test]
fn circuit2() {
    check("circuit2");
}
