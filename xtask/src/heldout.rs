//! `cargo xtask heldout` and `cargo xtask generalist`: controllers tested in worlds none of
//! them trained in, and the composite of specialists that is meant to drive them.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::MultiProgress;
use knaf::{Controller, Knaf, Observer, PolicyFile, TrainConfig};
use lab::generalist::{self, GeneralistLayout, Plan};
use lab::heldout::{CONDITIONS, Entry, Outcome, SuiteWorld};
use lab::{Protocol, suite};

use crate::repo_root;
use crate::train::worlds_dir;

/// Start poses per world besides the spawn.
const RANDOM_STARTS: usize = 4;

/// Which worlds the benchmark runs on.
#[derive(Debug, Clone, Args)]
pub struct SuiteArgs {
    /// The held-out suite's manifest (its world files lie beside it).
    #[arg(long, default_value = "worlds/heldout/manifest.toml")]
    pub suite: PathBuf,
    /// Leave out the paper's four worlds (the control).
    #[arg(long)]
    pub no_control: bool,
}

impl SuiteArgs {
    fn worlds(&self) -> Result<Vec<SuiteWorld>> {
        let manifest = lab::suite::Manifest::load(&self.suite)?;
        let mut worlds = suite::load(&self.suite, RANDOM_STARTS)?;
        if !self.no_control {
            worlds.extend(suite::paper_worlds(
                &worlds_dir(),
                RANDOM_STARTS,
                manifest.start_seed,
            )?);
        }
        Ok(worlds)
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
}

/// Tests `entries` on `worlds` under every condition, then writes the tables and the clean
/// worst case of every controller as a picture.
fn bench(
    worlds: &[SuiteWorld],
    entries: &[Entry<'_>],
    md_csv: (PathBuf, PathBuf),
    pictures: &Path,
) -> Result<Outcome> {
    let out = lab::heldout::run(worlds, entries, &CONDITIONS, Protocol::default())?;
    write_bench(worlds, entries, &out, md_csv, pictures)?;
    Ok(out)
}

/// Writes the tables of `out` (the outcome of `entries` on `worlds`) and the clean worst case
/// of every controller as a picture.
fn write_bench(
    worlds: &[SuiteWorld],
    entries: &[Entry<'_>],
    out: &Outcome,
    md_csv: (PathBuf, PathBuf),
    pictures: &Path,
) -> Result<()> {
    let protocol = out.protocol;
    let (md, csv) = lab::report::heldout(out);
    std::fs::create_dir_all(pictures)
        .with_context(|| format!("creating {}", pictures.display()))?;
    // The worst cases of controllers an earlier run into this directory tested, and this one
    // does not, would be mistaken for this run's.
    let picture = |name: &str| format!("worst-{}.svg", name.replace(['/', '\\'], "-"));
    let ours: Vec<String> = entries.iter().map(|e| picture(e.name)).collect();
    for old in
        std::fs::read_dir(pictures).with_context(|| format!("reading {}", pictures.display()))?
    {
        let old = old?.file_name().to_string_lossy().into_owned();
        if old.starts_with("worst-") && old.ends_with(".svg") && !ours.contains(&old) {
            let path = pictures.join(&old);
            std::fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
        }
    }
    sim2d::write_atomic(&md_csv.1, csv.as_bytes())?;
    sim2d::write_atomic(&md_csv.0, md.as_bytes())?;
    for (c, e) in entries.iter().enumerate() {
        let Some(s) = out.summary(c, 0, |w| w.family != "paper") else {
            continue;
        };
        let w = &worlds[s.worst.world];
        let start = w.starts[s.worst.start];
        let (r, _) = lab::heldout::test_shielded_from(
            e.controller,
            &w.path,
            start,
            e.sim,
            &CONDITIONS[0],
            protocol,
            e.shield,
        )?;
        let title = format!(
            "{}: worst held-out case, {} from start {}: reward {:.0}, {} crashes",
            e.name, w.name, s.worst.start, r.reward, r.crashes
        );
        let world = lab::heldout::world_from(&w.path, start)?;
        let poses: Vec<sim2d::Pose> = r
            .trajectory
            .iter()
            .map(|&(x, y)| sim2d::Pose { x, y, yaw: 0.0 })
            .collect();
        sim2d::Picture::new(&world)
            .title(&title)
            .trajectory(&poses)
            .crashes(&r.crash_indices)
            .breaks(&r.breaks)
            .write(pictures.join(picture(e.name)))?;
    }
    println!("{md}");
    Ok(())
}

/// Run-time controllers over `models`, by name.
/// The benchmark's entries: the named controllers with their simulator settings, then the
/// run-time controllers of [`runtimes`], which run with `runtime_sim`.
fn entries<'a>(
    named: impl Iterator<
        Item = (
            &'a String,
            &'a (dyn Controller + Sync),
            &'a knaf::SimSettings,
        ),
    >,
    runtime: &'a [(String, Box<dyn Controller + Send + Sync + 'a>)],
    runtime_sim: &'a knaf::SimSettings,
) -> Vec<Entry<'a>> {
    let named = named.map(|(name, controller, sim)| Entry {
        name,
        controller,
        sim,
        shield: None,
    });
    let runtime = runtime.iter().map(|(name, c)| Entry {
        name,
        controller: c.as_ref(),
        sim: runtime_sim,
        shield: None,
    });
    named.chain(runtime).collect()
}

