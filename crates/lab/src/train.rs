//! Training runs: one ([`train`]) or many side by side ([`train_many`]), each writing its policy
//! and checkpoints into its [`RunDir`] and reporting to an observer.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use knaf::{
    Checkpoint, EpisodeRecord, Finish, Knaf, Observer, PolicyFile, Provenance, SettingChange,
    TestRecord, TestResult, TrainConfig, Trainer,
};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::layout::{RunDir, RunLayout};
use crate::ownership::{RunLock, RunRecord, config_differences, content_hash};
use crate::paper;
use crate::select::{Selected, Selecting, Selection};

/// How a run starts.
// One value per run: its size does not matter, and an unboxed `Resume` reads better.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Start {
    /// From zero.
    Fresh,
    /// From an existing policy (a composite included).
    Init(Box<Knaf>),
    /// From the run directory's latest healthy checkpoint (`checkpoint.knaf`, or
    /// `checkpoint.good.knaf` if the latest fails [`Checkpoint::health`]).
    Resume(Resume),
}

/// How a run is resumed. The world of the job and the settings asked for here are compared
/// with the run's record (`run.toml`); any difference (world content, a config key, the seed,
/// the sensor profile) is refused unless `allow_changes`, and then recorded in the run's
/// record and its policy's provenance.
#[derive(Debug, Clone, Default)]
pub struct Resume {
    /// The new step cap, to continue a run that reached its old one (not a change).
    pub max_steps: Option<u64>,
    /// The config asked for (`None`: the run's own).
    pub config: Option<TrainConfig>,
    /// The seed asked for (`None`: the config's).
    pub seed: Option<u64>,
    /// Continue with the settings asked for where they differ from the run's.
    pub allow_changes: bool,
}

/// One training run to do.
#[derive(Debug, Clone)]
pub struct TrainJob {
    /// The world file.
    pub world: PathBuf,
    /// A short name of the world, for progress and tables.
    pub name: String,
    /// The hyper-parameters (ignored on resume: the run's are used, or those of
    /// [`Resume::config`]).
    pub config: TrainConfig,
    /// Where the run's files go.
    pub dir: RunDir,
    /// How it starts.
    pub start: Start,
}

/// What a caller changes of a run's config, and how the run starts: the flags `cargo xtask
/// train` and Python's `train` share.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// The seed (overrides the config's).
    pub seed: Option<u64>,
    /// The step cap (overrides the config's; on resume, continues a run that reached its
    /// old cap).
    pub max_steps: Option<u64>,
    /// Continue the run in the directory from its latest healthy checkpoint.
    pub resume: bool,
    /// With `resume`: continue with the world, config and seed given where they differ from
    /// the run's (recorded in the policy's provenance).
    pub allow_changes: bool,
    /// Start from this model (a trained policy or a composite) instead of zero.
    pub init: Option<Box<Knaf>>,
}

