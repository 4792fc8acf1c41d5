//! The scan shield in a generated world whose 1.0 m lane (the zig-zag family's narrowest)
//! leaves little room beside its margins: behind it, a controller that only ever commands
//! straight ahead drives with noisy scans and never crashes.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sim2d::{Family, FamilyParams, Lidar, RobotParams, Shield, ShieldParams, generate};

#[test]
fn straight_ahead_behind_the_shield_drives_a_narrow_zigzag_with_range_noise() {
    let mut params = FamilyParams::defaults(Family::Zigzag);
    params.set("lane_width", 1.0).unwrap();
    let g = generate("narrow-zigzag", &params, 304).unwrap();
    let robot = RobotParams::default();
    let shield = Shield::new(&ShieldParams::default(), &robot, 0.2).unwrap();
    let noisy = Lidar::new(shield.lidar().params().clone().noise(0.02, 0)).unwrap();
    let mut starts = vec![g.world.spawn()];
    starts.extend(g.drivability.viable_poses(3, 7));
    let mut replaced = 0;
    for (i, &start) in starts.iter().enumerate() {
        let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
        let mut state = shield.state();
        let mut pose = start;
        for k in 0..1000 {
            let mut scan = shield.lidar().scan(&g.world, pose);
            noisy.add_noise(&mut rng, &mut scan);
            let v = shield.filter(&scan, 0.0, &mut state);
            replaced += usize::from(v.overridden);
            pose = pose.advance(robot.speed, v.action, robot.dt);
            assert!(
                !g.world.is_within(pose.x, pose.y, 0.2),
                "start {i} {start:?}: crashed at step {k}, {pose:?}"
            );
        }
    }
    assert!(replaced > 0);
}
