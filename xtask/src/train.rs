//! `cargo xtask train`, `train-all` and `eval`: training runs, the Table I reproduction and the
//! test protocol.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use knaf::{
    Checkpoint, EpisodeRecord, Finish, Knaf, Observer, PolicyFile, Progress, Provenance,
    TestRecord, TrainConfig, Trainer,
};
use rayon::prelude::*;

use crate::plot::{Panel, Series, panels_svg};
use crate::repo_root;

/// The paper's four worlds, in its policy numbering (1 Round, 2 Maze, 3 Circuit 2, 4 Circuit 1).
pub const WORLDS: [&str; 4] = ["round", "maze", "circuit2", "circuit1"];

/// Table I of the paper: (steps, model order, loss).
pub fn paper_table1(world: &str) -> (u64, usize, f64) {
    match world {
        "round" => (230_000, 224, 2.24),
        "maze" => (630_000, 779, 16.04),
        "circuit2" => (280_000, 467, 36.40),
        "circuit1" => (500_000, 578, 47.97),
        _ => (0, 0, f64::NAN),
    }
}

/// Arguments of `cargo xtask train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The world file to train in.
    #[arg(long)]
    pub world: PathBuf,
    /// A TOML config (default: the paper's hyper-parameters).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed (overrides the config's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Step cap (overrides the config's).
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Output directory.
    #[arg(long, default_value = "runs/train")]
    pub out: PathBuf,
    /// Continue from DIR/checkpoint.knaf.
    #[arg(long)]
    pub resume: bool,
    /// Start from an existing policy (a composite included) instead of zero.
    #[arg(long)]
    pub init: Option<PathBuf>,
}

/// Arguments of `cargo xtask train-all`.
#[derive(Debug, Args)]
pub struct TrainAllArgs {
    /// Independent seeds per world.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    /// Step cap (default: the configs', 700K).
    #[arg(long)]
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
    #[arg(long, default_value_t = 1000)]
    pub steps: u64,
    /// Seed of the test.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// The environment for a world file, built as `sim` says.
pub fn make_env(world: &Path, sim: &knaf::SimSettings, seed: u64) -> Result<sim2d::Env> {
    sim.env(world, seed)
        .with_context(|| format!("building the environment in {}", world.display()))
}

/// The world file of one of the paper's worlds.
pub fn world_file(name: &str) -> PathBuf {
    repo_root().join("worlds").join(format!("{name}.toml"))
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
        .write(path)?;
    Ok(())
}

/// What one finished run produced.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub world: String,
    pub seed: u64,
    pub steps: u64,
    pub model_order: usize,
    pub loss: f64,
    pub test_reward: f64,
    pub wall_s: f64,
    pub finish: Finish,
}

struct BarObserver {
    bar: ProgressBar,
    ckpt_path: PathBuf,
    start: Instant,
    start_step: u64,
    /// Training steps per second of wall time over each episode of this process, by the step
    /// at which the episode ended (episodes before a `--resume` have none).
    rates: std::collections::HashMap<u64, f64>,
    last: (u64, Instant),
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
    fn checkpoint(&mut self, c: &Checkpoint) -> knaf::Result<()> {
        c.save(&self.ckpt_path)
    }
}

fn bar_style() -> ProgressStyle {
    ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos:>7}/{len:7} {msg}")
        .expect("valid template")
        .progress_chars("=> ")
}

/// How a run starts.
pub enum Start {
    /// From zero, or from an existing policy.
    Fresh { init: Option<Box<Knaf>> },
    /// From `out/checkpoint.knaf`, optionally with a new step cap.
    Resume { max_steps: Option<u64> },
}