impl TrainJob {
    /// The run of `world` into `dir` with `config` (`None`: [`TrainConfig::default`], which
    /// `train-all` uses; on resume, the run's own) as `overrides` change it; the job's name is
    /// the world file's stem.
    ///
    /// # Errors
    /// [`Error::Invalid`] if `overrides` asks for both `init` and `resume`, or `allow_changes`
    /// without `resume`.
    pub fn for_world(
        world: impl Into<PathBuf>,
        dir: RunDir,
        config: Option<TrainConfig>,
        overrides: Overrides,
    ) -> Result<TrainJob> {
        let world = world.into();
        let invalid = |message: &str| Error::Invalid {
            what: "overrides",
            message: message.into(),
        };
        let mut c = config.clone().unwrap_or_default();
        if let Some(s) = overrides.seed {
            c.seed = s;
        }
        if let Some(m) = overrides.max_steps {
            c.max_steps = m;
        }
        let start = match (overrides.init, overrides.resume) {
            (Some(_), true) => return Err(invalid("init and resume exclude each other")),
            (Some(m), false) => Start::Init(m),
            (None, true) => Start::Resume(Resume {
                max_steps: overrides.max_steps,
                config,
                seed: overrides.seed,
                allow_changes: overrides.allow_changes,
            }),
            (None, false) if overrides.allow_changes => {
                return Err(invalid("allow_changes needs resume"));
            }
            (None, false) => Start::Fresh,
        };
        let name = world
            .file_stem()
            .map_or("world".into(), |s| s.to_string_lossy().into_owned());
        Ok(TrainJob {
            world,
            name,
            config: c,
            dir,
            start,
        })
    }
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// The world's name.
    pub world: String,
    /// The run's seed.
    pub seed: u64,
    /// Training steps.
    pub steps: u64,
    /// Model order of [V, pi, L].
    pub model_order: usize,
    /// The windowed Bellman error at the end.
    pub loss: f64,
    /// Reward of the final deterministic test.
    pub test_reward: f64,
    /// Wall time of this process's training, in seconds.
    pub wall_s: f64,
    /// Why it stopped.
    pub finish: Finish,
    /// Training commands the shield replaced (`[shielded_training]`; 0 without it), over the
    /// whole run (a resumed run's earlier stretches included).
    pub interventions: u64,
}

impl RunSummary {
    /// The share of the training commands the shield replaced, in [0, 1] (0 without a step).
    pub fn intervention_share(&self) -> f64 {
        self.interventions as f64 / self.steps.max(1) as f64
    }

    /// The run in one line, as a progress bar ends: why it stopped, steps, model order, last
    /// test, wall time, the shield's share (when it was in the loop) and the selected
    /// checkpoint (when there is one).
    pub fn line(&self, selected: Option<&Selected>) -> String {
        let shield = (self.interventions > 0)
            .then(|| format!(", shield {:.1}%", 100.0 * self.intervention_share()));
        let best = selected.map_or(String::new(), |b| {
            format!(
                ", best at {} ({} of {} driven)",
                b.step, b.score.driven, b.score.tests
            )
        });
        format!(
            "{:?} at {} steps, order {}, test {:.0}, {:.1} s{}{best}",
            self.finish,
            self.steps,
            self.model_order,
            self.test_reward,
            self.wall_s,
            shield.unwrap_or_default()
        )
    }
}

/// A finished run: its summary and everything a report draws.
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// The run, in one line of Table I.
    pub summary: RunSummary,
    /// The job that was run.
    pub job: TrainJob,
    /// The config it ran with.
    pub config: TrainConfig,
    /// Every finished episode.
    pub episodes: Vec<EpisodeRecord>,
    /// Every periodic test.
    pub tests: Vec<TestRecord>,
    /// The final deterministic test.
    pub final_test: TestResult,
    /// The run directory's lock, held while this value (or a clone) lives, so that the caller
    /// writes the run's other files (metrics, pictures) as its owner.
    pub lock: Arc<RunLock>,
}

/// A run ready to train: its directory locked, its record written, its trainer built.
#[derive(Debug)]
pub struct Prepared {
    job: TrainJob,
    trainer: Trainer<sim2d::Env>,
    lock: RunLock,
    record: RunRecord,
    good: Option<(PathBuf, u64)>,
}

/// Moves the files of the finished run in `dir` (one with a policy) into `dir/previous/`,
/// replacing what was there; removes an unfinished run's files (a killed run's), leaving
/// `previous/` as it is. So the last finished run's files survive until a new run has its own
/// policy ([`run`] removes `previous/` then).
fn set_aside(dir: &RunDir) -> Result<()> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| Error::Io { path, source }
    };
    let previous = dir.previous();
    let finished = dir.policy().exists();
    if finished {
        match std::fs::remove_dir_all(previous.dir()) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(io(previous.dir())(e));
            }
            _ => {}
        }
        std::fs::create_dir_all(previous.dir()).map_err(io(previous.dir()))?;
    }
    for (f, to) in dir.files().into_iter().zip(previous.files()) {
        let moved = if finished {
            std::fs::rename(&f, &to)
        } else {
            std::fs::remove_file(&f)
        };
        match moved {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&f)(e)),
            _ => {}
        }
    }
    Ok(())
}

