//! `cargo xtask figures`: the paper's Fig. 3, 10 seeds on Round for 100K steps, with the mean
//! and individual curves of episode reward, Bellman error and model order.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use knaf::{Silent, TrainConfig, Trainer};
use rayon::prelude::*;

use crate::repo_root;
use crate::train::{make_env, world_file, write_curves};

/// Arguments of `cargo xtask figures`.
#[derive(Debug, Args)]
pub struct FiguresArgs {
    /// Seeds (the paper: 10).
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// Steps per run (the paper: 100K).
    #[arg(long, default_value_t = 100_000)]
    pub steps: u64,
    /// Output directory.
    #[arg(long, default_value = "runs/figures")]
    pub out: PathBuf,
}

pub fn figures(args: FiguresArgs) -> Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let base = TrainConfig::load(&repo_root().join("configs/round.toml"))?;
    let runs: Vec<Trainer<sim2d::Env>> = (0..args.seeds)
        .into_par_iter()
        .map(|seed| {
            let cfg = TrainConfig {
                seed,
                max_steps: args.steps,
                tests_to_pass: 0,
                ..base.clone()
            };
            let env = make_env(&world_file("round"), &cfg.sim, seed)?;
            let mut t = Trainer::new(cfg, env, None)?;
            t.run(&mut Silent)?;
            Ok(t)
        })
        .collect::<Result<_>>()?;
    let series: Vec<_> = runs.iter().map(|t| (t.episodes(), t.tests())).collect();
    let path = args.out.join("fig3-round.svg");
    write_curves(&path, &format!("Round, {} seeds", args.seeds), &series)?;
    for t in &runs {
        let last = t.episodes().last();
        println!(
            "seed {}: {} episodes, last episode reward {:.0}, model order {}, Bellman error {:.2}",
            t.config().seed,
            t.episodes().len(),
            last.map_or(0.0, |e| e.reward),
            t.model().model_order(),
            t.bellman_error()
        );
    }
    println!("wrote {}", path.display());
    Ok(())
}
