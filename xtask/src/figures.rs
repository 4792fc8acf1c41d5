//! `cargo xtask figures`: the paper's Fig. 3, 10 seeds on Round for 100K steps, with the mean
//! and individual curves of episode reward, Bellman error and model order.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use knaf::TrainConfig;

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
    let base = TrainConfig::default();
    let world = lab::paper::world_file(&worlds_dir(), "round");
    let runs = lab::figures::fig3(&world, &base, args.seeds, args.steps)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let series: Vec<_> = runs
        .iter()
        .map(|c| (c.episodes.as_slice(), c.tests.as_slice()))
        .collect();
    let path = args.out.join("fig3-round.svg");
    let svg = lab::plot::curves_svg(&format!("Round, {} seeds", args.seeds), &series);
    sim2d::write_atomic(&path, svg.as_bytes())?;
    for c in &runs {
        println!(
            "seed {}: {} episodes, last episode reward {:.0}, model order {}, Bellman error {:.2}",
            c.seed,
            c.episodes.len(),
            c.episodes.last().map_or(0.0, |e| e.reward),
            c.model_order,
            c.bellman_error
        );
    }
    println!("wrote {}", path.display());
    Ok(())
}
