//! Specialists, composed: one policy trained in each of several generated worlds, merged into
//! one composite, beside the usual baseline of one policy trained on all of them (a world drawn
//! per episode).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use compose::ComposeOptions;
use knaf::{Controller, Knaf, Observer, PolicyFile, Provenance, TrainConfig, Trainer};

use crate::error::{Error, Result};
use crate::heldout::{Benchmark, Entry};
use crate::layout::{RunDir, RunLayout};
use crate::multiworld::MultiWorld;
use crate::ownership::RunLock;
use crate::paper;
use crate::policies::MethodName;
use crate::select::{Selected, Selecting, Selection};
use crate::train::{Reporter, RunSummary, Start, TrainJob};

/// Where a generalist experiment's files live, under one root (`runs/generalist/` by default):
/// the training runs (`runs/`, `paper/`) and the results (the policy files, `heldout.md`,
/// `heldout.csv`, `pictures/`), which [`run`] writes as one ([`crate::Staged`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GeneralistLayout {
    root: PathBuf,
    /// Where the results go: the root, or a staging directory of it.
    results: PathBuf,
}

impl GeneralistLayout {
    /// The layout under `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        let root = root.into();
        GeneralistLayout {
            results: root.clone(),
            root,
        }
    }
    /// The same layout with its results (not its training runs) written into `staged`'s
    /// staging directory, for [`crate::Staged::commit`] to put in place.
    ///
    /// # Errors
    /// As [`crate::Staged::path`].
    pub fn staged(&self, staged: &crate::Staged) -> Result<Self> {
        let results = staged.path(&self.root.join("composite.knaf"))?;
        Ok(GeneralistLayout {
            root: self.root.clone(),
            results: results.parent().map(Path::to_path_buf).unwrap_or_default(),
        })
    }
    /// The root directory.
    pub fn root(&self) -> &Path {
        &self.root
    }
    /// The training run of the specialist of world `name`.
    pub fn specialist_run(&self, name: &str) -> RunDir {
        RunDir::new(self.root.join("runs").join(name))
    }
    /// The specialist of world `name`'s policy file.
    pub fn specialist(&self, name: &str) -> PathBuf {
        self.results
            .join("specialists")
            .join(format!("{name}.knaf"))
    }
    /// The composite of all specialists.
    pub fn composite(&self) -> PathBuf {
        self.results.join("composite.knaf")
    }
    /// The domain-randomised baseline's training run.
    pub fn randomized_run(&self) -> RunDir {
        RunDir::new(self.root.join("runs").join("domain-randomized"))
    }
    /// The domain-randomised baseline's policy file.
    pub fn randomized(&self) -> PathBuf {
        self.results.join("domain-randomized.knaf")
    }
    /// The run of [`finetune`] (a policy fine-tuned on all the training worlds).
    pub fn finetune_run(&self) -> RunDir {
        RunDir::new(self.root.join("runs").join("finetuned"))
    }
    /// The policy file [`finetune`] writes.
    pub fn finetuned(&self) -> PathBuf {
        self.results.join("finetuned.knaf")
    }
    /// The paper's four policies, trained as `train-all` does.
    pub fn paper(&self) -> RunLayout {
        RunLayout::new(self.root.join("paper"), 1)
    }
    /// The held-out tables (Markdown, CSV).
    pub fn heldout(&self) -> (PathBuf, PathBuf) {
        (
            self.results.join("heldout.md"),
            self.results.join("heldout.csv"),
        )
    }
    /// Pictures of the worst held-out cases.
    pub fn pictures(&self) -> PathBuf {
        self.results.join("pictures")
    }
}

/// The training worlds of the specialists, by name, and how to train and compose them.
#[derive(Debug, Clone)]
pub struct Plan {
    /// One specialist per world: (name, world file).
    pub worlds: Vec<(String, PathBuf)>,
    /// The specialists' hyper-parameters (also the domain-randomised baseline's).
    pub config: TrainConfig,
    /// How the specialists are merged.
    pub compose: ComposeOptions,
    /// Random start poses per world (beside its spawn) of the tests that select each run's
    /// best checkpoint ([`crate::select`]); 0 keeps what each run learned last.
    pub select_starts: usize,
}

/// Seed of the selection tests' start poses (drawn from each training world's viability
/// kernel; never a held-out world's).
pub const SELECTION_SEED: u64 = 0x5e1e_c7ed;