/// Trains one run and writes its files into `out`. Returns the summary.
pub fn run_one(
    world_path: &Path,
    world_name: &str,
    cfg: TrainConfig,
    out: &Path,
    start: Start,
    bars: &MultiProgress,
) -> Result<RunSummary> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let ckpt_path = out.join("checkpoint.knaf");
    let mut trainer = if let Start::Resume { max_steps } = start {
        let ck = Checkpoint::load(&ckpt_path).context("--resume needs the run's checkpoint")?;
        let env = make_env(world_path, &ck.config.sim, ck.config.seed)?;
        let mut t = Trainer::resume(ck, env)?;
        // `--max-steps` given now moves the cap (to continue a run that reached its old one).
        if let Some(m) = max_steps {
            t.set_max_steps(m);
        }
        t
    } else {
        let init = match start {
            Start::Fresh { init } => init.map(|b| *b),
            Start::Resume { .. } => None,
        };
        let env = make_env(world_path, &cfg.sim, cfg.seed)?;
        Trainer::new(cfg.clone(), env, init)?
    };
    let bar = bars.add(ProgressBar::new(trainer.config().max_steps));
    bar.set_style(bar_style());
    bar.set_prefix(format!("{world_name}/{}", trainer.config().seed));
    let start = Instant::now();
    let mut obs = BarObserver {
        bar: bar.clone(),
        ckpt_path,
        start,
        start_step: trainer.step(),
        rates: std::collections::HashMap::new(),
        last: (trainer.step(), start),
    };
    let finish = match trainer.run(&mut obs) {
        Ok(f) => f,
        Err(e) => {
            bar.abandon_with_message(format!("failed: {e}"));
            return Err(anyhow::Error::new(e).context(format!(
                "training in {} (the last good checkpoint is kept in {})",
                world_path.display(),
                out.join("checkpoint.knaf").display()
            )));
        }
    };
    let wall_s = start.elapsed().as_secs_f64();
    let cfg = trainer.config().clone();
    let final_test = trainer.test_now()?;
    bar.finish_with_message(format!(
        "{:?} at {} steps, order {}, test {:.0}, {:.1} s",
        finish,
        trainer.step(),
        trainer.model().model_order(),
        final_test.reward,
        wall_s
    ));
    let summary = RunSummary {
        world: world_name.to_string(),
        seed: cfg.seed,
        steps: trainer.step(),
        model_order: trainer.model().model_order(),
        loss: trainer.bellman_error(),
        test_reward: final_test.reward,
        wall_s,
        finish,
    };
    write_metrics(out, trainer.episodes(), trainer.tests(), &obs.rates)?;
    write_curves(
        &out.join("curves.svg"),
        world_name,
        &[(trainer.episodes(), trainer.tests())],
    )?;
    let title = format!(
        "{world_name}: final 1,000-step test, reward {:.0}, {} crashes",
        final_test.reward, final_test.crashes
    );
    write_test_drive(world_path, &final_test, &title, &out.join("trajectory.svg"))?;
    let provenance = Provenance {
        source: world_path.display().to_string(),
        seed: cfg.seed,
        steps: trainer.step(),
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        config: cfg.to_toml(),
    };
    PolicyFile {
        model: trainer.into_model(),
        provenance,
    }
    .save(&out.join("policy.knaf"))?;
    Ok(summary)
}

fn write_metrics(
    out: &Path,
    episodes: &[EpisodeRecord],
    tests: &[TestRecord],
    rates: &std::collections::HashMap<u64, f64>,
) -> Result<()> {
    let mut s = String::from(
        "step,episode,reward,length,bellman_error,model_order,density_order,steps_per_s\n",
    );
    for e in episodes {
        let rate = rates
            .get(&e.step)
            .map_or(String::new(), |r| format!("{r:.0}"));
        let _ = writeln!(
            s,
            "{},{},{},{},{:.6},{},{},{rate}",
            e.step, e.episode, e.reward, e.length, e.bellman_error, e.model_order, e.density_order
        );
    }
    sim2d::write_atomic(out.join("metrics.csv"), s.as_bytes())?;
    let mut t = String::from("step,test_reward,crashes,model_order,bellman_error\n");
    for r in tests {
        let _ = writeln!(
            t,
            "{},{},{},{},{:.6}",
            r.step, r.reward, r.crashes, r.model_order, r.bellman_error
        );
    }
    sim2d::write_atomic(out.join("tests.csv"), t.as_bytes())?;
    Ok(())
}

