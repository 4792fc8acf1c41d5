//! Training runs: one ([`train`]) or many side by side ([`train_many`]), each writing its policy
//! and checkpoints into its [`RunDir`] and reporting to an observer.

use std::path::PathBuf;
use std::time::Instant;

use knaf::{
    Checkpoint, EpisodeRecord, Finish, Knaf, Observer, PolicyFile, Progress, Provenance,
    TestRecord, TestResult, TrainConfig, Trainer,
};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::layout::{RunDir, RunLayout};
use crate::paper;

/// How a run starts.
#[derive(Debug, Clone)]
pub enum Start {
    /// From zero.
    Fresh,
    /// From an existing policy (a composite included).
    Init(Box<Knaf>),
    /// From the run directory's checkpoint, optionally with a new step cap.
    Resume {
        /// The new step cap, to continue a run that reached its old one.
        max_steps: Option<u64>,
    },
}

/// One training run to do.
#[derive(Debug, Clone)]
pub struct TrainJob {
    /// The world file.
    pub world: PathBuf,
    /// A short name of the world, for progress and tables.
    pub name: String,
    /// The hyper-parameters (ignored on resume: the checkpoint's are used).
    pub config: TrainConfig,
    /// Where the run's files go.
    pub dir: RunDir,
    /// How it starts.
    pub start: Start,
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
}

/// Forwards to the caller's observer and writes each checkpoint into the run directory.
struct Checkpointing<'a> {
    inner: &'a mut dyn Observer,
    path: PathBuf,
    wrote: bool,
}

impl Observer for Checkpointing<'_> {
    fn progress(&mut self, p: &Progress) -> bool {
        self.inner.progress(p)
    }
    fn episode(&mut self, e: &EpisodeRecord) {
        self.inner.episode(e);
    }
    fn test(&mut self, t: &TestRecord) {
        self.inner.test(t);
    }
    fn checkpoint(&mut self, c: &Checkpoint) -> knaf::Result<()> {
        c.save(&self.path)?;
        self.wrote = true;
        self.inner.checkpoint(c)
    }
}

/// Builds the trainer of `job`.
pub fn trainer(job: &TrainJob) -> Result<Trainer<sim2d::Env>> {
    Ok(match &job.start {
        Start::Resume { max_steps } => {
            let path = job.dir.checkpoint();
            let ck = Checkpoint::load(&path).map_err(|e| Error::Missing {
                path: path.clone(),
                problem: format!("resuming needs the run's checkpoint: {e}"),
            })?;
            let env = paper::env(&job.world, &ck.state.config.sim, ck.state.config.seed)?;
            let mut t = Trainer::resume(ck, env)?;
            if let Some(m) = max_steps {
                t.set_max_steps(*m);
            }
            t
        }
        Start::Fresh | Start::Init(_) => {
            let init = match &job.start {
                Start::Init(m) => Some((**m).clone()),
                _ => None,
            };
            let env = paper::env(&job.world, &job.config.sim, job.config.seed)?;
            Trainer::new(job.config.clone(), env, init)?
        }
    })
}

/// Runs `trainer` (built by [`trainer`] from `job`) to its end, writing checkpoints and then
/// the policy file into the job's directory, and runs the final deterministic test.
pub fn run(
    job: TrainJob,
    mut trainer: Trainer<sim2d::Env>,
    observer: &mut dyn Observer,
) -> Result<RunOutput> {
    let dir = job.dir.dir();
    std::fs::create_dir_all(dir).map_err(|source| Error::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut obs = Checkpointing {
        inner: observer,
        path: job.dir.checkpoint(),
        wrote: false,
    };
    let start = Instant::now();
    let finish = trainer.run(&mut obs).map_err(|source| Error::Training {
        world: job.world.clone(),
        checkpoint: (obs.wrote || matches!(job.start, Start::Resume { .. }))
            .then(|| job.dir.checkpoint()),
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
    };
    let episodes = trainer.episodes().to_vec();
    let tests = trainer.tests().to_vec();
    let provenance = Provenance::trained(
        job.world.display().to_string(),
        trainer.step(),
        config.clone(),
    );
    PolicyFile {
        model: trainer.into_model(),
        provenance,
    }
    .save(&job.dir.policy())?;
    Ok(RunOutput {
        summary,
        job,
        config,
        episodes,
        tests,
        final_test,
    })
}

/// Trains `job` to its end: [`trainer`] then [`run`].
pub fn train(job: TrainJob, observer: &mut dyn Observer) -> Result<RunOutput> {
    let t = trainer(&job)?;
    run(job, t, observer)
}

/// Trains every job side by side (one run per rayon thread; each run is single-threaded, so
/// its files are the same bytes whatever the thread count). `observe` makes each job's
/// observer once its trainer is built; results come back in job order, each with its observer.
pub fn train_many<O, F>(jobs: Vec<TrainJob>, observe: F) -> Vec<Result<(RunOutput, O)>>
where
    O: Observer + Send,
    F: Fn(&TrainJob, &Trainer<sim2d::Env>) -> O + Sync,
{
    jobs.into_par_iter()
        .map(|job| {
            let t = trainer(&job)?;
            let mut o = observe(&job, &t);
            let out = run(job, t, &mut o)?;
            Ok((out, o))
        })
        .collect()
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
