//! Checkpoint selection: a run keeps the best of its checkpoints, scored by deterministic tests
//! from several start poses of its own training world(s), instead of whatever it learned last.
//!
//! Q-learning of this kind does not settle: a policy that drives its world from every start at
//! one checkpoint may crash from half of them ten thousand steps later, and the paper's stopping
//! rule (a few consecutive perfect tests from one start) stops on a lucky streak as often as on
//! a good policy. [`Selecting`] wraps a run's observer; at every checkpoint it tests the model
//! from each start of a [`Selection`] and writes the best so far to the run's `best.knaf`
//! ([`RunDir::best`](crate::RunDir::best)). Only training worlds are tested: selection never
//! looks at a held-out world.

use std::path::{Path, PathBuf};

use knaf::{Checkpoint, Controller, Knaf, Observer, PolicyFile, Provenance, SimSettings};
use rayon::prelude::*;
use sim2d::{Pose, World};

use crate::error::Result;
use crate::heldout::{CONDITIONS, driven_threshold, test_from};
use crate::paper::Protocol;

/// The tests a checkpoint is scored by: one deterministic test (the paper's protocol, clean)
/// from each (world, start pose).
#[derive(Debug, Clone)]
pub struct Selection {
    tests: Vec<(PathBuf, Pose)>,
    sim: SimSettings,
    protocol: Protocol,
}

impl Selection {
    /// Tests from the spawn and `random` start poses of each of `worlds`, drawn with `seed`
    /// from the world's viability kernel as the held-out benchmark draws its starts
    /// ([`crate::suite::starts`]), with the simulator settings `sim` (the run's own; the
    /// protocol resets to the start after a crash).
    pub fn new(worlds: &[PathBuf], random: usize, seed: u64, sim: &SimSettings) -> Result<Self> {
        let mut tests = Vec::new();
        for path in worlds {
            let w = World::load(path)?;
            for start in crate::suite::starts(&w, random, seed)? {
                tests.push((path.clone(), start));
            }
        }
        Ok(Selection {
            tests,
            sim: sim.clone(),
            protocol: Protocol::default(),
        })
    }

    /// The number of tests.
    pub fn len(&self) -> usize {
        self.tests.len()
    }

    /// Whether there are no tests.
    pub fn is_empty(&self) -> bool {
        self.tests.is_empty()
    }

    /// Scores `c` by every test (in parallel; the score does not depend on the thread count).
    pub fn score<C: Controller + Sync + ?Sized>(&self, c: &C) -> Result<Score> {
        let rewards = self
            .tests
            .par_iter()
            .map(|(world, start)| {
                Ok(test_from(
                    c,
                    world,
                    *start,
                    &self.sim,
                    &CONDITIONS[0],
                    self.protocol,
                    None,
                )?
                .0
                .reward)
            })
            .collect::<Result<Vec<f64>>>()?;
        Ok(Score::of(&rewards, driven_threshold(self.protocol)))
    }
}

/// How a checkpoint did in a [`Selection`]'s tests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// Tests driven (reward at or above the driven threshold: at most one crash).
    pub driven: usize,
    /// Tests run.
    pub tests: usize,
    /// Mean reward over the tests.
    pub mean: f64,
}

impl Score {
    /// The score of test rewards `rewards`, each driven at `threshold` or more.
    pub fn of(rewards: &[f64], threshold: f64) -> Self {
        Score {
            driven: rewards.iter().filter(|&&r| r >= threshold).count(),
            tests: rewards.len(),
            mean: if rewards.is_empty() {
                0.0
            } else {
                rewards.iter().sum::<f64>() / rewards.len() as f64
            },
        }
    }

    /// Whether this score is at least as good as `other`: more tests driven, or as many and a
    /// mean reward at least as high. A later checkpoint that ties an earlier one wins (it has
    /// seen more).
    pub fn at_least(&self, other: &Score) -> bool {
        (self.driven, self.mean) >= (other.driven, other.mean)
    }
}

/// The checkpoint a run selected.
#[derive(Debug, Clone)]
pub struct Selected {
    /// The training step of the checkpoint.
    pub step: u64,
    /// Its score.
    pub score: Score,
    /// Its model.
    pub model: Knaf,
}

/// Forwards to an inner observer and, at every checkpoint, scores the model by a
/// [`Selection`] (if any), writing each new best to a policy file.
pub struct Selecting<'a, O> {
    inner: O,
    selection: Option<&'a Selection>,
    path: PathBuf,
    source: String,
    best: Option<Selected>,
    started: bool,
    history: Vec<(u64, Score)>,
}

impl<O> std::fmt::Debug for Selecting<'_, O> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Selecting")
            .field("path", &self.path)
            .field("tests", &self.selection.map_or(0, Selection::len))
            .field("best", &self.best.as_ref().map(|b| (b.step, b.score)))
            .finish_non_exhaustive()
    }
}

impl<'a, O: Observer> Selecting<'a, O> {
    /// Selects by `selection` into the policy file `path`, whose provenance names `source` (the
    /// world); with no selection, only forwards to `inner`. If `path` holds a policy at the
    /// first checkpoint (a resumed run's best so far: a fresh run's [`crate::prepare`] removes
    /// the file), it is scored again and kept unless a checkpoint beats it.
    pub fn new(inner: O, selection: Option<&'a Selection>, path: &Path, source: &str) -> Self {
        Selecting {
            inner,
            selection,
            path: path.to_path_buf(),
            source: source.to_string(),
            best: None,
            started: false,
            history: Vec::new(),
        }
    }

    /// The best checkpoint so far.
    pub fn best(&self) -> Option<&Selected> {
        self.best.as_ref()
    }

    /// Every checkpoint's step and score, in order.
    pub fn history(&self) -> &[(u64, Score)] {
        &self.history
    }

    /// The inner observer and the best checkpoint.
    pub fn into_parts(self) -> (O, Option<Selected>) {
        (self.inner, self.best)
    }

    fn score(&self, model: &Knaf, selection: &Selection) -> knaf::Result<Score> {
        selection.score(model).map_err(|e| knaf::Error::Io {
            path: self.path.clone(),
            source: std::io::Error::other(format!("the selection tests failed: {e}")),
        })
    }
}

impl<O: Observer> Observer for Selecting<'_, O> {
    crate::train::forward_to_inner!();
    fn checkpoint(&mut self, c: &Checkpoint) -> knaf::Result<()> {
        self.inner.checkpoint(c)?;
        let Some(selection) = self.selection else {
            return Ok(());
        };
        if !std::mem::replace(&mut self.started, true) && self.path.exists() {
            let p = PolicyFile::load(&self.path)?;
            self.best = Some(Selected {
                step: p.provenance.steps,
                score: self.score(&p.model, selection)?,
                model: p.model,
            });
        }
        // A diverged checkpoint is never selected.
        if c.health().is_err() {
            return Ok(());
        }
        let model = &c.state.model;
        let score = self.score(model, selection)?;
        let step = c.state.step;
        self.history.push((step, score));
        if self.best.as_ref().is_none_or(|b| score.at_least(&b.score)) {
            let source = format!(
                "{} (best checkpoint, step {step}: {} of {} selection tests driven, mean {:.0})",
                self.source, score.driven, score.tests, score.mean
            );
            PolicyFile {
                model: model.clone(),
                provenance: Provenance::trained(source, step, c.state.config.clone()),
            }
            .save(&self.path)?;
            self.best = Some(Selected {
                step,
                score,
                model: model.clone(),
            });
        }
        Ok(())
    }
}