const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];

/// Reward, Bellman error and model order against steps, one line per run (and their mean when
/// there are several).
pub fn write_curves(
    path: &Path,
    title: &str,
    runs: &[(&[EpisodeRecord], &[TestRecord])],
) -> Result<()> {
    let many = runs.len() > 1;
    let mut rew = Vec::new();
    let mut bel = Vec::new();
    let mut ord = Vec::new();
    for (i, (eps, _)) in runs.iter().enumerate() {
        let color = if many {
            "#888"
        } else {
            PALETTE[i % PALETTE.len()]
        };
        let (w, o) = if many { (1.0, 0.5) } else { (1.5, 1.0) };
        rew.push(Series {
            points: eps.iter().map(|e| (e.step as f64, e.reward)).collect(),
            color,
            width: w,
            opacity: o,
        });
        bel.push(Series {
            points: eps
                .iter()
                .map(|e| (e.step as f64, e.bellman_error))
                .collect(),
            color,
            width: w,
            opacity: o,
        });
        ord.push(Series {
            points: eps
                .iter()
                .map(|e| (e.step as f64, e.model_order as f64))
                .collect(),
            color,
            width: w,
            opacity: o,
        });
    }
    if many {
        // Means on a common grid of steps (last value of each run at or before the grid point).
        let max_step = runs
            .iter()
            .filter_map(|(e, _)| e.last().map(|r| r.step))
            .max()
            .unwrap_or(1);
        let grid: Vec<u64> = (1..=100).map(|k| max_step * k / 100).collect();
        let mean_of = |f: &dyn Fn(&EpisodeRecord) -> f64| -> Vec<(f64, f64)> {
            grid.iter()
                .filter_map(|&g| {
                    let vals: Vec<f64> = runs
                        .iter()
                        .filter_map(|(e, _)| e.iter().rev().find(|r| r.step <= g).map(f))
                        .collect();
                    (!vals.is_empty())
                        .then(|| (g as f64, vals.iter().sum::<f64>() / vals.len() as f64))
                })
                .collect()
        };
        rew.push(Series {
            points: mean_of(&|e| e.reward),
            color: "black",
            width: 2.5,
            opacity: 1.0,
        });
        bel.push(Series {
            points: mean_of(&|e| e.bellman_error),
            color: "black",
            width: 2.5,
            opacity: 1.0,
        });
        ord.push(Series {
            points: mean_of(&|e| e.model_order as f64),
            color: "black",
            width: 2.5,
            opacity: 1.0,
        });
    }
    let t1 = format!("{title}: episode reward");
    let panels = [
        Panel {
            title: &t1,
            x_label: "training steps",
            series: rew,
            log_y: false,
        },
        Panel {
            title: "Bellman error (windowed)",
            x_label: "training steps",
            series: bel,
            log_y: true,
        },
        Panel {
            title: "model order",
            x_label: "training steps",
            series: ord,
            log_y: false,
        },
    ];
    sim2d::write_atomic(path, panels_svg(&panels).as_bytes())?;
    Ok(())
}

