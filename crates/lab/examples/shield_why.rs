//! Why a shield steps in: one policy driven behind the default shield in one world from its
//! spawn, and at every step whether each variant of the shield's settings would have passed the
//! same command, with the robot's clearance.
//!
//! ```text
//! cargo run --release -p lab --example shield_why -- POLICY.knaf WORLD.toml [steps]
//! ```

use std::path::Path;

use knaf::{Controller, PolicyFile};
use sim2d::{Shield, ShieldParams, ShieldScan};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let policy = PolicyFile::load(Path::new(&args[0]))?;
    let steps: usize = args.get(2).map_or(Ok(1000), |s| s.parse())?;
    let sim = policy.sim_settings().clone();
    let params = sim.params(0)?;
    let mut env = sim.env(Path::new(&args[1]), 0)?;
    let mut variants: Vec<(String, ShieldParams)> =
        vec![("default".into(), ShieldParams::default())];
    for spec in args.iter().skip(3) {
        let mut p = ShieldParams::default();
        for kv in spec.split(',') {
            let (k, v) = kv.split_once('=').ok_or("key=value")?;
            match k {
                "horizon" => p.horizon = v.parse()?,
                "margin" => p.margin = v.parse()?,
                "cell" => p.cell = v.parse()?,
                "unseen" => p.unseen_is_free = v == "free",
                "pass" => p.pass_fraction = v.parse()?,
                "fine" => p.fine = v == "1",
                "corners" => p.corners = v == "1",
                _ => return Err(format!("unknown {k}").into()),
            }
        }
        variants.push((spec.clone(), p));
    }
    let shields: Vec<Shield> = variants
        .iter()
        .map(|(_, p)| Shield::for_env(p, &params))
        .collect::<Result<_, _>>()?;
    let mut scans: Vec<ShieldScan> = shields
        .iter()
        .map(|s| ShieldScan::new(s, 0.0, 0))
        .collect::<Result<_, _>>()?;
    let mut obs = env.reset(Some(0));
    let mut passes = vec![0usize; shields.len()];
    let mut crashes = 0;
    let mut near = [0usize; 6];
    let mut a = [0.0];
    for _ in 0..steps {
        policy.model.act(&obs, &mut a);
        let pose = env.pose();
        let c = env.world().clearance(pose.x, pose.y);
        near[((c - 0.2) / 0.05).clamp(0.0, 5.0) as usize] += 1;
        let mut applied = a[0];
        for (k, (shield, scan)) in shields.iter().zip(&mut scans).enumerate() {
            let v = scan.filter(shield, env.world(), pose, a[0]);
            passes[k] += usize::from(!v.overridden);
            if k == 0 {
                applied = v.action;
            }
        }
        let s = env.step(applied);
        obs = s.observation;
        if s.terminated || s.truncated {
            crashes += usize::from(s.terminated);
            obs = env.reset(None);
            for scan in &mut scans {
                scan.reset();
            }
        }
    }
    println!("crashes {crashes}; clearance 0.2+0.05k histogram {near:?}");
    for ((name, _), p) in variants.iter().zip(&passes) {
        println!("{name:>12}: passes {p} of {steps}");
    }
    Ok(())
}
