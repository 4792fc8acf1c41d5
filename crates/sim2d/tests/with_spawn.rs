//! `World::with_spawn` gives the world its file would give with another `[spawn]` table: the
//! same trajectories from that pose, and the same errors for a pose the table would refuse.

mod common;

use std::path::Path;

use sim2d::world::PoseSpec;
use sim2d::{Drivability, Env, EnvParams, LatticeParams, Pose, ResetMode, World, WorldSpec};

/// The reference: the file read again with its `[spawn]` table replaced (what
/// `lab::heldout::world_from` does).
fn rebuilt(path: &Path, start: Pose) -> sim2d::Result<World> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut spec: WorldSpec = toml::from_str(&text).unwrap();
    spec.spawn = Some(PoseSpec {
        x: start.x,
        y: start.y,
        yaw: start.yaw,
    });
    World::from_spec(spec, &path.display().to_string())
}

/// Poses, observations and rewards of 400 steps of a fixed wall-avoiding controller,
/// resetting (to the spawn) after each crash.
fn trajectory(world: World) -> Vec<(Pose, Vec<f64>, f64)> {
    let params = EnvParams::builder()
        .reset(ResetMode::Spawn)
        .build()
        .unwrap();
    let mut env = Env::new(world, params).unwrap();
    let mut obs = env.reset(Some(1));
    let mut out = Vec::new();
    for k in 0..400_u32 {
        let a = if obs[0] < obs[4] { 0.3 } else { -0.3 } * if k % 7 == 0 { -0.5 } else { 1.0 };
        let step = env.step(a);
        out.push((env.pose(), step.observation.clone(), step.reward));
        obs = step.observation;
        if step.terminated {
            obs = env.reset(None);
        }
    }
    out
}

fn paper_worlds() -> Vec<std::path::PathBuf> {
    let mut paths: Vec<_> = std::fs::read_dir(common::repo_path("worlds"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 4, "{paths:?}");
    paths
}

#[test]
fn a_moved_spawn_drives_as_the_rebuilt_file_does() {
    for path in paper_worlds() {
        let world = World::load(&path).unwrap();
        let kernel = Drivability::check(&world, &LatticeParams::default()).unwrap();
        let mut starts = vec![world.spawn()];
        starts.extend(kernel.viable_poses(3, 11));
        assert_eq!(starts.len(), 4, "{}", path.display());
        for start in starts {
            let moved = world.with_spawn(start).unwrap();
            let reference = rebuilt(&path, start).unwrap();
            assert_eq!(moved.spawn(), start);
            assert_eq!(moved.spawn(), reference.spawn());
            assert_eq!(moved.name(), reference.name());
            assert_eq!(moved.source(), reference.source());
            assert_eq!(moved.origin(), reference.origin());
            assert_eq!(moved.obstacles(), reference.obstacles());
            assert_eq!(moved.bounds(), reference.bounds());
            assert_eq!(moved.spawn_region(), reference.spawn_region());
            assert_eq!(
                trajectory(moved),
                trajectory(reference),
                "{} from {start:?}",
                path.display()
            );
        }
    }
}

#[test]
fn a_pose_the_spawn_table_refuses_is_refused_with_the_same_error() {
    let path = common::repo_path("worlds/maze.toml");
    let world = World::load(&path).unwrap();
    // A corner of the first obstacle: on its surface, no clearance.
    let corner = match &world.obstacles()[0].outline {
        sim2d::world::Outline::Polygon(points) => points[0],
        sim2d::world::Outline::Circle { center, radius } => [center[0] + radius, center[1]],
    };
    for start in [
        Pose::new(corner[0], corner[1], 0.0),
        Pose::new(2e4, 0.0, 0.0),
        Pose::new(0.0, f64::NAN, 0.0),
        Pose::new(0.0, 0.0, 1e3),
    ] {
        let moved = world.with_spawn(start).unwrap_err();
        let reference = rebuilt(&path, start).unwrap_err();
        assert_eq!(moved.to_string(), reference.to_string());
        // (Debug, as a NaN value is not equal to itself.)
        assert_eq!(
            format!("{:?}", moved.world_problem()),
            format!("{:?}", reference.world_problem())
        );
        assert!(moved.world_problem().is_some(), "{moved:?}");
        assert!(
            moved.to_string().starts_with(&path.display().to_string()),
            "{moved}"
        );
    }
}
