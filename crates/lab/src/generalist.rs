//! Specialists, composed: one policy trained in each of several generated worlds, merged into
//! one composite, beside the usual baseline of one policy trained on all of them (a world drawn
//! per episode).

use std::path::{Path, PathBuf};
use std::time::Instant;

use compose::ComposeOptions;
use knaf::{Knaf, Observer, PolicyFile, Provenance, TrainConfig, Trainer};

use crate::error::Result;
use crate::layout::{RunDir, RunLayout};
use crate::multiworld::MultiWorld;
use crate::ownership::RunLock;
use crate::paper;
use crate::train::{RunSummary, Start, TrainJob};

/// Where a generalist experiment's files live, under one root (`runs/generalist/` by default).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GeneralistLayout {
    root: PathBuf,
}

impl GeneralistLayout {
    /// The layout under `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        GeneralistLayout { root: root.into() }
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
        self.root.join("specialists").join(format!("{name}.knaf"))
    }
    /// The composite of all specialists.
    pub fn composite(&self) -> PathBuf {
        self.root.join("composite.knaf")
    }
    /// The domain-randomised baseline's training run.
    pub fn randomized_run(&self) -> RunDir {
        RunDir::new(self.root.join("runs").join("domain-randomized"))
    }
    /// The domain-randomised baseline's policy file.
    pub fn randomized(&self) -> PathBuf {
        self.root.join("domain-randomized.knaf")
    }
    /// The paper's four policies, trained as `train-all` does.
    pub fn paper(&self) -> RunLayout {
        RunLayout::new(self.root.join("paper"), 1)
    }
    /// The held-out tables (Markdown, CSV).
    pub fn heldout(&self) -> (PathBuf, PathBuf) {
        (self.root.join("heldout.md"), self.root.join("heldout.csv"))
    }
    /// Pictures of the worst held-out cases.
    pub fn pictures(&self) -> PathBuf {
        self.root.join("pictures")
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
        provenance: crate::crossval::composite_provenance(&label, specialists, &plan.compose),
    }
    .save(&layout.composite())?;
    Ok((composite, secs))
}

/// Trains one policy on all the plan's worlds for `steps` steps (a world drawn per episode,
/// never stopping early: the same budget as the specialists together), writes it and returns
/// its summary.
pub fn train_randomized(
    plan: &Plan,
    steps: u64,
    layout: &GeneralistLayout,
    observer: &mut dyn Observer,
) -> Result<RunSummary> {
    let config = TrainConfig {
        max_steps: steps,
        tests_to_pass: 0,
        ..plan.config.clone()
    };
    let envs = plan
        .worlds
        .iter()
        .map(|(_, w)| paper::env(w, &config.sim, config.seed))
        .collect::<Result<Vec<_>>>()?;
    let env = MultiWorld::new(envs, config.seed)?;
    // The run's directory is this process's for the run's life.
    let _lock = RunLock::acquire(&layout.randomized_run())?;
    let mut t = Trainer::new(config.clone(), env, None)?;
    let start = Instant::now();
    let finish = t.run(observer)?;
    let wall_s = start.elapsed().as_secs_f64();
    let test = t.test_now()?;
    let summary = RunSummary {
        world: "domain-randomized".into(),
        seed: config.seed,
        steps: t.step(),
        model_order: t.model().model_order(),
        loss: t.bellman_error(),
        test_reward: test.reward,
        wall_s,
        finish,
    };
    let names: Vec<&str> = plan.worlds.iter().map(|(n, _)| n.as_str()).collect();
    PolicyFile {
        model: t.into_model(),
        provenance: Provenance::trained(
            format!("domain randomisation over {}", names.join(" + ")),
            summary.steps,
            config,
        ),
    }
    .save(&layout.randomized())?;
    Ok(summary)
}
