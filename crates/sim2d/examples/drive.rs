//! Drive a simple wall-avoiding controller through a world and draw the trajectory.
//!
//! `cargo run --release -p sim2d --example drive -- worlds/maze.toml /tmp/maze-drive.svg`

use std::time::Instant;

use sim2d::{Env, EnvParams, Picture, Pose};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let world = args.next().unwrap_or_else(|| "worlds/maze.toml".into());
    let out = args.next().unwrap_or_else(|| "drive.svg".into());

    let mut env = Env::from_file(&world, EnvParams::default())?;
    let mut obs = vec![0.0; env.observation_dim()];
    env.reset_into(Some(0), &mut obs);

    // 1,000 recorded steps, as in the authors' test protocol.
    let mut path: Vec<Pose> = vec![env.pose()];
    let mut crashes = Vec::new();
    let mut reward = 0.0;
    for _ in 0..1000 {
        let action = controller(&obs);
        let step = env.step_into(action, &mut obs);
        reward += step.reward;
        path.push(env.pose());
        if step.terminated {
            crashes.push(path.len() - 1);
            env.reset_into(None, &mut obs);
            path.push(env.pose());
        }
    }
    Picture::new(env.world())
        .title(format!(
            "{world}: wall avoider, reward {reward}, {} crashes",
            crashes.len()
        ))
        .trajectory(&path)
        .crashes(&crashes)
        .lidar(env.pose(), env.params().lidar())
        .write(&out)?;
    println!(
        "{world}: reward {reward} over 1000 steps, {} crashes; wrote {out}",
        crashes.len()
    );

    // Throughput of the allocation-free tier.
    let n = 2_000_000;
    let t = Instant::now();
    for _ in 0..n {
        let step = env.step_into(controller(&obs), &mut obs);
        if step.done() {
            env.reset_into(None, &mut obs);
        }
    }
    let rate = f64::from(n) / t.elapsed().as_secs_f64();
    println!(
        "{rate:.0} steps/s (one thread, {} beams)",
        env.observation_dim()
    );
    Ok(())
}

/// Keep to the middle: steer towards the side with more room (the +-34 and +-68 degree beams),
/// hard when the way ahead is short.
fn controller(obs: &[f64]) -> f64 {
    let n = obs.len();
    let right = obs[0].min(2.0) + obs[1].min(2.0);
    let left = obs[n - 1].min(2.0) + obs[n - 2].min(2.0);
    let front = obs[n / 2];
    let gain = if front < 1.0 { 4.0 } else { 0.8 };
    (gain * (left - right)).clamp(-0.3, 0.3)
}