impl Plan {
    /// The selection of the specialist of world `world`: tests from its spawn and
    /// [`Plan::select_starts`] random poses of that world, or `None` if the plan does not select.
    pub fn specialist_selection(&self, world: &Path) -> Result<Option<Selection>> {
        self.selection(std::slice::from_ref(&world.to_path_buf()))
    }

    /// The selection of the domain-randomised baseline: the same tests in every world.
    pub fn randomized_selection(&self) -> Result<Option<Selection>> {
        let worlds: Vec<PathBuf> = self.worlds.iter().map(|(_, w)| w.clone()).collect();
        self.selection(&worlds)
    }

    fn selection(&self, worlds: &[PathBuf]) -> Result<Option<Selection>> {
        if self.select_starts == 0 {
            return Ok(None);
        }
        Ok(Some(Selection::new(
            worlds,
            self.select_starts,
            SELECTION_SEED,
            &self.config.sim,
        )?))
    }
}

/// The specialists' training jobs.
pub fn specialist_jobs(plan: &Plan, layout: &GeneralistLayout) -> Vec<TrainJob> {
    plan.worlds
        .iter()
        .map(|(name, world)| TrainJob {
            world: world.clone(),
            name: name.clone(),
            config: plan.config.clone(),
            dir: layout.specialist_run(name),
            start: Start::Fresh,
        })
        .collect()
}

/// Merges the specialists (in plan order) into the composite, writes it and returns it with
/// the time composing took, in seconds.
pub fn compose_specialists(
    plan: &Plan,
    specialists: &[PolicyFile],
    layout: &GeneralistLayout,
) -> Result<(Knaf, f64)> {
    let models: Vec<&Knaf> = specialists.iter().map(|p| &p.model).collect();
    let start = Instant::now();
    let composite = compose::compose(&models, &plan.compose)?;
    let secs = start.elapsed().as_secs_f64();
    let names: Vec<&str> = plan.worlds.iter().map(|(n, _)| n.as_str()).collect();
    let label = format!("of the specialists {}", names.join(" + "));
    PolicyFile {
        model: composite.clone(),
        provenance: crate::policies::composite_provenance(&label, specialists, &plan.compose)?,
    }
    .save(&layout.composite())?;
    Ok((composite, secs))
}

/// Trains one policy on all the plan's worlds for `steps` steps (a world drawn per episode,
/// never stopping early: the same budget as the specialists together), writes it and returns
/// its summary and, if the plan selects, the selected checkpoint (scored by the same tests as
/// the specialists, in every world, at checkpoints as many times further apart as there are
/// worlds, so that selection costs it what it costs the specialists per training step). The
/// policy file is the selected checkpoint's, or the last model's.
pub fn train_randomized(
    plan: &Plan,
    steps: u64,
    layout: &GeneralistLayout,
    observer: &mut dyn Observer,
) -> Result<(RunSummary, Option<Selected>)> {
    let names: Vec<&str> = plan.worlds.iter().map(|(n, _)| n.as_str()).collect();
    let source = format!("domain randomisation over {}", names.join(" + "));
    let out = AllWorlds {
        run: layout.randomized_run(),
        policy: layout.randomized(),
        name: "domain-randomized",
        source,
    };
    train_on_all_worlds(plan, steps, None, &out, observer)
}