impl Prepared {
    /// The job.
    pub fn job(&self) -> &TrainJob {
        &self.job
    }
    /// The trainer.
    pub fn trainer(&self) -> &Trainer<sim2d::Env> {
        &self.trainer
    }
    /// The run's record.
    pub fn record(&self) -> &RunRecord {
        &self.record
    }
    /// The directory's lock (with the stale temporary files it removed).
    pub fn lock(&self) -> &RunLock {
        &self.lock
    }
}

/// Forwards to the caller's observer and writes each checkpoint into the run directory, and
/// each that passes [`Checkpoint::health`] as the good checkpoint too.
struct Checkpointing<'a> {
    inner: &'a mut dyn Observer,
    dir: &'a RunDir,
    good: Option<(PathBuf, u64)>,
}

/// The [`Observer`] methods of a wrapper that only forwards them to its field `inner`.
macro_rules! forward_to_inner {
    () => {
        fn progress(&mut self, p: &knaf::Progress) -> bool {
            self.inner.progress(p)
        }
        fn episode(&mut self, e: &knaf::EpisodeRecord) {
            self.inner.episode(e);
        }
        fn test(&mut self, t: &knaf::TestRecord) {
            self.inner.test(t);
        }
    };
}
pub(crate) use forward_to_inner;

impl Observer for Checkpointing<'_> {
    forward_to_inner!();
    fn checkpoint(&mut self, c: &Checkpoint) -> knaf::Result<()> {
        c.save(&self.dir.checkpoint())?;
        if c.health().is_ok() {
            let path = self.dir.good_checkpoint();
            c.save(&path)?;
            self.good = Some((path, c.state.step));
        }
        self.inner.checkpoint(c)
    }
}

/// Locks the job's directory and builds its trainer. A fresh run (or one from `--init`)
/// moves the files of the finished run in the directory, if any, to `previous/` (until it has
/// its own policy, see [`run`]), removes an unfinished run's, and writes its record; a resumed
/// run checks the record against the job (see [`Resume`]).
pub fn prepare(job: TrainJob) -> Result<Prepared> {
    let lock = RunLock::acquire(&job.dir)?;
    let (trainer, record, good) = match &job.start {
        Start::Resume(r) => resume(&job, r)?,
        Start::Fresh | Start::Init(_) => {
            let (init, start) = match &job.start {
                Start::Init(m) => (Some((**m).clone()), "init"),
                _ => (None, "fresh"),
            };
            let record = RunRecord::new(&job.world, &job.config, start)?;
            let env = paper::train_env(&job.world, &job.config)?;
            let t = Trainer::new(job.config.clone(), env, init)?;
            // Only a run that can start sets the earlier run's files aside.
            set_aside(&job.dir)?;
            record.save(&job.dir.record())?;
            (t, record, None)
        }
    };
    Ok(Prepared {
        job,
        trainer,
        lock,
        record,
        good,
    })
}

