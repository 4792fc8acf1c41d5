//! `cargo xtask compose` and `crossval`: merging policy files (`lab::compose_files`), and
//! Table II with its pictures (`lab::crossval::run_seeds`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use lab::{CombineSpec, RunLayout};

use lab::domain;

/// Arguments of `cargo xtask compose`.
#[derive(Debug, Args)]
pub struct ComposeArgs {
    /// Policy files to compose.
    #[arg(long, num_args = 1.., required = true)]
    pub policies: Vec<PathBuf>,
    /// Output policy file.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub combine: CombineSpec,
}

/// Arguments of `cargo xtask crossval`.
#[derive(Debug, Args)]
pub struct CrossvalArgs {
    /// Directory holding <world>/policy.knaf (or <world>/seed<k>/policy.knaf with --seeds).
    #[arg(long, default_value = "runs")]
    pub runs: PathBuf,
    /// Independently trained policy sets to average over (>= 1).
    #[arg(long, default_value_t = 1, value_parser = domain::at_least_one, allow_hyphen_values = true)]
    pub seeds: u64,
    #[command(flatten)]
    pub combine: CombineSpec,
}

pub fn compose_cmd(args: ComposeArgs) -> Result<()> {
    let opts = args.combine.merge()?;
    let (files, labels) = lab::policies::load_inputs(&args.policies, &args.out)?;
    let (start, bar) = (Instant::now(), indicatif::ProgressBar::new(0));
    bar.set_style(indicatif::ProgressStyle::with_template(
        "{msg} [{bar:30}] {pos}/{len}",
    )?);
    let composite = lab::policies::compose_policies_observed(&files, &labels, &opts, &mut |p| {
        bar.set_message(format!("{:?} of {} pooled atoms", p.stage, p.atoms));
        bar.set_length(p.total as u64);
        bar.set_position(p.done as u64);
        true
    });
    bar.finish_and_clear();
    let composite = composite.with_context(|| format!("composing {:?}", args.policies))?;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    composite.save(&args.out)?;
    println!(
        "composed {} policies into {} (model order {}) in {ms:.1} ms",
        args.policies.len(),
        args.out.display(),
        composite.model.model_order()
    );
    Ok(())
}

pub fn crossval(args: CrossvalArgs) -> Result<()> {
    let layout = RunLayout::new(&args.runs, args.seeds);
    let md = lab::crossval::run_seeds(
        &layout,
        &crate::train::worlds_dir(),
        &args.combine.combine(),
    )?;
    println!("{md}");
    Ok(())
}
