//! `cargo xtask train`, `train-all` and `eval`: progress bars and the files of each run.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use knaf::{Checkpoint, EpisodeRecord, Observer, PolicyFile, Progress, TrainConfig};
use lab::select::Selected;
use lab::{Overrides, RunDir, RunLayout, RunOutput, TrainJob};

use crate::repo_root;
use lab::domain;

/// Arguments of `cargo xtask train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The world file to train in.
    #[arg(long)]
    pub world: PathBuf,
    /// A TOML config (default: `knaf::TrainConfig::default()`, what train-all uses, written
    /// out in configs/default.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed (overrides the config's).
    #[arg(long, value_parser = domain::any_u64, allow_hyphen_values = true)]
    pub seed: Option<u64>,
    /// Step cap (overrides the config's).
    #[arg(long, value_parser = domain::at_least_one, allow_hyphen_values = true)]
    pub max_steps: Option<u64>,
    /// Output directory.
    #[arg(long, default_value = "runs/train")]
    pub out: PathBuf,
    /// Continue from DIR/checkpoint.knaf (or DIR/checkpoint.good.knaf if the latest is not
    /// healthy), in the run's world with the run's settings: a --world of other content, a
    /// --config or --seed that differs is refused unless --allow-changes.
    #[arg(long)]
    pub resume: bool,
    /// With --resume: continue with the --world, --config and --seed given where they differ
    /// from the run's (smaller step sizes after a divergence, say); the policy's provenance
    /// records each change.
    #[arg(long, requires = "resume")]
    pub allow_changes: bool,
    /// Start from an existing policy (a composite included) or a checkpoint's model instead
    /// of zero.
    #[arg(long, conflicts_with = "resume")]
    pub init: Option<PathBuf>,
}

/// Arguments of `cargo xtask train-all` and `reproduce`.
#[derive(Debug, Clone, Args)]
pub struct TrainAllArgs {
    /// Independently trained policy sets: seeds per world (>= 1).
    #[arg(long, default_value_t = 1, value_parser = domain::at_least_one, allow_hyphen_values = true)]
    pub seeds: u64,
    /// Step cap of each training run, >= 1 (default: the config's, 700K).
    #[arg(long, value_parser = domain::at_least_one, allow_hyphen_values = true)]
    pub max_steps: Option<u64>,
    /// Output directory.
    #[arg(long, default_value = "runs")]
    pub out: PathBuf,
}

/// Arguments of `cargo xtask eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The policy file.
    #[arg(long)]
    pub policy: PathBuf,
    /// The world file.
    #[arg(long)]
    pub world: PathBuf,
    /// Test steps.
    #[arg(long, default_value_t = 1000, value_parser = domain::at_least_one, allow_hyphen_values = true)]
    pub steps: u64,
    /// Seed of the test.
    #[arg(long, default_value_t = 0, value_parser = domain::any_u64, allow_hyphen_values = true)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Test the policy behind a scan shield (`sim2d::Shield`) with the `[shield]` table of the
    /// policy's config, or the default settings, as `cargo xtask heldout --shield` has them.
    #[arg(long)]
    pub shield: bool,
}

/// The paper's worlds directory.
pub fn worlds_dir() -> PathBuf {
    repo_root().join("worlds")
}

/// Progress bars for runs trained side by side, each run's files written when it finishes.
#[derive(Debug, Default)]
pub struct Bars(MultiProgress);

/// A progress bar per run; it also times each episode (for metrics.csv's steps per second, so
/// that the policy files themselves stay deterministic).
pub struct BarObserver {
    bar: ProgressBar,
    start: Instant,
    start_step: u64,
    rates: HashMap<u64, f64>,
    last: (u64, Instant),
}

impl lab::Reporter for Bars {
    type Run = BarObserver;