/// The trainer, record and good checkpoint of a resumed run.
#[allow(clippy::type_complexity)]
fn resume(
    job: &TrainJob,
    r: &Resume,
) -> Result<(Trainer<sim2d::Env>, RunRecord, Option<(PathBuf, u64)>)> {
    let dir = &job.dir;
    let mut record = RunRecord::load(&dir.record())?;
    let load = |path: &PathBuf| {
        Checkpoint::load(path).map_err(|e| Error::Missing {
            path: path.clone(),
            problem: format!("resuming needs the run's checkpoint: {e}"),
        })
    };
    let good_path = dir.good_checkpoint();
    let good = good_path.exists().then(|| load(&good_path)).transpose()?;
    let latest = load(&dir.checkpoint());
    let ck = match (latest, &good) {
        (Ok(ck), _) if ck.health().is_ok() => ck,
        (_, Some(g)) => g.clone(),
        (Ok(ck), None) => {
            let e = ck.health().unwrap_err();
            return Err(Error::BadRunRecord {
                path: dir.checkpoint(),
                message: format!("the checkpoint is not healthy ({e}) and there is no good one"),
            });
        }
        (Err(e), None) => return Err(e),
    };
    let good = good.map(|g| (good_path, g.state.step));
    // The run's settings are those of the checkpoint resumed (fresh runs clear the directory,
    // so every checkpoint in it is this run's); the world is the record's.
    let base = &ck.state.config;
    let mut wanted = r.config.clone().unwrap_or_else(|| base.clone());
    if let Some(seed) = r.seed {
        wanted.seed = seed;
    }
    wanted.max_steps = r.max_steps.unwrap_or(base.max_steps);
    let world_hash = content_hash(&job.world)?;
    let mut differences = Vec::new();
    if world_hash != record.world_hash {
        differences.push((
            "world".to_string(),
            format!("{} ({})", record.world.display(), record.world_hash),
            format!("{} ({world_hash})", job.world.display()),
        ));
    }
    differences.extend(config_differences(base, &wanted));
    let step = ck.state.step;
    // Changes made after this checkpoint (by a resumed run that stopped before its next
    // checkpoint) never reached it.
    record.changes.retain(|c| c.step < step);
    let ck = if differences.is_empty() {
        ck
    } else if r.allow_changes {
        record.changes.extend(
            differences
                .into_iter()
                .map(|(field, old, new)| SettingChange {
                    step,
                    field,
                    old,
                    new,
                }),
        );
        record.world = job.world.clone();
        record.world_hash = world_hash;
        record.seed = wanted.seed;
        record.profile = wanted.sim.profile.name().into();
        ck.with_config(wanted.clone())?
    } else {
        return Err(Error::ResumeMismatch {
            record: dir.record(),
            differences,
        });
    };
    let cfg = &ck.state.config;
    let env = paper::train_env(&job.world, cfg)?;
    let mut t = Trainer::resume(ck, env)?;
    t.set_max_steps(wanted.max_steps);
    record.config = t.config().clone();
    record.save(&dir.record())?;
    Ok((t, record, good))
}

/// Runs a prepared run to its end, writing checkpoints and then the policy file into the
/// job's directory, and runs the final deterministic test. Once the policy is written the
/// earlier run's files set aside in `previous/` are removed; a run that fails leaves them
/// there, and its error names them.
pub fn run(prepared: Prepared, observer: &mut dyn Observer) -> Result<RunOutput> {
    let Prepared {
        job,
        mut trainer,
        lock,
        record,
        good,
    } = prepared;
    let mut obs = Checkpointing {
        inner: observer,
        dir: &job.dir,
        good,
    };
    let start = Instant::now();
    let finish = trainer.run(&mut obs);
    let good = obs.good.take().filter(|(p, _)| p.exists());
    let previous = job.dir.previous();
    let finish = finish.map_err(|source| Error::Training {
        world: job.world.clone(),
        good_checkpoint: good,
        earlier: previous
            .policy()
            .exists()
            .then(|| previous.dir().to_path_buf()),
        source: Box::new(source),
    })?;
    let wall_s = start.elapsed().as_secs_f64();
    let config = trainer.config().clone();
    let final_test = trainer.test_now()?;
    let summary = RunSummary {
        world: job.name.clone(),
        seed: config.seed,
        steps: trainer.step(),
        model_order: trainer.model().model_order(),
        loss: trainer.bellman_error(),
        test_reward: final_test.reward,
        wall_s,
        finish,
        interventions: trainer.state().interventions,
    };
    let episodes = trainer.episodes().to_vec();
    let tests = trainer.tests().to_vec();
    let mut provenance = Provenance::trained(
        job.world.display().to_string(),
        trainer.step(),
        config.clone(),
    );
    provenance.changes = record.changes;
    PolicyFile {
        model: trainer.into_model(),
        provenance,
    }
    .save(&job.dir.policy())?;
    match std::fs::remove_dir_all(previous.dir()) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(Error::Io {
                path: previous.dir().to_path_buf(),
                source: e,
            });
        }
        _ => {}
    }
    Ok(RunOutput {
        summary,
        job,
        config,
        episodes,
        tests,
        final_test,
        lock: Arc::new(lock),
    })
}

