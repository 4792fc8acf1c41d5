//! `ResetMode::Viable` puts the robot where it can drive forever, inside the world; the spawn
//! region's rejection sampling does not promise that.

use sim2d::{Drivability, Env, EnvParams, Family, FamilyParams, LatticeParams, ResetMode};

#[test]
fn viable_resets_start_inside_the_kernel_and_spawn_region_ones_may_not() {
    let g = sim2d::generate("loop", &FamilyParams::defaults(Family::CorridorLoop), 5).unwrap();
    let world = g.world.clone();
    let kernel = Drivability::check(&world, &LatticeParams::default()).unwrap();
    let env = |mode| {
        Env::new(
            world.clone(),
            EnvParams::builder().reset(mode).seed(3).build().unwrap(),
        )
        .unwrap()
    };
    let mut viable = env(ResetMode::Viable);
    let mut region = env(ResetMode::SpawnRegion);
    let (mut region_outside, mut poses) = (0, Vec::new());
    for k in 0..200 {
        let seed = (k == 0).then_some(3);
        viable.reset(seed);
        region.reset(seed);
        let p = viable.pose();
        assert!(kernel.is_viable(p), "{p:?} is not in the kernel");
        assert!(world.clearance(p.x, p.y) >= 0.2);
        poses.push(p);
        region_outside += usize::from(!kernel.is_viable(region.pose()));
    }
    // Resets differ, and the same seed repeats them.
    assert!(poses.windows(2).any(|w| w[0] != w[1]));
    let mut again = env(ResetMode::Viable);
    again.reset(Some(3));
    assert_eq!(again.pose(), poses[0]);
    // The corridor loop's spawn region is the lane's bounding box: many of its poses are
    // outside the lane or too close to a wall to turn.
    assert!(region_outside > 20, "{region_outside} of 200");
}