/// Fine-tunes `init` (a composite of the specialists, say) on all the plan's worlds for
/// `steps` steps: [`train_randomized`] with the trainer starting from `init`'s model instead of
/// zero, as `cargo xtask train --init` starts a run in one world. Everything else is the
/// baseline's: the plan's config (so shielded training when it has `[shielded_training]`), a
/// world drawn per episode from the config's seed, no early stop, and checkpoint selection by
/// the plan's tests in every training world every `checkpoint_interval` x (number of worlds)
/// steps. `init` itself is not a candidate of the selection (the baseline has no step-0
/// model either): with a selection, the file is the best checkpoint's, else the last model's.
///
/// Writes the run into [`GeneralistLayout::finetune_run`] and the policy to
/// [`GeneralistLayout::finetuned`]; its provenance's source names the fine-tuning, `init_label`
/// (the init's file, say) and the init's own provenance source, and its steps are the
/// fine-tuning's (the selected checkpoint's step). The result is a pure function of the plan,
/// `init` and `steps`.
///
/// # Errors
/// [`Error::Invalid`] if `init` runs with simulator settings (sensor profile, say) other than
/// the plan config's, or has a pi weight beyond the trainer's divergence bound
/// ([`knaf::PI_WEIGHT_BOUND`] action ranges: the default composite of specialists, an exact
/// interpolant, can; one composed with a ridge of 1e-4 has weights a hundred times smaller);
/// [`Error::Knaf`] if it does not fit the worlds' observation and action
/// dimensions; the run's training, selection or file errors.
pub fn finetune(
    plan: &Plan,
    init: &PolicyFile,
    init_label: &str,
    steps: u64,
    layout: &GeneralistLayout,
    observer: &mut dyn Observer,
) -> Result<(RunSummary, Option<Selected>)> {
    if init.sim_settings() != &plan.config.sim {
        return Err(Error::Invalid {
            what: "init",
            message: format!(
                "{init_label} runs with simulator settings {:?}, the plan's config trains with {:?}",
                init.sim_settings(),
                plan.config.sim
            ),
        });
    }
    if let Some((action, value, bound)) = pi_weight_beyond_bound(&init.model) {
        return Err(Error::Invalid {
            what: "init",
            message: format!(
                "{init_label}: a weight of pi (action {action}) is {value:.3e}, beyond the \
                 trainer's divergence bound {bound:.3e} (knaf::PI_WEIGHT_BOUND times the action \
                 range), so training would stop at its first step; a composite interpolating \
                 near atoms of different specialists exactly has such weights: compose with a \
                 larger ridge (ComposeOptions::ridge, `--ridge 1e-4`)"
            ),
        });
    }
    let names: Vec<&str> = plan.worlds.iter().map(|(n, _)| n.as_str()).collect();
    let source = format!(
        "fine-tuning of {init_label} ({}) by domain randomisation over {}",
        init.provenance.source,
        names.join(" + ")
    );
    let out = AllWorlds {
        run: layout.finetune_run(),
        policy: layout.finetuned(),
        name: "finetuned",
        source,
    };
    train_on_all_worlds(plan, steps, Some(init.model.clone()), &out, observer)
}

/// The first weight of `model`'s pi beyond the trainer's divergence bound
/// ([`knaf::PI_WEIGHT_BOUND`] widths of its action range), as (action, weight, bound).
fn pi_weight_beyond_bound(model: &Knaf) -> Option<(usize, f64, f64)> {
    let f = model.expansion().expansion();
    let (low, high) = model.action_bounds();
    f.weights().chunks_exact(f.outputs()).find_map(|w| {
        low.iter().zip(high).enumerate().find_map(|(i, (l, h))| {
            let bound = knaf::PI_WEIGHT_BOUND * (h - l);
            (w[1 + i].abs() > bound).then_some((i, w[1 + i], bound))
        })
    })
}

/// Where a run on all of a plan's worlds goes, and how it is named.
struct AllWorlds {
    /// The run's directory (its lock and best checkpoint).
    run: RunDir,
    /// The policy file written at the end.
    policy: PathBuf,
    /// The run's name in its summary.
    name: &'static str,
    /// The policy's provenance source.
    source: String,
}

/// One policy trained on all the plan's worlds from `init` (or zero): what
/// [`train_randomized`] and [`finetune`] share.
fn train_on_all_worlds(
    plan: &Plan,
    steps: u64,
    init: Option<Knaf>,
    out: &AllWorlds,
    observer: &mut dyn Observer,
) -> Result<(RunSummary, Option<Selected>)> {
    let worlds = plan.worlds.len().max(1) as u64;
    let config = TrainConfig {
        max_steps: steps,
        tests_to_pass: 0,
        checkpoint_interval: plan.config.checkpoint_interval.saturating_mul(worlds),
        ..plan.config.clone()
    };
    let envs = plan
        .worlds
        .iter()
        .map(|(_, w)| paper::train_env(w, &config))
        .collect::<Result<Vec<_>>>()?;
    let env = MultiWorld::new(envs, config.seed)?;
    let run = &out.run;
    // The run's directory is this process's for the run's life.
    let _lock = RunLock::acquire(run)?;
    let selection = plan.randomized_selection()?;
    let _ = std::fs::remove_file(run.best());
    let mut selecting = Selecting::new(observer, selection.as_ref(), &run.best(), &out.source);
    let mut t = Trainer::new(config.clone(), env, init)?;
    let start = Instant::now();
    let finish = t.run(&mut selecting)?;
    let wall_s = start.elapsed().as_secs_f64();
    let test = t.test_now()?;
    let summary = RunSummary {
        world: out.name.into(),
        seed: config.seed,
        steps: t.step(),
        model_order: t.model().model_order(),
        loss: t.bellman_error(),
        test_reward: test.reward,
        wall_s,
        finish,
        interventions: t.state().interventions,
    };
    let (_, selected) = selecting.into_parts();
    match &selected {
        Some(_) => std::fs::copy(run.best(), &out.policy)
            .map(|_| ())
            .map_err(|e| crate::Error::Io {
                path: out.policy.clone(),
                source: e,
            })?,
        None => PolicyFile {
            model: t.into_model(),
            provenance: Provenance::trained(out.source.clone(), summary.steps, config),
        }
        .save(&out.policy)?,
    }
    Ok((summary, selected))
}

