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
use crate::select::{Selected, Selecting, Selection};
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
        provenance: crate::crossval::composite_provenance(&label, specialists, &plan.compose),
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
        .map(|(_, w)| paper::env(w, &config.sim, config.seed))
        .collect::<Result<Vec<_>>>()?;
    let env = MultiWorld::new(envs, config.seed)?;
    let run = layout.randomized_run();
    // The run's directory is this process's for the run's life.
    let _lock = RunLock::acquire(&run)?;
    let selection = plan.randomized_selection()?;
    let _ = std::fs::remove_file(run.best());
    let names: Vec<&str> = plan.worlds.iter().map(|(n, _)| n.as_str()).collect();
    let source = format!("domain randomisation over {}", names.join(" + "));
    let mut selecting = Selecting::new(observer, selection.as_ref(), &run.best(), &source);
    let mut t = Trainer::new(config.clone(), env, None)?;
    let start = Instant::now();
    let finish = t.run(&mut selecting)?;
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
    let (_, selected) = selecting.into_parts();
    match &selected {
        Some(_) => std::fs::copy(run.best(), layout.randomized())
            .map(|_| ())
            .map_err(|e| crate::Error::Io {
                path: layout.randomized(),
                source: e,
            })?,
        None => PolicyFile {
            model: t.into_model(),
            provenance: Provenance::trained(source, summary.steps, config),
        }
        .save(&layout.randomized())?,
    }
    Ok((summary, selected))
}