fn runtimes<'a>(
    names: &[String],
    models: &[&'a Knaf],
) -> Result<Vec<(String, Box<dyn Controller + Send + Sync + 'a>)>> {
    names
        .iter()
        .map(|n| {
            let combine = match n.as_str() {
                "switching" => lab::Combine::Switching(compose::Resolution::Nearest),
                _ => lab::Combine::Mixture(compose::Shares::default()),
            };
            let c = combine.runtime(models)?.expect("a run-time controller");
            Ok((n.clone(), c))
        })
        .collect()
}

pub fn heldout(args: HeldoutArgs) -> Result<()> {
    if !args.names.is_empty() && args.names.len() != args.policies.len() {
        bail!(
            "--names gives {} names for {} policies",
            args.names.len(),
            args.policies.len()
        );
    }
    let files: Vec<PolicyFile> = args
        .policies
        .iter()
        .map(|p| PolicyFile::load(p))
        .collect::<knaf::Result<_>>()?;
    let names: Vec<String> = if args.names.is_empty() {
        args.policies
            .iter()
            .map(|p| {
                p.file_stem()
                    .map_or("policy".into(), |s| s.to_string_lossy().into_owned())
            })
            .collect()
    } else {
        args.names.clone()
    };
    let models: Vec<&Knaf> = files.iter().map(|f| &f.model).collect();
    let sims: Vec<knaf::SimSettings> = files.iter().map(|f| f.sim_settings().clone()).collect();
    let extra = runtimes(&args.runtime, &models)?;
    let mut entries = entries(
        names
            .iter()
            .zip(&models)
            .zip(&sims)
            .map(|((name, m), sim)| (name, *m as &(dyn Controller + Sync), sim)),
        &extra,
        &sims[0],
    );
    let shield = lab::heldout::default_shield(&sims[0])?;
    let straight = lab::heldout::Constant {
        state_dim: models[0].state_dim(),
        action: vec![0.0; models[0].action_dim()],
    };
    let shielded_names: Vec<String> = entries
        .iter()
        .map(|e| format!("{}+shield", e.name))
        .chain(["straight+shield".to_string()])
        .collect();
    if args.shield {
        let shielded: Vec<Entry<'_>> = entries
            .iter()
            .map(|e| (e.controller, e.sim))
            .chain([(&straight as &(dyn Controller + Sync), &sims[0])])
            .zip(&shielded_names)
            .map(|((controller, sim), name)| Entry {
                name,
                controller,
                sim,
                shield: Some(&shield),
            })
            .collect();
        entries.extend(shielded);
    }
    bench(
        &args.suite.worlds()?,
        &entries,
        (args.out.join("heldout.md"), args.out.join("heldout.csv")),
        &args.out.join("pictures"),
    )?;
    Ok(())
}

