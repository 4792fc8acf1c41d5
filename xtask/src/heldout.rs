//! `cargo xtask heldout` and `cargo xtask generalist`: controllers tested in worlds none of
//! them trained in (`lab::heldout`), and the composite of specialists that is meant to drive
//! them (`lab::generalist`).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use knaf::TrainConfig;
use lab::MethodName;
use lab::generalist::{GeneralistLayout, Plan};
use lab::heldout::Benchmark;

use crate::repo_root;
use crate::train::{Bars, worlds_dir};

/// Which worlds the benchmark runs on.
#[derive(Debug, Clone, Args)]
pub struct SuiteArgs {
    /// The held-out suite's manifest (its world files lie beside it).
    #[arg(long, default_value = "worlds/heldout/manifest.toml")]
    pub suite: PathBuf,
    /// Leave out the paper's four worlds (the control).
    #[arg(long)]
    pub no_control: bool,
    /// World files to test on instead of the suite (your own maps), each from its spawn and
    /// --starts poses of its viability kernel.
    #[arg(long, num_args = 1.., conflicts_with = "suite")]
    pub worlds: Vec<PathBuf>,
    /// Random start poses per world of --worlds (beside the spawn).
    #[arg(long, default_value_t = lab::heldout::RANDOM_STARTS)]
    pub starts: usize,
}

impl SuiteArgs {
    fn benchmark(&self) -> Result<Benchmark> {
        let control = (!self.no_control).then(worlds_dir);
        if !self.worlds.is_empty() {
            return Ok(Benchmark::from_worlds(
                &self.worlds,
                self.starts,
                control.as_deref(),
            )?);
        }
        lab::suite::verify(&self.suite)?;
        Ok(Benchmark::load(&self.suite, control.as_deref())?)
    }
}

/// Arguments of `cargo xtask heldout`.
#[derive(Debug, Args)]
pub struct HeldoutArgs {
    /// Policy files to test.
    #[arg(long, num_args = 1.., required = true)]
    pub policies: Vec<PathBuf>,
    /// Their names in the tables (default: the file stems).
    #[arg(long, num_args = 1..)]
    pub names: Vec<String>,
    /// Also test the policies together without merging them: switching, mixture or both.
    #[arg(long, value_parser = ["switching", "mixture"], num_args = 1..)]
    pub runtime: Vec<String>,
    /// Also test every controller with its commands passing a scan shield (`sim2d::Shield`,
    /// default settings: a 360-ray lidar of its own and a 20 s look-ahead), and the shield
    /// alone (commanding straight ahead).
    #[arg(long)]
    pub shield: bool,
    #[command(flatten)]
    pub suite: SuiteArgs,
    /// Output directory (heldout.md, heldout.csv, pictures/).
    #[arg(long, default_value = "runs/heldout")]
    pub out: PathBuf,
}

/// Arguments of `cargo xtask generalist`.
#[derive(Debug, Args)]
pub struct GeneralistArgs {
    /// The specialists' training worlds' manifest (never the held-out suite).
    #[arg(long, default_value = "worlds/train/manifest.toml")]
    pub train: PathBuf,
    /// The specialists' config [default: configs/generalist.toml].
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub suite: SuiteArgs,
    /// Output directory.
    #[arg(long, default_value = "runs/generalist")]
    pub out: PathBuf,
    /// Skip the domain-randomised baseline (its training, on the specialists' total step
    /// budget, is most of the command's time).
    #[arg(long)]
    pub no_baseline: bool,
    /// Random start poses per training world (beside its spawn) of the tests that pick each
    /// specialist's best checkpoint, and the baseline's; 0 keeps what each run learned last.
    #[arg(long, default_value_t = 9)]
    pub select_starts: usize,
    /// Steps of fine-tuning the composite on the training worlds (0: none).
    #[arg(long, default_value_t = 200_000)]
    pub finetune_steps: u64,
}

pub fn heldout(args: HeldoutArgs) -> Result<()> {
    if !args.names.is_empty() && args.names.len() != args.policies.len() {
        bail!(
            "--names gives {} names for {} policies",
            args.names.len(),
            args.policies.len()
        );
    }
    let _lock = lab::RunLock::acquire(&lab::RunDir::new(&args.out))?;
    let (files, _) = lab::policies::load_all(&args.policies)?;
    let names: Vec<String> = if args.names.is_empty() {
        args.policies
            .iter()
            .map(|p| lab::policies::stem(p))
            .collect()
    } else {
        args.names.clone()
    };
    let methods = args
        .runtime
        .iter()
        .map(|n| n.parse::<MethodName>())
        .collect::<lab::Result<Vec<_>>>()?;
    let bench = args.suite.benchmark()?;
    let outcome = lab::heldout::test_policies(&bench, &files, &names, &methods, args.shield)?;
    let md = outcome.write(&args.out)?;
    println!("{md}");
    Ok(())
}

pub fn generalist(args: GeneralistArgs) -> Result<()> {
    let config_path = args
        .config
        .clone()
        .unwrap_or_else(|| repo_root().join("configs/generalist.toml"));
    let layout = GeneralistLayout::new(&args.out);
    let lock = lab::generalist::lock(&layout)?;
    let options = lab::generalist::Options {
        plan: Plan::from_manifest(
            &args.train,
            TrainConfig::load(&config_path)?,
            args.select_starts,
        )?,
        benchmark: args.suite.benchmark()?,
        paper_worlds: worlds_dir(),
        layout,
        baseline: !args.no_baseline,
        finetune_steps: args.finetune_steps,
    };
    let md = lab::generalist::run_locked(&lock, &options, &Bars::default())
        .map_err(crate::train::with_hint)?;
    println!("{md}");
    Ok(())
}
