//! Cross-validation (Table II): every non-empty subset of a policy set, combined into one
//! controller, tested in every world of the set.

use std::path::{Path, PathBuf};
use std::time::Instant;

use compose::{ComposeOptions, Method, Resolution, Shares};

pub use crate::policies::composite_provenance;
use knaf::{Controller, Knaf, PolicyFile, SimSettings};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::layout::RunLayout;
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
    /// The full set's tests, one per world (with their trajectories, for pictures).
    pub full: Vec<knaf::TestResult>,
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
    let labels: Vec<String> = (1..=policies.len())
        .map(|i| format!("policy {i}"))
        .collect();
    let sim = crate::policies::set_sim(policies, &labels)?;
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
            let drives = worlds
                .iter()
                .map(|w| test_in(controller, w, sim, protocol))
                .collect::<Result<Vec<knaf::TestResult>>>()?;
            let row = Row {
                subset: s.clone(),
                rewards: drives.iter().map(|d| d.reward).collect(),
                order,
                compose_ms,
            };
            Ok((row, (s.len() == policies.len()).then_some(drives)))
        })
        .collect::<Result<Vec<_>>>()?;
    let (rows, mut drives): (Vec<Row>, Vec<_>) = rows.into_iter().unzip();
    let full = drives.pop().flatten().unwrap_or_default();
    Ok(SetResult {
        rows,
        composites,
        full,
    })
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

/// Table II of the policy sets in `layout` (`<world>/policy.knaf`, or
/// `<world>/seed<k>/policy.knaf` with several seeds), trained in the paper's worlds under
/// `worlds_dir`, each combined as `combine` says and tested with the protocol of the first
/// set's config. Writes every merged composite as a policy file, the first set's pictures
/// (its full set's test drive in every world and, merged, its atoms and shares), and the tables
/// (Markdown, CSV, and every set's cells when there are several), all as one result
/// ([`crate::Staged`]: an earlier run's stay as they were until every new file is written);
/// returns the Markdown table.
///
/// # Errors
/// [`Error::RunLocked`] when another process holds `layout`'s directory; a set's policy
/// that does not load (named), or what [`crossval_set`] and writing return.
pub fn run_seeds(layout: &RunLayout, worlds_dir: &Path, combine: &Combine) -> Result<String> {
    // The runs' directory is this call's while it reads and writes it (a train-all into it
    // meanwhile would change the policies under it).
    let _lock = crate::ownership::RunLock::acquire(&crate::layout::RunDir::new(layout.root()))?;
    let staged = crate::Staged::new(layout.root())?;
    let worlds: Vec<PathBuf> = paper::WORLDS
        .iter()
        .map(|w| paper::world_file(worlds_dir, w))
        .collect();
    let mut sets = Vec::new();
    let mut protocol = Protocol::default();
    for k in 0..layout.seeds() {
        let policies: Vec<PolicyFile> = paper::WORLDS
            .iter()
            .map(|w| {
                let path = layout.run(w, k).policy();
                PolicyFile::load(&path).map_err(|e| Error::Missing {
                    path: path.clone(),
                    problem: format!(
                        "crossval needs trained policies (`cargo xtask train-all --out {}` \
                         writes them): {e}",
                        layout.root().display()
                    ),
                })
            })
            .collect::<Result<_>>()?;
        protocol = policies[0].config().map_or(protocol, Protocol::of);
        let set = crossval_set(&policies, &worlds, combine, protocol)?;
        for (row, c) in set.rows.iter().zip(&set.composites) {
            if let (Some(c), Combine::Merge(opts)) = (c, combine) {
                let label = label(&row.subset);
                let path = staged.path(&layout.composite(k, &label))?;
                PolicyFile {
                    model: c.clone(),
                    provenance: composite_provenance(&label, &policies, opts)?,
                }
                .save(&path)?;
            }
        }
        if k == 0 {
            let pictures = staged.dir(&layout.pictures())?;
            draw(&pictures, &policies, &set, combine, &worlds)?;
        }
        sets.push(set.rows);
    }
    let (md, csv, per_set) = crate::report::table2(&Table2 { sets, protocol });
    let (md_path, csv_path, sets_path) = layout.crossval();
    staged.write(&csv_path, csv.as_bytes())?;
    if let Some(per) = per_set {
        staged.write(&sets_path, per.as_bytes())?;
    }
    staged.write(&md_path, md.as_bytes())?;
    staged.commit(&[])?;
    Ok(md)
}

/// The full set's controller: its test drive in every world (the set's own tests), and for a
/// merged composite its atoms in a 2-D projection and who speaks where in it.
fn draw(
    pics: &Path,
    policies: &[PolicyFile],
    set: &SetResult,
    combine: &Combine,
    worlds: &[PathBuf],
) -> Result<()> {
    crate::layout::create_dir(pics)?;
    let models: Vec<&Knaf> = policies.iter().map(|p| &p.model).collect();
    let composite = set.composites.last().and_then(Option::as_ref);
    let label = label(&(0..policies.len()).collect::<Vec<_>>());
    let what = combine.name();
    for ((name, world), r) in paper::WORLDS.iter().zip(worlds).zip(&set.full) {
        let title = format!(
            "{what} {label} in {name}: reward {:.0}, {} crashes",
            r.reward, r.crashes
        );
        let file = format!("{what}-{}-{name}.svg", label.replace('/', "-"));
        let svg = crate::report::test_drive_svg(&sim2d::World::load(world)?, r, &title);
        sim2d::fsio::write_atomic(pics.join(file), svg.as_bytes())?;
    }
    if let (Combine::Merge(opts), Some(c)) = (combine, composite) {
        let atoms = crate::atoms::atoms_svg(&models, c)?;
        sim2d::fsio::write_atomic(pics.join("atoms-1-2-3-4.svg"), atoms.as_bytes())?;
        if let Method::Blend(shares) = &opts.method {
            let shares = crate::atoms::shares_svg(&models, shares)?;
            sim2d::fsio::write_atomic(pics.join("shares-1-2-3-4.svg"), shares.as_bytes())?;
        }
    }
    Ok(())
}
