//! Composes `k` synthetic policies of `n` atoms each with the default blend and prints the
//! time; run under `/usr/bin/time -v` for the peak memory:
//!
//! `cargo run --release -p benches --example compose_many -- [k] [n] [seed]` (default 16 300 0).

use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let arg = |i: usize, default: u64| -> Result<u64, Box<dyn std::error::Error>> {
        Ok(match std::env::args().nth(i) {
            Some(s) => s.parse()?,
            None => default,
        })
    };
    let (k, n, seed) = (arg(1, 16)? as usize, arg(2, 300)? as usize, arg(3, 0)?);
    let start = Instant::now();
    let policies = benches::synthetic_policies(k, n, seed);
    let built = start.elapsed().as_secs_f64();
    let refs: Vec<&knaf::Knaf> = policies.iter().collect();
    let start = Instant::now();
    let c = compose::compose(&refs, &compose::ComposeOptions::default())?;
    let secs = start.elapsed().as_secs_f64();
    let pooled: usize = policies.iter().map(|p| p.model_order()).sum();
    println!(
        "k={k} n={n}: {pooled} pooled atoms composed in {secs:.3} s into {} atoms ({} density atoms); policies built in {built:.3} s",
        c.model_order(),
        c.density().len()
    );
    Ok(())
}
