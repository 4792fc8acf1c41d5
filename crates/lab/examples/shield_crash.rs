//! What a shield did before a crash behind it: one policy (or straight ahead) driven behind a
//! `sim2d::Shield` of given settings in one world of a suite from one of its starts, clean;
//! prints the crashes and, for the steps before the first, the command, what the shield
//! applied, the manoeuvre's survival and the robot's clearance.
//!
//! ```text
//! cargo run --release -p lab --example shield_crash -- POLICY.knaf SUITE/manifest.toml \
//!     WORLD START [straight=1] [pass=0.75] [corners=1] [fine=1] [before=30]
//! ```

use std::collections::VecDeque;
use std::path::Path;

use knaf::{Controller, PolicyFile};
use lab::heldout;
use sim2d::{Shield, ShieldParams, ShieldScan};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [policy, suite, world, start, settings @ ..] = args.as_slice() else {
        return Err(
            "usage: shield_crash POLICY.knaf SUITE/manifest.toml WORLD START [k=v ...]".into(),
        );
    };
    let policy = PolicyFile::load(Path::new(policy))?;
    let worlds = lab::suite::load(Path::new(suite), heldout::RANDOM_STARTS)?;
    let w = worlds
        .iter()
        .find(|w| &w.name == world)
        .ok_or_else(|| format!("no world {world:?} in {suite}"))?;
    let start = w.starts[start.parse::<usize>()?];
    let mut p = ShieldParams::default();
    let (mut straight, mut before) = (false, 30usize);
    for kv in settings {
        let (k, v) = kv.split_once('=').ok_or("key=value")?;
        match k {
            "straight" => straight = v == "1",
            "pass" => p.pass_fraction = v.parse()?,
            "corners" => p.corners = v == "1",
            "fine" => p.fine = v == "1",
            "before" => before = v.parse()?,
            _ => return Err(format!("unknown setting {k:?}").into()),
        }
    }
    let protocol = lab::Protocol::default();
    let sim = protocol.test_settings(policy.sim_settings());
    let params = sim.params(protocol.seed)?;
    let mut env = sim2d::Env::new(heldout::world_from(&w.path, start)?, params.clone())?;
    let shield = Shield::for_env(&p, &params)?;
    let mut scan = ShieldScan::new(&shield, 0.0, protocol.seed)?;
    let mut obs = env.reset(Some(protocol.seed));
    let mut a = [0.0];
    let mut last = VecDeque::new();
    let (mut crashes, mut replaced) = (0, 0);
    for k in 0..protocol.steps {
        if straight {
            a[0] = 0.0;
        } else {
            policy.model.act(&obs, &mut a);
        }
        let pose = env.pose();
        let v = scan.filter(&shield, env.world(), pose, a[0]);
        replaced += usize::from(v.overridden);
        let c = env.world().clearance(pose.x, pose.y);
        last.push_back(format!(
            "{k:4} ({:5.2}, {:5.2}, {:5.2}) command {:+.3} applied {:+.3}{} survival {:3} clearance {c:.3}",
            pose.x,
            pose.y,
            pose.yaw,
            a[0],
            v.action,
            if v.overridden { " (replaced)" } else { "" },
            v.survival
        ));
        if last.len() > before {
            last.pop_front();
        }
        let s = env.step(v.action);
        obs = s.observation;
        if s.terminated {
            crashes += 1;
            if crashes == 1 {
                println!("first crash at step {k}; the steps before it:");
                for line in &last {
                    println!("  {line}");
                }
            }
        }
        if s.terminated || s.truncated {
            scan.reset();
            obs = env.reset(None);
        }
    }
    println!(
        "{crashes} crashes, {replaced} of {} commands replaced",
        protocol.steps
    );
    Ok(())
}