pub fn generalist(args: GeneralistArgs) -> Result<()> {
    let layout = GeneralistLayout::new(&args.out);
    let config_path = args
        .config
        .clone()
        .unwrap_or_else(|| repo_root().join("configs/generalist.toml"));
    let config = TrainConfig::load(&config_path)?;
    let manifest = lab::suite::Manifest::load(&args.train)?;
    let dir = args.train.parent().unwrap_or(Path::new("."));
    let plan = Plan {
        worlds: manifest
            .world
            .iter()
            .map(|e| (e.name.clone(), dir.join(format!("{}.toml", e.name))))
            .collect(),
        config,
        compose: compose::ComposeOptions::default(),
        select_starts: args.select_starts,
    };
    // The specialists and the paper's four, side by side; each specialist keeps its best
    // checkpoint by tests in its own training world.
    let mut jobs = generalist::specialist_jobs(&plan, &layout);
    let k = jobs.len();
    let mut selections = HashMap::new();
    for (job, (_, world)) in jobs.iter().zip(&plan.worlds) {
        if let Some(s) = plan.specialist_selection(world)? {
            selections.insert(job.dir.dir().to_path_buf(), s);
        }
    }
    jobs.extend(lab::paper_jobs(
        &worlds_dir(),
        |_| Ok(TrainConfig::default()),
        &layout.paper(),
    )?);
    // The baseline trains on its own thread beside them, on the specialists' total step cap,
    // while the others are trained, composed and tested; it is tested last.
    let budget = plan.config.max_steps.saturating_mul(k as u64);
    let bars = MultiProgress::new();
    let worlds = args.suite.worlds()?;
    // Set when the rest fails, so that the baseline stops instead of training on.
    let cancel = AtomicBool::new(false);
    std::thread::scope(|scope| -> Result<()> {
        let dr = (!args.no_baseline).then(|| {
            scope.spawn(|| {
                let mut obs = Cancellable {
                    inner: crate::train::bar(&bars, "randomized", budget),
                    cancel: &cancel,
                };
                generalist::train_randomized(&plan, budget, &layout, &mut obs)
            })
        });
        let rest = || -> Result<()> {
            let outs = crate::train::run_jobs_selecting(&bars, jobs, &selections)?;
            let mut specialists = Vec::new();
            for (o, selected) in &outs[..k] {
                let from = match selected {
                    Some(s) => {
                        println!(
                            "{}: best checkpoint at step {} ({} of {} selection tests driven, mean {:.0}, order {})",
                            o.job.name,
                            s.step,
                            s.score.driven,
                            s.score.tests,
                            s.score.mean,
                            s.model.model_order()
                        );
                        o.job.dir.best()
                    }
                    None => o.job.dir.policy(),
                };
                let p = PolicyFile::load(&from)?;
                let path = layout.specialist(&o.job.name);
                std::fs::create_dir_all(path.parent().expect("in a directory"))?;
                p.save(&path)?;
                specialists.push(p);
            }
            let paper_files: Vec<PolicyFile> = outs[k..]
                .iter()
                .map(|(o, _)| PolicyFile::load(&o.job.dir.policy()))
                .collect::<knaf::Result<_>>()?;
            let (composite, secs) = generalist::compose_specialists(&plan, &specialists, &layout)?;
            println!(
                "composed {k} specialists ({} atoms) into {} atoms in {secs:.2} s",
                specialists
                    .iter()
                    .map(|p| p.model.model_order())
                    .sum::<usize>(),
                composite.model_order()
            );
            let paper_models: Vec<&Knaf> = paper_files.iter().map(|p| &p.model).collect();
            let paper_composite =
                compose::compose(&paper_models, &compose::ComposeOptions::default())?;
            let spec_models: Vec<&Knaf> = specialists.iter().map(|p| &p.model).collect();
            let extra = runtimes(&["switching".into(), "mixture".into()], &spec_models)?;
            let mut names = vec!["composite".to_string(), "paper-1/2/3/4".into()];
            names.extend(paper::names());
            names.extend(plan.worlds.iter().map(|(n, _)| format!("specialist-{n}")));
            let spec_sim = specialists[0].sim_settings().clone();
            let paper_sim = paper_files[0].sim_settings().clone();
            let mut controllers: Vec<(&(dyn Controller + Sync), &knaf::SimSettings)> =
                vec![(&composite, &spec_sim), (&paper_composite, &paper_sim)];
            controllers.extend(
                paper_models
                    .iter()
                    .map(|m| (*m as &(dyn Controller + Sync), &paper_sim)),
            );
            controllers.extend(
                spec_models
                    .iter()
                    .map(|m| (*m as &(dyn Controller + Sync), &spec_sim)),
            );
            let mut entries = entries(
                names
                    .iter()
                    .zip(controllers)
                    .map(|(name, (controller, sim))| (name, controller, sim)),
                &extra,
                &spec_sim,
            );
            // The composite behind a scan shield. (The shield alone and the baseline behind
            // it: `cargo xtask heldout --shield`, which takes as long again.)
            let shield = lab::heldout::default_shield(&spec_sim)?;
            entries.insert(
                1,
                Entry {
                    name: "composite+shield",
                    controller: &composite,
                    sim: &spec_sim,
                    shield: Some(&shield),
                },
            );
            let protocol = Protocol::default();
            let mut outcome = lab::heldout::run(&worlds, &entries, &CONDITIONS, protocol)?;
            let randomized = match dr {
                None => None,
                Some(handle) => {
                    let (dr, selected) = handle
                        .join()
                        .expect("the baseline's training does not panic")?;
                    println!(
                        "domain randomisation: {} steps, model order {}",
                        dr.steps, dr.model_order
                    );
                    if let Some(s) = selected {
                        println!(
                            "domain randomisation: best checkpoint at step {} ({} of {} selection tests driven, mean {:.0}, order {})",
                            s.step,
                            s.score.driven,
                            s.score.tests,
                            s.score.mean,
                            s.model.model_order()
                        );
                    }
                    Some(PolicyFile::load(&layout.randomized())?)
                }
            };
            if let Some(r) = &randomized {
                let entry = Entry {
                    name: "randomized",
                    controller: &r.model,
                    sim: &spec_sim,
                    shield: None,
                };
                outcome.insert(
                    1,
                    lab::heldout::run(&worlds, &[entry], &CONDITIONS, protocol)?,
                )?;
                entries.insert(1, entry);
            }
            write_bench(
                &worlds,
                &entries,
                &outcome,
                layout.heldout(),
                &layout.pictures(),
            )
        };
        // The baseline is the longest job: while it trains on its thread, everything else
        // shares the other cores, so that it keeps one to itself (results do not depend on the
        // thread count).
        let others =
            std::thread::available_parallelism().map_or(1, |n| n.get().saturating_sub(1).max(1));
        let result = if args.no_baseline {
            rest()
        } else {
            rayon::ThreadPoolBuilder::new()
                .num_threads(others)
                .build()
                .context("starting the worker threads")?
                .install(rest)
        };
        if result.is_err() {
            cancel.store(true, Ordering::Relaxed);
        }
        result
    })
}

/// Forwards to `inner` and stops the run once `cancel` is set.
struct Cancellable<'a, O> {
    inner: O,
    cancel: &'a AtomicBool,
}

impl<O: Observer> Observer for Cancellable<'_, O> {
    fn progress(&mut self, p: &knaf::Progress) -> bool {
        self.inner.progress(p) && !self.cancel.load(Ordering::Relaxed)
    }
    fn episode(&mut self, e: &knaf::EpisodeRecord) {
        self.inner.episode(e);
    }
    fn test(&mut self, t: &knaf::TestRecord) {
        self.inner.test(t);
    }
    fn checkpoint(&mut self, c: &knaf::Checkpoint) -> knaf::Result<()> {
        self.inner.checkpoint(c)
    }
}

mod paper {
    /// The paper's four policies' names in the tables.
    pub fn names() -> Vec<String> {
        ["paper-1", "paper-2", "paper-3", "paper-4"]
            .map(String::from)
            .to_vec()
    }
}
