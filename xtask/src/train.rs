//! `cargo xtask train`, `train-all` and `eval`: progress bars and the files of each run.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use knaf::{Checkpoint, EpisodeRecord, Observer, PolicyFile, Progress, TrainConfig};
use lab::{RunDir, RunLayout, RunOutput, Start, TrainJob};

use crate::{domain, repo_root};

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
    #[arg(long)]
    pub init: Option<PathBuf>,
}

/// Arguments of `cargo xtask train-all`.
#[derive(Debug, Args)]
pub struct TrainAllArgs {
    /// Independent seeds per world.
    #[arg(long, default_value_t = 1, value_parser = domain::at_least_one, allow_hyphen_values = true)]
    pub seeds: u64,
    /// Step cap (default: the config's, 700K).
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
    /// Test the policy behind a scan shield (`sim2d::Shield`, default settings), as `cargo
    /// xtask heldout --shield` does.
    #[arg(long)]
    pub shield: bool,
}

/// The paper's worlds directory.
pub fn worlds_dir() -> PathBuf {
    repo_root().join("worlds")
}

/// The config `train-all` uses for one of the paper's worlds: the default (written out in
/// configs/default.toml) for all four.
fn world_config(_world: &str) -> lab::Result<TrainConfig> {
    Ok(TrainConfig::default())
}

/// Draws a test drive (`knaf::evaluate`'s trajectory and crashes) on its world.
pub fn write_test_drive(
    world: &Path,
    r: &knaf::TestResult,
    title: &str,
    path: &Path,
) -> Result<()> {
    let w = sim2d::World::load(world)?;
    let poses: Vec<sim2d::Pose> = r
        .trajectory
        .iter()
        .map(|&(x, y)| sim2d::Pose { x, y, yaw: 0.0 })
        .collect();
    sim2d::Picture::new(&w)
        .title(title)
        .trajectory(&poses)
        .crashes(&r.crash_indices)
        .breaks(&r.breaks)
        .write(path)?;
    Ok(())
}

/// A progress bar per run; it also times each episode (for metrics.csv's steps per second, so
/// that the policy files themselves stay deterministic).
pub(crate) struct BarObserver {
    bar: ProgressBar,
    start: Instant,
    start_step: u64,
    rates: HashMap<u64, f64>,
    last: (u64, Instant),
}

impl BarObserver {
    fn new(bars: &MultiProgress, p: &lab::Prepared) -> Self {
        let (job, t) = (p.job(), p.trainer());
        let mut o = bar(
            bars,
            &format!("{}/{}", job.name, t.config().seed),
            t.config().max_steps,
        );
        o.start_step = t.step();
        o.last.0 = t.step();
        o
    }
}

/// A progress bar for a run of `total` steps, labelled `prefix`.
pub(crate) fn bar(bars: &MultiProgress, prefix: &str, total: u64) -> BarObserver {
    let bar = bars.add(ProgressBar::new(total));
    bar.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos:>7}/{len:7} {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(prefix.to_string());
    let start = Instant::now();
    BarObserver {
        bar,
        start,
        start_step: 0,
        rates: HashMap::new(),
        last: (0, start),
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
        self.bar.set_position(p.step);
        self.bar.set_message(format!(
            "ep reward {:>7.0}  test {:>6}  bellman {:>7.3}  order {:>4}  {:>6.0} steps/s",
            p.last_reward,
            p.last_test.map_or("-".to_string(), |t| format!("{t:.0}")),
            p.bellman_error,
            p.model_order,
            rate
        ));
        true
    }

    fn checkpoint(&mut self, _c: &Checkpoint) -> knaf::Result<()> {
        Ok(())
    }
}

/// Trains `jobs` side by side with a progress bar each, then writes each run's metrics, tests,
/// curves and final test drive into its directory.
pub fn run_jobs(jobs: Vec<TrainJob>) -> Result<Vec<RunOutput>> {
    Ok(
        run_jobs_selecting(&MultiProgress::new(), jobs, &HashMap::new())?
            .into_iter()
            .map(|(o, _)| o)
            .collect(),
    )
}

/// [`run_jobs`], where the run in each directory that `selections` names keeps its best
/// checkpoint by that selection's tests (in the run's `best.knaf`), which comes back with it.
/// The progress bars join `bars`.
pub fn run_jobs_selecting(
    bars: &MultiProgress,
    jobs: Vec<TrainJob>,
    selections: &HashMap<PathBuf, lab::select::Selection>,
) -> Result<Vec<(RunOutput, Option<lab::select::Selected>)>> {
    let mut outs = Vec::new();
    for r in lab::train_many(jobs, |p| {
        for f in p.lock().removed() {
            bars.suspend(|| eprintln!("removed a stale temporary file {}", f.display()));
        }
        let job = p.job();
        lab::select::Selecting::new(
            BarObserver::new(bars, p),
            selections.get(job.dir.dir()),
            &job.dir.best(),
            &job.world.display().to_string(),
        )
    }) {
        let (out, obs) = r.map_err(with_hint)?;
        let (obs, selected) = obs.into_parts();
        let s = &out.summary;
        let best = selected.as_ref().map_or(String::new(), |b| {
            format!(
                ", best at {} ({} of {} driven)",
                b.step, b.score.driven, b.score.tests
            )
        });
        obs.bar.finish_with_message(format!(
            "{:?} at {} steps, order {}, test {:.0}, {:.1} s{best}",
            s.finish, s.steps, s.model_order, s.test_reward, s.wall_s
        ));
        let dir = &out.job.dir;
        sim2d::write_atomic(
            dir.metrics(),
            lab::report::metrics_csv(&out.episodes, &obs.rates).as_bytes(),
        )?;
        sim2d::write_atomic(dir.tests(), lab::report::tests_csv(&out.tests).as_bytes())?;
        let curves = lab::plot::curves_svg(&out.job.name, &[(&out.episodes, &out.tests)]);
        sim2d::write_atomic(dir.curves(), curves.as_bytes())?;
        let title = format!(
            "{}: final {}-step test, reward {:.0}, {} crashes",
            out.job.name,
            thousands(out.final_test.steps),
            out.final_test.reward,
            out.final_test.crashes
        );
        write_test_drive(&out.job.world, &out.final_test, &title, &dir.trajectory())?;
        outs.push((out, selected));
    }
    Ok(outs)
}