/// What [`run`] does.
#[derive(Debug, Clone)]
pub struct Options {
    /// The plan: the specialists' training worlds (never the held-out suite), config,
    /// composition and checkpoint selection.
    pub plan: Plan,
    /// The benchmark every controller is tested on.
    pub benchmark: Benchmark,
    /// The paper's worlds directory (its four policies are trained as `train-all` does).
    pub paper_worlds: PathBuf,
    /// Where everything goes.
    pub layout: GeneralistLayout,
    /// Also train and test the domain-randomised baseline (most of the experiment's time).
    pub baseline: bool,
    /// Steps of fine-tuning the composite on all the training worlds ([`finetune`], from the
    /// specialists composed with the ridge [`FINETUNE_RIDGE`]); tested as `finetuned` (alone
    /// and behind the shield). 0: none. The baseline's budget grows by as many steps, so that
    /// it trains as long as the specialists and the fine-tuning together.
    pub finetune_steps: u64,
}

/// The ridge of the composite [`run`] fine-tunes: the default composite (ridge 1e-9, an exact
/// interpolant) has pi weights beyond the trainer's divergence bound, one with 1e-4 a
/// hundredth of them ([`finetune`]).
pub const FINETUNE_RIDGE: f64 = 1e-4;

impl Plan {
    /// The plan of the training worlds of the manifest at `manifest` (files beside it) with
    /// `config`, the default composition, and `select_starts` random starts per selection.
    ///
    /// # Errors
    /// A manifest that does not load.
    pub fn from_manifest(
        manifest: &Path,
        config: TrainConfig,
        select_starts: usize,
    ) -> Result<Plan> {
        let m = crate::suite::Manifest::load(manifest)?;
        let dir = manifest.parent().unwrap_or(Path::new("."));
        Ok(Plan {
            worlds: m
                .world
                .iter()
                .map(|e| (e.name.clone(), dir.join(format!("{}.toml", e.name))))
                .collect(),
            config,
            compose: ComposeOptions::default(),
            select_starts,
        })
    }
}

/// The paper's four policies' names in the tables.
const PAPER_NAMES: [&str; 4] = ["paper-1", "paper-2", "paper-3", "paper-4"];

/// The generalist experiment: trains a specialist in each of the plan's worlds (each keeping
/// its best checkpoint by tests in its own world) and the paper's four policies side by side,
/// composes the specialists, and tests on the benchmark the composite (alone and behind the
/// default scan shield), the paper's composite and policies, the specialists, their run-time
/// switching and mixture, and the domain-randomised baseline, which trains on its own thread
/// on the specialists' total step budget meanwhile (it is tested last and reported second).
/// Writes the policies, `heldout.md`, `heldout.csv` and the worst cases' pictures where the
/// layout says; returns the Markdown. The results do not depend on the thread count.
///
/// # Errors
/// [`Error::RunLocked`] when another process holds the layout's directory; the first failure
/// of any run or test, and the baseline then stops.
pub fn run<R: Reporter>(options: &Options, reporter: &R) -> Result<String> {
    // The experiment's directory is this call's before any work: a second generalist into it
    // is refused now, naming the holder (not after training, on a specialist's directory).
    let lock = lock(&options.layout)?;
    run_locked(&lock, options, reporter)
}

/// Takes the lock of `layout`'s directory, for [`run_locked`]: a caller that prepares the
/// [`Options`] (plan and benchmark, which take a while) takes it first, so that a second
/// experiment into the directory is refused at once.
///
/// # Errors
/// [`Error::RunLocked`] naming the holder, or [`Error::Io`].
pub fn lock(layout: &GeneralistLayout) -> Result<RunLock> {
    RunLock::acquire(&crate::layout::RunDir::new(layout.root()))
}