pub fn train(args: TrainArgs) -> Result<()> {
    let mut cfg = match &args.config {
        Some(p) => TrainConfig::load(p)?,
        None => TrainConfig::default(),
    };
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    if let Some(m) = args.max_steps {
        cfg.max_steps = m;
    }
    let start = match (&args.init, args.resume) {
        (Some(_), true) => bail!("--init and --resume exclude each other"),
        (Some(p), false) => Start::Fresh {
            init: Some(Box::new(PolicyFile::load(p)?.model)),
        },
        (None, true) => Start::Resume {
            max_steps: args.max_steps,
        },
        (None, false) => Start::Fresh { init: None },
    };
    let name = args
        .world
        .file_stem()
        .map_or("world".into(), |s| s.to_string_lossy().into_owned());
    let bars = MultiProgress::new();
    let s = run_one(&args.world, &name, cfg, &args.out, start, &bars)?;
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
    if args.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let bars = MultiProgress::new();
    let jobs: Vec<(&str, u64)> = WORLDS
        .iter()
        .flat_map(|w| (0..args.seeds).map(move |s| (*w, s)))
        .collect();
    let start = Instant::now();
    let results: Vec<Result<RunSummary>> = jobs
        .par_iter()
        .map(|&(world, seed)| {
            let cfg_path = repo_root().join("configs").join(format!("{world}.toml"));
            let mut cfg = TrainConfig::load(&cfg_path)?;
            cfg.seed = seed;
            if let Some(m) = args.max_steps {
                cfg.max_steps = m;
            }
            let out = if args.seeds == 1 {
                args.out.join(world)
            } else {
                args.out.join(world).join(format!("seed{seed}"))
            };
            run_one(
                &world_file(world),
                world,
                cfg,
                &out,
                Start::Fresh { init: None },
                &bars,
            )
        })
        .collect();
    let mut summaries = Vec::new();
    for r in results {
        summaries.push(r?);
    }
    write_table1(&args.out, &summaries, start.elapsed().as_secs_f64())?;
    println!(
        "{}",
        std::fs::read_to_string(args.out.join("train-all.md"))?
    );
    Ok(())
}

fn write_table1(out: &Path, runs: &[RunSummary], total_s: f64) -> Result<()> {
    let mut csv = String::from("world,seed,steps,model_order,loss,test_reward,wall_s\n");
    let mut md = String::from("# Table I: training to a perfect 1,000-step test\n\n");
    md.push_str("| world | seed | steps | model order | loss | test reward | wall time | paper: steps | model order | loss | test reward |\n");
    md.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in runs {
        let _ = writeln!(
            csv,
            "{},{},{},{},{:.4},{},{:.2}",
            r.world, r.seed, r.steps, r.model_order, r.loss, r.test_reward, r.wall_s
        );
        let (ps, po, pl) = paper_table1(&r.world);
        let _ = writeln!(
            md,
            "| {} | {} | {}K{} | {} | {:.2} | {:.0} | {:.1} s | {}K | {} | {:.2} | 1000 |",
            r.world,
            r.seed,
            r.steps / 1000,
            if r.finish == Finish::StepCap {
                " (cap)"
            } else {
                ""
            },
            r.model_order,
            r.loss,
            r.test_reward,
            r.wall_s,
            ps / 1000,
            po,
            pl
        );
    }
    let _ = writeln!(
        md,
        "\nAll runs together: {total_s:.1} s of wall time on {} threads.",
        rayon::current_num_threads()
    );
    sim2d::write_atomic(out.join("train-all.csv"), csv.as_bytes())?;
    sim2d::write_atomic(out.join("train-all.md"), md.as_bytes())?;
    Ok(())
}

pub fn eval(args: EvalArgs) -> Result<()> {
    let policy = PolicyFile::load(&args.policy)?;
    // The policy's own simulator settings, when it was trained here.
    let sim: knaf::SimSettings = toml::from_str::<TrainConfig>(&policy.provenance.config)
        .map(|c| c.sim)
        .unwrap_or_default();
    let mut env = make_env(&args.world, &sim, args.seed)?;
    let r = knaf::evaluate(&policy.model, &mut env, args.steps, args.seed)?;
    if args.json {
        println!(
            "{}",
            serde_json::json!({ "reward": r.reward, "crashes": r.crashes, "steps": r.steps })
        );
    } else {
        println!(
            "reward {:.0}, crashes {}, over {} steps",
            r.reward, r.crashes, r.steps
        );
    }
    Ok(())
}
