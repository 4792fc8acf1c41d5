//! `cargo xtask stress`: replays the reliability cases of issue 12 ([`lab::stress`]) against
//! this binary, each in its own child process, and prints a table of cases, outcomes and peak
//! memory. Exits non-zero on any panic, hang, silent acceptance or lost file.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;

/// Arguments of `cargo xtask stress`.
#[derive(Debug, Args)]
pub struct StressArgs {
    /// Scratch directory (emptied first; the cases' run directories and files go here).
    #[arg(long, default_value = "runs/stress")]
    pub out: PathBuf,
    /// Seconds the huge evaluation runs before it is stopped and its peak memory read.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..))]
    pub eval_seconds: u64,
}

/// Runs every case; fails if any case did not pass.
pub fn stress(args: StressArgs) -> Result<()> {
    let exe = std::env::current_exe().context("locating this binary")?;
    let rows = lab::stress::run(&exe, &args.out, args.eval_seconds)?;
    println!("| case | outcome | peak memory |");
    println!("|---|---|---|");
    for r in &rows {
        let mb = r.peak_kb as f64 / 1024.0;
        println!("| {} | {} | {mb:.1} MB |", r.name, r.verdict.text());
    }
    let bad = rows.iter().filter(|r| !r.verdict.passed()).count();
    println!("\n{} cases, {bad} failed", rows.len());
    if bad > 0 {
        bail!("{bad} of {} stress cases failed", rows.len());
    }
    Ok(())
}