/// Trains `job` to its end: [`prepare`] then [`run`].
pub fn train(job: TrainJob, observer: &mut dyn Observer) -> Result<RunOutput> {
    run(prepare(job)?, observer)
}

/// Trains every job side by side (one run per rayon thread; each run is single-threaded, so
/// its files are the same bytes whatever the thread count). `observe` makes each job's
/// observer once its run is prepared; results come back in job order, each with its observer.
pub fn train_many<O, F>(jobs: Vec<TrainJob>, observe: F) -> Vec<Result<(RunOutput, O)>>
where
    O: Observer + Send,
    F: Fn(&Prepared) -> O + Sync,
{
    jobs.into_par_iter()
        .map(|job| {
            let p = prepare(job)?;
            let mut o = observe(&p);
            let out = run(p, &mut o)?;
            Ok((out, o))
        })
        .collect()
}

/// How a caller follows runs trained side by side by [`train_jobs`]: an observer per run (a
/// progress bar, say), what to do with each finished run (write its files), and news.
pub trait Reporter: Sync {
    /// The observer of one run.
    type Run: Observer + Send;
    /// The observer of the run labelled `label` (`world/seed`), at `step` of `total`.
    fn start(&self, label: &str, step: u64, total: u64) -> Self::Run;
    /// A run finished: its output, its observer, and the checkpoint it selected.
    ///
    /// # Errors
    /// The caller's (a file it could not write, say): it ends [`train_jobs`].
    fn finish(&self, out: &RunOutput, run: Self::Run, selected: Option<&Selected>) -> Result<()>;
    /// A line of news (a stale temporary file removed, a checkpoint selected).
    fn note(&self, line: &str);
}

/// Trains `jobs` side by side ([`train_many`]), each reporting to `reporter`; the run in each
/// directory that `selections` names keeps its best checkpoint by that selection's tests (in
/// the run's `best.knaf`), which comes back with it. Finished runs are handed to
/// [`Reporter::finish`] in job order.
///
/// # Errors
/// The first run that failed, or the first error of [`Reporter::finish`].
pub fn train_jobs<R: Reporter>(
    jobs: Vec<TrainJob>,
    selections: &HashMap<PathBuf, Selection>,
    reporter: &R,
) -> Result<Vec<(RunOutput, Option<Selected>)>> {
    let mut outs = Vec::new();
    for r in train_many(jobs, |p| {
        for f in p.lock().removed() {
            reporter.note(&format!("removed a stale temporary file {}", f.display()));
        }
        let (job, t) = (p.job(), p.trainer());
        let label = format!("{}/{}", job.name, t.config().seed);
        Selecting::new(
            reporter.start(&label, t.step(), t.config().max_steps),
            selections.get(job.dir.dir()),
            &job.dir.best(),
            &job.world.display().to_string(),
        )
    }) {
        let (out, obs) = r?;
        let (obs, selected) = obs.into_parts();
        reporter.finish(&out, obs, selected.as_ref())?;
        outs.push((out, selected));
    }
    Ok(outs)
}