/// [`run`] with the lock of the layout's directory already taken ([`lock`]).
///
/// # Errors
/// [`Error::Invalid`] when `lock` is not the layout's directory's; as [`run`].
pub fn run_locked<R: Reporter>(lock: &RunLock, options: &Options, reporter: &R) -> Result<String> {
    let (plan, layout) = (&options.plan, &options.layout);
    if lock.dir() != layout.root() {
        return Err(Error::Invalid {
            what: "generalist lock",
            message: format!(
                "the lock held is {}'s, not the output directory {}'s",
                lock.dir().display(),
                layout.root().display()
            ),
        });
    }
    // The results (policy files, tables, pictures) are staged and put in place together at
    // the end: an earlier run's stay as they were until this one has all of its own.
    let staged = crate::Staged::new(layout.root())?;
    let staged_layout = layout.staged(&staged)?;
    let layout = &staged_layout;
    let mut jobs = specialist_jobs(plan, layout);
    let k = jobs.len();
    let mut selections = HashMap::new();
    for (job, (_, world)) in jobs.iter().zip(&plan.worlds) {
        if let Some(s) = plan.specialist_selection(world)? {
            selections.insert(job.dir.dir().to_path_buf(), s);
        }
    }
    jobs.extend(crate::train::paper_jobs(
        &options.paper_worlds,
        |_| Ok(TrainConfig::default()),
        &layout.paper(),
    )?);
    let budget = plan
        .config
        .max_steps
        .saturating_mul(k as u64)
        .saturating_add(options.finetune_steps);
    // Set when the rest fails, so that the baseline stops instead of training on.
    let cancel = AtomicBool::new(false);
    let (md, stale) = std::thread::scope(|scope| -> Result<(String, Vec<PathBuf>)> {
        let baseline = options.baseline.then(|| {
            scope.spawn(|| {
                let mut obs = Cancellable {
                    inner: reporter.start("randomized", 0, budget),
                    cancel: &cancel,
                };
                train_randomized(plan, budget, layout, &mut obs)
            })
        });
        let rest = || -> Result<(String, Vec<PathBuf>)> {
            let outs = crate::train::train_jobs(jobs, &selections, reporter)?;
            let mut specialists = Vec::new();
            for (o, selected) in &outs[..k] {
                let from = match selected {
                    Some(s) => {
                        reporter.note(&format!(
                            "{}: best checkpoint at step {} ({} of {} selection tests driven, mean {:.0}, order {})",
                            o.job.name,
                            s.step,
                            s.score.driven,
                            s.score.tests,
                            s.score.mean,
                            s.model.model_order()
                        ));
                        o.job.dir.best()
                    }
                    None => o.job.dir.policy(),
                };
                let p = PolicyFile::load(&from)?;
                let path = layout.specialist(&o.job.name);
                crate::layout::create_parent(&path)?;
                p.save(&path)?;
                specialists.push(p);
            }
            let paper_files: Vec<PolicyFile> = outs[k..]
                .iter()
                .map(|(o, _)| PolicyFile::load(&o.job.dir.policy()))
                .collect::<knaf::Result<_>>()?;
            let (composite, secs) = compose_specialists(plan, &specialists, layout)?;
            reporter.note(&format!(
                "composed {k} specialists ({} atoms) into {} atoms in {secs:.2} s",
                specialists
                    .iter()
                    .map(|p| p.model.model_order())
                    .sum::<usize>(),
                composite.model_order()
            ));
            let finetuned = if options.finetune_steps > 0 {
                let smooth = ComposeOptions {
                    ridge: FINETUNE_RIDGE,
                    ..plan.compose
                };
                let models: Vec<&Knaf> = specialists.iter().map(|p| &p.model).collect();
                let label = "the composite of the specialists (ridge 1e-4)";
                let init = PolicyFile {
                    model: compose::compose(&models, &smooth)?,
                    provenance: crate::policies::composite_provenance(
                        label,
                        &specialists,
                        &smooth,
                    )?,
                };
                let mut obs = reporter.start("finetuned", 0, options.finetune_steps);
                let (summary, selected) =
                    finetune(plan, &init, label, options.finetune_steps, layout, &mut obs)?;
                reporter.note(&format!(
                    "fine-tuned the composite: {}",
                    summary.line(selected.as_ref())
                ));
                Some(PolicyFile::load(&layout.finetuned())?.model)
            } else {
                None
            };
            let paper_models: Vec<&Knaf> = paper_files.iter().map(|p| &p.model).collect();
            let paper_composite = compose::compose(&paper_models, &ComposeOptions::default())?;
            let spec_models: Vec<&Knaf> = specialists.iter().map(|p| &p.model).collect();
            let runtime = crate::heldout::runtime_controllers(
                &[MethodName::Switching, MethodName::Mixture],
                &spec_models,
            )?;
            let spec_names: Vec<String> = plan
                .worlds
                .iter()
                .map(|(n, _)| format!("specialist-{n}"))
                .collect();
            let spec_sim = crate::policies::set_sim(&specialists, &spec_names)?;
            let paper_labels = PAPER_NAMES.map(String::from);
            let paper_sim = crate::policies::set_sim(&paper_files, &paper_labels)?;
            let shield = crate::heldout::default_shield(spec_sim)?;
            let mut entries = vec![
                Entry {
                    name: "composite",
                    controller: &composite,
                    sim: spec_sim,
                    shield: None,
                },
                // The composite behind a scan shield. (The shield alone and the baseline
                // behind it: `cargo xtask heldout --shield`, which takes as long again.)
                Entry {
                    name: "composite+shield",
                    controller: &composite,
                    sim: spec_sim,
                    shield: Some(&shield),
                },
                Entry {
                    name: "paper-1/2/3/4",
                    controller: &paper_composite,
                    sim: paper_sim,
                    shield: None,
                },
            ];
            if let Some(f) = &finetuned {
                for (name, shield) in [("finetuned", None), ("finetuned+shield", Some(&shield))] {
                    entries.insert(
                        entries.len() - 1,
                        Entry {
                            name,
                            controller: f,
                            sim: spec_sim,
                            shield,
                        },
                    );
                }
            }
            let singles = [
                (&paper_labels[..], &paper_models, paper_sim),
                (&spec_names[..], &spec_models, spec_sim),
            ];
            for (names, models, sim) in singles {
                for (name, m) in names.iter().zip(models) {
                    entries.push(Entry {
                        name,
                        controller: *m as &(dyn Controller + Sync),
                        sim,
                        shield: None,
                    });
                }
            }
            for (name, c) in &runtime {
                entries.push(Entry {
                    name,
                    controller: c.as_ref(),
                    sim: spec_sim,
                    shield: None,
                });
            }
            let bench = &options.benchmark;
            let mut outcome = bench.run(&entries)?;
            if let Some(handle) = baseline {
                let (dr, selected) = handle.join().map_err(|_| Error::Invalid {
                    what: "baseline",
                    message: "the domain-randomised baseline's training panicked".into(),
                })??;
                let shield = if dr.interventions > 0 {
                    format!(
                        ", the shield replaced {:.1}% of its commands",
                        100.0 * dr.intervention_share()
                    )
                } else {
                    String::new()
                };
                reporter.note(&format!(
                    "domain randomisation: {} steps, model order {}{shield}",
                    dr.steps, dr.model_order
                ));
                if let Some(s) = selected {
                    reporter.note(&format!(
                        "domain randomisation: best checkpoint at step {} ({} of {} selection tests driven, mean {:.0}, order {})",
                        s.step,
                        s.score.driven,
                        s.score.tests,
                        s.score.mean,
                        s.model.model_order()
                    ));
                }
                let randomized = PolicyFile::load(&layout.randomized())?;
                let entry = Entry {
                    name: "randomized",
                    controller: &randomized.model,
                    sim: spec_sim,
                    shield: None,
                };
                outcome.insert(1, bench.run(&[entry])?)?;
            }
            outcome.stage(&staged)
        };
        // The baseline is the longest job: while it trains on its thread, everything else
        // shares the other cores, so that it keeps one to itself (results do not depend on the
        // thread count).
        let result = if options.baseline {
            let others = std::thread::available_parallelism()
                .map_or(1, |n| n.get().saturating_sub(1).max(1));
            rayon::ThreadPoolBuilder::new()
                .num_threads(others)
                .build()
                .map_err(|e| Error::Invalid {
                    what: "threads",
                    message: format!("starting the worker threads: {e}"),
                })?
                .install(rest)
        } else {
            rest()
        };
        if result.is_err() {
            cancel.store(true, Ordering::Relaxed);
        }
        result
    })?;
    staged.commit(&stale)?;
    Ok(md)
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
