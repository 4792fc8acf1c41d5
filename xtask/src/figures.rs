//! `cargo xtask figures`: the paper's Fig. 3, 10 seeds on Round for 100K steps, with the mean
//! and individual curves of episode reward, Bellman error and model order.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use crate::train::worlds_dir;

/// Arguments of `cargo xtask figures`.
#[derive(Debug, Args)]
pub struct FiguresArgs {
    /// Seeds, >= 1 (the paper: 10).
    #[arg(long, default_value_t = 10, value_parser = lab::domain::at_least_one, allow_hyphen_values = true)]
    pub seeds: u64,
    /// Steps per run, >= 1 (the paper: 100K).
    #[arg(long, default_value_t = 100_000, value_parser = lab::domain::at_least_one, allow_hyphen_values = true)]
    pub steps: u64,
    /// Output directory.
    #[arg(long, default_value = "runs/figures")]
    pub out: PathBuf,
}

pub fn figures(args: FiguresArgs) -> Result<()> {
    let (lines, path) = lab::figures::write_fig3(&worlds_dir(), args.seeds, args.steps, &args.out)?;
    for l in lines {
        println!("{l}");
    }
    println!("wrote {}", path.display());
    Ok(())
}
