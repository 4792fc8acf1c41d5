//! Cross-validation (Table II): every non-empty subset of a policy set, combined into one
//! controller, tested in every world of the set.

use std::path::PathBuf;
use std::time::Instant;

use compose::{ComposeOptions, Method, Resolution, Shares};
use knaf::{Controller, Knaf, PolicyFile, Provenance, SimSettings};
use rayon::prelude::*;

use crate::error::Result;
use crate::paper::{self, Protocol};

/// How the policies of a subset become one controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Combine {
    /// Merged into one policy file by [`compose::compose`].
    Merge(ComposeOptions),
    /// Acting with the densest policy at each state ([`compose::Switching`]).
    Switching(Resolution),
    /// The blend's mixture of the policies' actions, at run time ([`compose::Mixture`]).
    Mixture(Shares),
}

impl Combine {
    /// A short name: `composite`, `switching` or `mixture`.
    pub fn name(&self) -> &'static str {
        match self {
            Combine::Merge(_) => "composite",
            Combine::Switching(_) => "switching",
            Combine::Mixture(_) => "mixture",
        }
    }

    /// A run-time controller over `models`, or `None` for [`Combine::Merge`].
    pub fn runtime<'a>(
        &self,
        models: &[&'a Knaf],
    ) -> Result<Option<Box<dyn Controller + Send + Sync + 'a>>> {
        Ok(match self {
            Combine::Merge(_) => None,
            Combine::Switching(r) => Some(Box::new(compose::Switching::new(models, *r)?)),
            Combine::Mixture(s) => Some(Box::new(compose::Mixture::new(models, *s)?)),
        })
    }
}

/// The non-empty subsets of `n` policies, as indices: for 4, the paper's row order of Table II
/// (singles, pairs, triples, all); in general by size, then lexicographically.
pub fn subsets(n: usize) -> Vec<Vec<usize>> {
    let mut all: Vec<Vec<usize>> = (1u32..(1 << n))
        .map(|mask| (0..n).filter(|i| mask & (1 << i) != 0).collect())
        .collect();
    all.sort_by(|a, b| a.len().cmp(&b.len()).then_with(|| a.cmp(b)));
    all
}

/// The label of a subset: policy numbers from 1, joined by `/` (`1/2/4`).
pub fn label(subset: &[usize]) -> String {
    subset
        .iter()
        .map(|i| (i + 1).to_string())
        .collect::<Vec<_>>()
        .join("/")
}

/// One subset's row of Table II.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The subset, as policy indices.
    pub subset: Vec<usize>,
    /// Test reward in each world.
    pub rewards: Vec<f64>,
    /// Model order of the controller (for run-time controllers, the sum of the policies').
    pub order: usize,
    /// Time to compose it, in milliseconds (0 for single policies and run-time controllers).
    pub compose_ms: f64,
}

impl Row {
    /// Whether the row scores a perfect test in world `w` (reward >= `steps`).
    pub fn perfect(&self, w: usize, steps: u64) -> bool {
        self.rewards[w] >= steps as f64
    }
}

/// One policy set's cross-validation: its rows, and the merged composite of every subset of
/// two or more policies (for [`Combine::Merge`]).
#[derive(Debug, Clone)]
pub struct SetResult {
    /// One row per subset, in [`subsets`] order.
    pub rows: Vec<Row>,
    /// The composites, by subset, `None` for singles and run-time controllers.
    pub composites: Vec<Option<Knaf>>,
}

/// Tests `c` in `world` with `protocol`.
pub fn test_in<C: Controller + ?Sized>(
    c: &C,
    world: &std::path::Path,
    sim: &SimSettings,
    protocol: Protocol,
) -> Result<knaf::TestResult> {
    let mut env = paper::env(world, &protocol.test_settings(sim), protocol.seed)?;
    Ok(knaf::evaluate(c, &mut env, protocol.steps, protocol.seed)?)
}

