//! Composition at scale, timed, with its peak memory (the process's high-water mark):
//!
//! - `cargo run --release -p benches --example compose_many -- [k] [n] [seed]` composes `k`
//!   synthetic policies of `n` atoms each (default 16 300 0) with the default blend;
//! - `... compose_many -- --copies K POLICY` composes `K` copies of the policy file `POLICY`
//!   and prints how far the composite's actions are from the policy's, at its atoms and at
//!   states between them.
//!
//! The targets of issue 24: 30 copies of one policy in under 2 s, giving its actions; 50
//! policies of about 300 atoms in under 10 s and under 1 GB.

use std::time::Instant;

use knaf::{Controller, Knaf};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--copies") {
        let (Some(k), Some(path)) = (args.get(1), args.get(2)) else {
            return Err("usage: compose_many --copies K POLICY".into());
        };
        let k: usize = k.parse()?;
        let policy = knaf::load_model(std::path::Path::new(path))?;
        let refs: Vec<&Knaf> = vec![&policy; k];
        let (c, secs) = timed(&refs)?;
        let (at_atoms, between) = action_gap(&policy, &c);
        println!(
            "{k} copies of {path} ({} atoms): composed in {secs:.3} s into {} atoms ({} density \
             atoms, mass {} = {k} x {}); largest action difference {at_atoms:.2e} at its atoms, \
             {between:.2e} between them; peak memory {}",
            policy.model_order(),
            c.model_order(),
            c.density().len(),
            c.density().mass(),
            policy.density().mass(),
            peak_memory(),
        );
        return Ok(());
    }
    let arg = |i: usize, default: u64| -> Result<u64> {
        Ok(match args.get(i) {
            Some(s) => s.parse()?,
            None => default,
        })
    };
    let (k, n, seed) = (arg(0, 16)? as usize, arg(1, 300)? as usize, arg(2, 0)?);
    let start = Instant::now();
    let policies = benches::synthetic_policies(k, n, seed);
    let built = start.elapsed().as_secs_f64();
    let refs: Vec<&Knaf> = policies.iter().collect();
    let (c, secs) = timed(&refs)?;
    let pooled: usize = policies.iter().map(|p| p.model_order()).sum();
    println!(
        "k={k} n={n}: {pooled} pooled atoms composed in {secs:.3} s into {} atoms ({} density \
         atoms; {} solve); policies built in {built:.3} s; peak memory {}",
        c.model_order(),
        c.density().len(),
        if compose::exact_memory(pooled) <= compose::ComposeOptions::default().memory_limit {
            "exact"
        } else {
            "blocked"
        },
        peak_memory(),
    );
    Ok(())
}

fn timed(refs: &[&Knaf]) -> Result<(Knaf, f64)> {
    let start = Instant::now();
    let c = compose::compose(refs, &compose::ComposeOptions::default())?;
    Ok((c, start.elapsed().as_secs_f64()))
}

/// The largest difference between the actions of `a` and `b` at `a`'s atoms, and at the
/// midpoints of consecutive atoms.
fn action_gap(a: &Knaf, b: &Knaf) -> (f64, f64) {
    let atoms: Vec<&[f64]> = a.expansion().iter().map(|(x, _)| x).collect();
    let q = a.action_dim();
    let gap = |s: &[f64]| {
        let (mut x, mut y) = (vec![0.0; q], vec![0.0; q]);
        a.act(s, &mut x);
        b.act(s, &mut y);
        x.iter()
            .zip(&y)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let at = atoms.iter().map(|s| gap(s)).fold(0.0, f64::max);
    let between = atoms
        .windows(2)
        .map(|w| {
            let mid: Vec<f64> = w[0].iter().zip(w[1]).map(|(x, y)| (x + y) / 2.0).collect();
            gap(&mid)
        })
        .fold(0.0, f64::max);
    (at, between)
}

/// The process's peak resident memory (VmHWM), or "unknown" off Linux.
fn peak_memory() -> String {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .map(|l| l["VmHWM:".len()..].trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}