/// A divergence says how to continue from the run's last good checkpoint.
fn with_hint(e: lab::Error) -> anyhow::Error {
    let hint = match &e {
        lab::Error::Training {
            world,
            good_checkpoint: Some((path, _)),
            source,
        } if matches!(**source, knaf::Error::Diverged { .. }) => {
            let dir = path.parent().unwrap_or(Path::new("."));
            Some(format!(
                "to continue from the last good checkpoint with smaller step sizes: cargo xtask \
                 train --world {} --out {} --resume --allow-changes --config SMALLER.toml",
                world.display(),
                dir.display()
            ))
        }
        lab::Error::ResumeMismatch { .. } => {
            Some("to continue with the new settings: add --allow-changes to --resume".into())
        }
        _ => None,
    };
    match hint {
        Some(h) => anyhow::Error::new(e).context(h),
        None => e.into(),
    }
}

/// 1000 as "1,000".
fn thousands(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

pub fn train(args: TrainArgs) -> Result<()> {
    let loaded = match &args.config {
        Some(p) => Some(TrainConfig::load(p)?),
        None => None,
    };
    let mut config = loaded.clone().unwrap_or_default();
    if let Some(s) = args.seed {
        config.seed = s;
    }
    if let Some(m) = args.max_steps {
        config.max_steps = m;
    }
    let start = match (&args.init, args.resume) {
        (Some(_), true) => bail!("--init and --resume exclude each other"),
        (Some(p), false) => Start::Init(Box::new(knaf::load_model(p)?)),
        (None, true) => Start::Resume(lab::Resume {
            max_steps: args.max_steps,
            config: loaded,
            seed: args.seed,
            allow_changes: args.allow_changes,
        }),
        (None, false) => Start::Fresh,
    };
    let name = args
        .world
        .file_stem()
        .map_or("world".into(), |s| s.to_string_lossy().into_owned());
    let job = TrainJob {
        world: args.world.clone(),
        name,
        config,
        dir: RunDir::new(&args.out),
        start,
    };
    let out = run_jobs(vec![job])?.remove(0);
    let s = &out.summary;
    println!(
        "{}: {} steps ({:?}), model order {}, loss {:.2}, test reward {:.0}, {:.1} s; files in {}",
        s.world,
        s.steps,
        s.finish,
        s.model_order,
        s.loss,
        s.test_reward,
        s.wall_s,
        args.out.display()
    );
    Ok(())
}

pub fn train_all(args: TrainAllArgs) -> Result<()> {
    let layout = RunLayout::new(&args.out, args.seeds);
    let mut jobs = lab::paper_jobs(&worlds_dir(), world_config, &layout)?;
    if let Some(m) = args.max_steps {
        for j in &mut jobs {
            j.config.max_steps = m;
        }
    }
    let start = Instant::now();
    let outs = run_jobs(jobs)?;
    let summaries: Vec<_> = outs.into_iter().map(|o| o.summary).collect();
    let (md, csv) = lab::report::table1(
        &summaries,
        start.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
    );
    let (md_path, csv_path) = layout.train_all();
    sim2d::write_atomic(&csv_path, csv.as_bytes())?;
    sim2d::write_atomic(&md_path, md.as_bytes())?;
    println!("{md}");
    Ok(())
}

pub fn eval(args: EvalArgs) -> Result<()> {
    let policy = PolicyFile::load(&args.policy)?;
    let sim = policy.sim_settings();
    let protocol = lab::Protocol {
        steps: args.steps,
        seed: args.seed,
    };
    let context = || {
        format!(
            "testing {} in {}",
            args.policy.display(),
            args.world.display()
        )
    };
    let (r, replaced) = if args.shield {
        let shield = lab::heldout::default_shield(sim)?;
        let spawn = sim2d::World::load(&args.world)?.spawn();
        let (r, replaced) = lab::heldout::test_shielded_from(
            &policy.model,
            &args.world,
            spawn,
            sim,
            // The policy's own noise, as the unshielded test has it.
            &lab::heldout::Condition {
                name: "eval",
                range_noise: sim.range_noise,
                turn_noise: 0.0,
            },
            protocol,
            Some(&shield),
        )
        .with_context(context)?;
        (r, Some(replaced))
    } else {
        let r = lab::crossval::test_in(&policy.model, &args.world, sim, protocol)
            .with_context(context)?;
        (r, None)
    };
    if args.json {
        let mut j =
            serde_json::json!({ "reward": r.reward, "crashes": r.crashes, "steps": r.steps });
        if let Some(n) = replaced {
            j["shield_replaced"] = n.into();
        }
        println!("{j}");
    } else {
        print!(
            "reward {:.0}, crashes {}, over {} steps",
            r.reward, r.crashes, r.steps
        );
        match replaced {
            Some(n) => println!("; the shield replaced {n} commands"),
            None => println!(),
        }
    }
    Ok(())
}
