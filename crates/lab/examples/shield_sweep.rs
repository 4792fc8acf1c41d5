//! One policy behind a `sim2d::Shield` of given settings, tested on a suite under one
//! condition: how the shield's defaults were chosen on the validation worlds.
//!
//! ```text
//! cargo run --release -p lab --example shield_sweep -- POLICY.knaf SUITE/manifest.toml \
//!     [horizon=200] [margin=0.03] [cell=0.03] [rays=360] [unseen=free|blocked] \
//!     [pass=0.75] [fine=1] [corners=1] [cond=0|1|2] [noshield=1] [straight=1]
//! ```
//!
//! `straight=1` tests the shield alone: a controller that commands straight ahead, with the
//! policy's simulator settings. Prints the pairs driven, the mean reward and the pairs not driven.

use std::path::Path;
use std::process::ExitCode;

use knaf::PolicyFile;
use lab::heldout::{self, CONDITIONS, Entry};
use sim2d::ShieldParams;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [policy, suite, settings @ ..] = args.as_slice() else {
        return Err("usage: shield_sweep POLICY.knaf SUITE/manifest.toml [key=value ...]".into());
    };
    let policy = PolicyFile::load(Path::new(policy))?;
    let worlds = lab::suite::load(Path::new(suite), heldout::RANDOM_STARTS)?;
    let mut p = ShieldParams::default();
    let (mut condition, mut shielded, mut straight) = (0, true, false);
    for kv in settings {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| format!("{kv:?}: expected key=value"))?;
        match k {
            "horizon" => p.horizon = v.parse()?,
            "margin" => p.margin = v.parse()?,
            "cell" => p.cell = v.parse()?,
            "rays" => p.rays = v.parse()?,
            "unseen" => p.unseen_is_free = v == "free",
            "pass" => p.pass_fraction = v.parse()?,
            "fine" => p.fine = v == "1",
            "corners" => p.corners = v == "1",
            "cond" => condition = v.parse()?,
            "noshield" => shielded = v != "1",
            "straight" => straight = v == "1",
            _ => return Err(format!("unknown setting {k:?}").into()),
        }
    }
    let condition = CONDITIONS
        .get(condition)
        .ok_or_else(|| format!("cond must be 0, 1 or 2, got {condition}"))?;
    let sim = policy.sim_settings().clone();
    let env = sim.params(0)?;
    let shield = sim2d::Shield::new(&p, env.robot(), env.crash().distance())?;
    let constant = heldout::Constant {
        state_dim: policy.model.state_dim(),
        action: vec![0.0],
    };
    let entry = Entry {
        name: "policy",
        controller: if straight { &constant } else { &policy.model },
        sim: &sim,
        shield: shielded.then_some(&shield),
    };
    let t = std::time::Instant::now();
    let out = heldout::run(
        &worlds,
        &[entry],
        std::slice::from_ref(condition),
        lab::Protocol::default(),
    )?;
    let s = out.summary(0, 0, |_| true).ok_or("no pairs")?;
    let missed: Vec<String> = out
        .cells
        .iter()
        .filter(|c| c.reward < heldout::driven_threshold(out.protocol))
        .map(|c| format!("{}:{}", out.worlds[c.world].name, c.start))
        .collect();
    println!(
        "{settings:?} {}: driven {} of {}, mean {:.0}, replaced {:.1}%, cells {:.1} ({:.1} s); not driven: {}",
        condition.name,
        s.driven,
        s.pairs,
        s.mean,
        100.0 * s.overridden as f64 / (s.pairs as f64 * out.protocol.steps as f64),
        s.coverage,
        t.elapsed().as_secs_f64(),
        missed.join(" ")
    );
    Ok(())
}