    fn start(&self, label: &str, step: u64, total: u64) -> BarObserver {
        let bar = self.0.add(ProgressBar::new(total));
        bar.set_style(
            ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos:>7}/{len:7} {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(label.to_string());
        let start = Instant::now();
        BarObserver {
            bar,
            start,
            start_step: step,
            rates: HashMap::new(),
            last: (step, start),
        }
    }

    fn finish(
        &self,
        out: &RunOutput,
        obs: BarObserver,
        selected: Option<&Selected>,
    ) -> lab::Result<()> {
        obs.bar.finish_with_message(out.summary.line(selected));
        out.write_files(&obs.rates)
    }

    fn note(&self, line: &str) {
        self.0.suspend(|| eprintln!("{line}"));
    }
}

impl Observer for BarObserver {
    fn episode(&mut self, e: &EpisodeRecord) {
        let now = Instant::now();
        let (step, at) = self.last;
        let dt = now.duration_since(at).as_secs_f64();
        if dt > 0.0 {
            self.rates.insert(e.step, (e.step - step) as f64 / dt);
        }
        self.last = (e.step, now);
    }

    fn progress(&mut self, p: &Progress) -> bool {
        let rate = (p.step - self.start_step) as f64 / self.start.elapsed().as_secs_f64().max(1e-9);
        // The share of the commands the shield replaced so far.
        let shield = (p.interventions > 0).then(|| {
            format!(
                "  shield {:>5.1}%",
                100.0 * p.interventions as f64 / p.step.max(1) as f64
            )
        });
        self.bar.set_position(p.step);
        self.bar.set_message(format!(
            "ep reward {:>7.0}  test {:>6}  bellman {:>7.3}  order {:>4}  {:>6.0} steps/s{}",
            p.last_reward,
            p.last_test.map_or("-".to_string(), |t| format!("{t:.0}")),
            p.bellman_error,
            p.model_order,
            rate,
            shield.unwrap_or_default()
        ));
        true
    }

    fn checkpoint(&mut self, _c: &Checkpoint) -> knaf::Result<()> {
        Ok(())
    }
}

/// Trains `jobs` side by side with a progress bar each, writing each run's files.
pub fn run_jobs(jobs: Vec<TrainJob>) -> Result<Vec<RunOutput>> {
    let outs = lab::train_jobs(jobs, &HashMap::new(), &Bars::default()).map_err(with_hint)?;
    Ok(outs.into_iter().map(|(o, _)| o).collect())
}

/// The error with the CLI's hint on how to go on, if it has one.
pub fn with_hint(e: lab::Error) -> anyhow::Error {
    match e.hint() {
        Some(h) => anyhow::Error::new(e).context(h),
        None => e.into(),
    }
}

pub fn train(args: TrainArgs) -> Result<()> {
    let config = args.config.as_deref().map(TrainConfig::load).transpose()?;
    let init = args.init.as_deref().map(knaf::load_model).transpose()?;
    let overrides = Overrides {
        seed: args.seed,
        max_steps: args.max_steps,
        resume: args.resume,
        allow_changes: args.allow_changes,
        init: init.map(Box::new),
    };
    let job = TrainJob::for_world(&args.world, RunDir::new(&args.out), config, overrides)?;
    let out = run_jobs(vec![job])?.remove(0);
    let s = &out.summary;
    println!("{}", lab::report::train_line(s, &args.out));
    if let Some(line) = lab::report::intervention_line(s, &out.tests) {
        println!("{line}");
    }
    Ok(())
}

pub fn train_all(args: TrainAllArgs) -> Result<()> {
    let layout = RunLayout::new(&args.out, args.seeds);
    let md = lab::train::train_all(&layout, &worlds_dir(), args.max_steps, &Bars::default())
        .map_err(with_hint)?;
    println!("{md}");
    Ok(())
}

pub fn eval(args: EvalArgs) -> Result<()> {
    let policy = PolicyFile::load(&args.policy)?;
    let protocol = lab::Protocol {
        steps: args.steps,
        seed: args.seed,
    };
    // The policy's own [shield] table, or the defaults.
    let shield = args.shield.then(|| {
        policy
            .config()
            .map(TrainConfig::shield_params)
            .unwrap_or_default()
    });
    let e = lab::eval(
        &policy.model,
        &args.world,
        policy.sim_settings(),
        protocol,
        shield.as_ref(),
    )
    .with_context(|| {
        format!(
            "testing {} in {}",
            args.policy.display(),
            args.world.display()
        )
    })?;
    if args.json {
        println!("{}", e.json());
    } else {
        println!("{}", e.text());
    }
    Ok(())
}