impl RunOutput {
    /// Writes the run's metrics (`rates`: steps per second by episode end step, as the
    /// caller timed them, so that the policy files stay deterministic), tests, curves and
    /// final test drive into its directory.
    ///
    /// # Errors
    /// A file that could not be written, or the world that could not be drawn.
    pub fn write_files(&self, rates: &HashMap<u64, f64>) -> Result<()> {
        let dir = &self.job.dir;
        let write = |path: PathBuf, text: String| sim2d::fsio::write_atomic(path, text.as_bytes());
        write(
            dir.metrics(),
            crate::report::metrics_csv(&self.episodes, rates),
        )?;
        write(dir.tests(), crate::report::tests_csv(&self.tests))?;
        let curves = crate::plot::curves_svg(&self.job.name, &[(&self.episodes, &self.tests)]);
        write(dir.curves(), curves)?;
        let title = format!(
            "{}: final {}-step test, reward {:.0}, {} crashes",
            self.job.name,
            crate::report::thousands(self.final_test.steps),
            self.final_test.reward,
            self.final_test.crashes
        );
        let world = sim2d::World::load(&self.job.world)?;
        write(
            dir.trajectory(),
            crate::report::test_drive_svg(&world, &self.final_test, &title),
        )?;
        Ok(())
    }
}

/// The paper's training: every world of [`paper::WORLDS`] for seeds `0..layout.seeds()`, each
/// with `config` (its seed replaced), into `layout`.
pub fn paper_jobs(
    worlds_dir: &std::path::Path,
    config: impl Fn(&str) -> Result<TrainConfig>,
    layout: &RunLayout,
) -> Result<Vec<TrainJob>> {
    if layout.seeds() == 0 {
        return Err(Error::Invalid {
            what: "seeds",
            message: "need at least 1 policy set".into(),
        });
    }
    let mut jobs = Vec::new();
    for world in paper::WORLDS {
        let base = config(world)?;
        for seed in 0..layout.seeds() {
            jobs.push(TrainJob {
                world: paper::world_file(worlds_dir, world),
                name: world.to_string(),
                config: TrainConfig {
                    seed,
                    ..base.clone()
                },
                dir: layout.run(world, seed),
                start: Start::Fresh,
            });
        }
    }
    Ok(jobs)
}

/// Table I as the CLI makes it: the paper's four worlds (under `worlds_dir`) trained with the
/// default config, `layout.seeds()` seeds each (`max_steps` overriding the step cap), side by
/// side with `reporter`; writes the table (Markdown and CSV) where the layout says and returns
/// the Markdown.
///
/// # Errors
/// [`crate::Error::RunLocked`] when another process holds `layout`'s directory; the first run
/// that failed, or a file that could not be written.
pub fn train_all<R: Reporter>(
    layout: &RunLayout,
    worlds_dir: &std::path::Path,
    max_steps: Option<u64>,
    reporter: &R,
) -> Result<String> {
    // The whole directory is this call's before any work: a second train-all (or a
    // crossval or generalist) into it is refused now, naming the holder, not when it reaches
    // a run directory this one holds.
    let _lock = RunLock::acquire(&RunDir::new(layout.root()))?;
    let mut jobs = paper_jobs(worlds_dir, |_| Ok(TrainConfig::default()), layout)?;
    if let Some(m) = max_steps {
        for j in &mut jobs {
            j.config.max_steps = m;
        }
    }
    let start = Instant::now();
    let outs = train_jobs(jobs, &HashMap::new(), reporter)?;
    let summaries: Vec<_> = outs.into_iter().map(|(o, _)| o.summary).collect();
    let (md, csv) = crate::report::table1(
        &summaries,
        start.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
    );
    let (md_path, csv_path) = layout.train_all();
    sim2d::fsio::write_atomic(&csv_path, csv.as_bytes())?;
    sim2d::fsio::write_atomic(&md_path, md.as_bytes())?;
    Ok(md)
}