/// Cross-validates one policy set: policy `i` was trained in `worlds[i]`; every subset is
/// combined as `combine` says and tested in every world with `protocol`, under the first
/// policy's simulator settings. Composition runs one subset at a time (so each compose time is
/// measured alone); the tests run in parallel.
pub fn crossval_set(
    policies: &[PolicyFile],
    worlds: &[PathBuf],
    combine: &Combine,
    protocol: Protocol,
) -> Result<SetResult> {
    let sim = policies[0].sim_settings();
    let subsets = subsets(policies.len());
    let mut composites = Vec::with_capacity(subsets.len());
    let mut times = Vec::with_capacity(subsets.len());
    for s in &subsets {
        let models: Vec<&Knaf> = s.iter().map(|&i| &policies[i].model).collect();
        if let (Combine::Merge(opts), true) = (combine, models.len() > 1) {
            let start = Instant::now();
            composites.push(Some(compose::compose(&models, opts)?));
            times.push(start.elapsed().as_secs_f64() * 1e3);
        } else {
            composites.push(None);
            times.push(0.0);
        }
    }
    let rows = subsets
        .par_iter()
        .zip(&composites)
        .zip(&times)
        .map(|((s, composite), &compose_ms)| {
            let models: Vec<&Knaf> = s.iter().map(|&i| &policies[i].model).collect();
            let (controller, order): (&(dyn Controller + Sync), usize);
            let runtime = combine.runtime(&models)?;
            match (&runtime, composite) {
                (Some(r), _) => {
                    controller = r.as_ref();
                    order = models.iter().map(|m| m.model_order()).sum();
                }
                (None, Some(c)) => {
                    controller = c;
                    order = c.model_order();
                }
                (None, None) => {
                    controller = models[0];
                    order = models[0].model_order();
                }
            }
            let rewards = worlds
                .iter()
                .map(|w| Ok(test_in(controller, w, sim, protocol)?.reward))
                .collect::<Result<Vec<f64>>>()?;
            Ok(Row {
                subset: s.clone(),
                rewards,
                order,
                compose_ms,
            })
        })
        .collect::<Result<Vec<Row>>>()?;
    Ok(SetResult { rows, composites })
}

/// The provenance of a composite of `label` made from `policies` (its seed: Algorithm 2's
/// visiting order, 0 for the methods that visit none).
pub fn composite_provenance(
    label: &str,
    policies: &[PolicyFile],
    opts: &ComposeOptions,
) -> Provenance {
    Provenance::composite(
        format!("composite {label}"),
        match opts.method {
            Method::Sequential { seed, .. } => seed,
            Method::Blend(_) | Method::LeastSquares => 0,
        },
        policies[0].sim_settings().clone(),
    )
}

/// Table II: the cross-validation of one or more policy sets, all run with one protocol.
#[derive(Debug, Clone)]
pub struct Table2 {
    /// One entry per policy set, each with one row per subset in [`subsets`] order.
    pub sets: Vec<Vec<Row>>,
    /// The protocol the tests ran with (a perfect test scores `steps`).
    pub protocol: Protocol,
}

impl Table2 {
    /// The composite cells of set `k` that keep their components' skill: a perfect test in
    /// every world whose policy the composite contains.
    pub fn skill_cells(&self, k: usize) -> usize {
        self.sets[k]
            .iter()
            .filter(|r| r.subset.len() > 1)
            .map(|r| {
                r.subset
                    .iter()
                    .filter(|&&w| r.perfect(w, self.protocol.steps))
                    .count()
            })
            .sum()
    }

    /// Composite cells (subset of two or more, world of one of its policies) per set.
    pub fn cells(&self) -> usize {
        self.sets.first().map_or(0, |s| {
            s.iter()
                .filter(|r| r.subset.len() > 1)
                .map(|r| r.subset.len())
                .sum()
        })
    }

    /// Composite cells perfect in every set.
    pub fn kept_in_all_sets(&self) -> usize {
        let Some(first) = self.sets.first() else {
            return 0;
        };
        (0..first.len())
            .filter(|&r| first[r].subset.len() > 1)
            .map(|r| {
                first[r]
                    .subset
                    .iter()
                    .filter(|&&w| {
                        self.sets
                            .iter()
                            .all(|s| s[r].perfect(w, self.protocol.steps))
                    })
                    .count()
            })
            .sum()
    }

    /// Sets whose composite of all policies is perfect in every world.
    pub fn full_sets(&self) -> usize {
        self.sets
            .iter()
            .filter(|s| {
                s.last().is_some_and(|r| {
                    (0..r.rewards.len()).all(|w| r.perfect(w, self.protocol.steps))
                })
            })
            .count()
    }
}
