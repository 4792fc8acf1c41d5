//! `cargo xtask compose`, `crossval` and `reproduce`: Algorithm 2 and the Table II experiment.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use compose::{ComposeOptions, Method, Resolution};
use knaf::{Knaf, PolicyFile, Provenance, TrainConfig};
use rayon::prelude::*;

use crate::train::{WORLDS, make_env, world_file};

/// Table II of the paper, rows in its order, columns Round, Maze, Circuit 2, Circuit 1.
pub const PAPER_TABLE2: [(&str, [i64; 4]); 15] = [
    ("1", [1000, -11663, -608, -608]),
    ("2", [1000, 1000, -5, -407]),
    ("3", [1000, -11663, 1000, 196]),
    ("4", [1000, -11462, -407, 1000]),
    ("1/2", [1000, 1000, -5, -206]),
    ("1/3", [1000, -11663, 799, -206]),
    ("1/4", [1000, -11261, -206, 799]),
    ("2/3", [1000, 1000, 1000, -5]),
    ("2/4", [1000, 1000, -5, 799]),
    ("3/4", [1000, -11462, 397, 397]),
    ("1/2/3", [1000, 1000, 799, 196]),
    ("1/2/4", [1000, 1000, -5, 1000]),
    ("1/3/4", [1000, -11663, 397, 799]),
    ("2/3/4", [1000, 1000, 799, -206]),
    ("1/2/3/4", [1000, 1000, 1000, 598]),
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// The policies mixed by density (tilted by value) at every pooled atom, then interpolated.
    Blend,
    /// Algorithm 2, refined to the exact interpolant of its winning atoms.
    Sequential,
    /// Algorithm 2 exactly as the paper's loop (one pass, no refinement).
    SinglePass,
    /// Least squares over all pooled atoms (the authors' first approach).
    LeastSquares,
    /// No merging: act with the densest policy.
    Switching,
    /// No merging: the blend's mixture of the policies' actions, evaluated at run time.
    Mixture,
}

/// A controller that acts with several policies without merging them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Runtime {
    Switching,
    Mixture,
}

impl Runtime {
    fn of(method: MethodArg) -> Option<Runtime> {
        match method {
            MethodArg::Switching => Some(Runtime::Switching),
            MethodArg::Mixture => Some(Runtime::Mixture),
            _ => None,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Runtime::Switching => "switching",
            Runtime::Mixture => "mixture",
        }
    }

    fn build(self, models: &[&Knaf], opts: &ComposeOptions) -> Result<Box<dyn knaf::Controller>> {
        let owned: Vec<Knaf> = models.iter().map(|m| (*m).clone()).collect();
        Ok(match self {
            Runtime::Switching => Box::new(compose::Switching::new(owned, opts.resolution)?),
            Runtime::Mixture => Box::new(compose::Mixture::new(owned, *opts)?),
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ResolutionArg {
    /// The learned density rho as a count of visits.
    Learned,
    /// Sum of kernels over each policy's dictionary.
    Dictionary,
    /// The learned density divided by its mass (a probability density).
    Normalized,
    /// The policy with the nearest atom (switching only).
    Nearest,
}

/// Arguments of `cargo xtask compose`.
#[derive(Debug, Args)]
pub struct ComposeArgs {
    /// Policy files to compose.
    #[arg(long, num_args = 1.., required = true)]
    pub policies: Vec<PathBuf>,
    /// Output policy file.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, value_enum, default_value_t = MethodArg::Blend)]
    pub method: MethodArg,
    /// Conflict resolution [default: dictionary].
    #[arg(long, value_enum)]
    pub resolution: Option<ResolutionArg>,
    /// Seed of the visiting order (`--method sequential` and `single-pass` only).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// KOMP budget of the final compression.
    #[arg(long, default_value_t = ComposeOptions::default().eps)]
    pub eps: f64,
    /// Ridge of the interpolation solve (1e-2 smooths conflicting neighbours; see
    /// `ComposeOptions::ridge`).
    #[arg(long, default_value_t = ComposeOptions::default().ridge)]
    pub ridge: f64,
    /// Temperature T of the blend's shares rho exp(V / T) (`inf`: by density alone).
    #[arg(long, default_value_t = ComposeOptions::default().temperature)]
    pub temperature: f64,
}

/// Arguments of `cargo xtask crossval`.
#[derive(Debug, Args)]
pub struct CrossvalArgs {
    /// Directory holding <world>/policy.knaf (or <world>/seed<k>/policy.knaf with --seeds).
    #[arg(long, default_value = "runs")]
    pub runs: PathBuf,
    /// Independently trained policy sets to average over.
    #[arg(long, default_value_t = 1)]
    pub seeds: u64,
    #[arg(long, value_enum, default_value_t = MethodArg::Blend)]
    pub method: MethodArg,
    /// Conflict resolution [default: nearest for switching, dictionary otherwise].
    #[arg(long, value_enum)]
    pub resolution: Option<ResolutionArg>,
    /// KOMP budget of each composite's final compression.
    #[arg(long, default_value_t = ComposeOptions::default().eps)]
    pub eps: f64,
    /// Ridge of the interpolation solve (1e-2 smooths conflicting neighbours; see
    /// `ComposeOptions::ridge`).
    #[arg(long, default_value_t = ComposeOptions::default().ridge)]
    pub ridge: f64,
    /// Temperature T of the blend's shares rho exp(V / T) (`inf`: by density alone).
    #[arg(long, default_value_t = ComposeOptions::default().temperature)]
    pub temperature: f64,
}

fn options(
    method: MethodArg,
    resolution: Option<ResolutionArg>,
    seed: u64,
    eps: f64,
    (ridge, temperature): (f64, f64),
) -> ComposeOptions {
    let resolution = resolution.unwrap_or(if method == MethodArg::Switching {
        ResolutionArg::Nearest
    } else {
        ResolutionArg::Dictionary
    });
    ComposeOptions::default()
        .method(match method {
            MethodArg::Blend => Method::Blend,
            MethodArg::LeastSquares => Method::LeastSquares,
            MethodArg::Mixture => Method::Blend,
            MethodArg::Sequential | MethodArg::SinglePass | MethodArg::Switching => {
                Method::Sequential
            }
        })
        .refine(method != MethodArg::SinglePass)
        .resolution(match resolution {
            ResolutionArg::Learned => Resolution::Learned,
            ResolutionArg::Dictionary => Resolution::Dictionary,
            ResolutionArg::Normalized => Resolution::Normalized,
            ResolutionArg::Nearest => Resolution::Nearest,
        })
        .seed(seed)
        .eps(eps)
        .ridge(ridge)
        .temperature(temperature)
}

pub fn compose_cmd(args: ComposeArgs) -> Result<()> {
    let files: Vec<PolicyFile> = args
        .policies
        .iter()
        .map(|p| PolicyFile::load(p))
        .collect::<knaf::Result<_>>()?;
    let models: Vec<&Knaf> = files.iter().map(|f| &f.model).collect();
    if let Some(r) = Runtime::of(args.method) {
        bail!(
            "{0} does not merge policies into one file; use `cargo xtask crossval --method {0}` to test it",
            r.name()
        );
    }
    let start = Instant::now();
    let composite = compose::compose(
        &models,
        &options(
            args.method,
            args.resolution,
            args.seed,
            args.eps,
            (args.ridge, args.temperature),
        ),
    )
    .with_context(|| format!("composing {:?}", args.policies))?;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    let order = composite.model_order();
    let source = args
        .policies
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(" + ");
    let provenance = Provenance {
        source,
        seed: args.seed,
        steps: 0,
        crate_version: env!("CARGO_PKG_VERSION").into(),
        config: files[0].provenance.config.clone(),
    };
    PolicyFile {
        model: composite,
        provenance,
    }
    .save(&args.out)?;
    println!(
        "composed {} policies into {} (model order {order}) in {ms:.1} ms",
        models.len(),
        args.out.display()
    );
    Ok(())
}

/// The 15 non-empty subsets of {1, 2, 3, 4}, in the paper's row order.
fn subsets() -> Vec<Vec<usize>> {
    PAPER_TABLE2
        .iter()
        .map(|(l, _)| {
            l.split('/')
                .map(|c| c.parse::<usize>().expect("digit") - 1)
                .collect()
        })
        .collect()
}

fn label(s: &[usize]) -> String {
    s.iter()
        .map(|i| (i + 1).to_string())
        .collect::<Vec<_>>()
        .join("/")
}

struct Row {
    rewards: [f64; 4],
    order: usize,
    compose_ms: f64,
}

fn crossval_set(
    dir: &Path,
    policies: &[PolicyFile],
    opts: &ComposeOptions,
    runtime: Option<Runtime>,
) -> Result<Vec<Row>> {
    let comp_dir = dir.join("composites");
    std::fs::create_dir_all(&comp_dir)?;
    let sim = toml::from_str::<TrainConfig>(&policies[0].provenance.config)
        .map(|c| c.sim)
        .unwrap_or_default();
    // Compose one subset at a time so that each compose time is measured alone (compose runs
    // its two independent halves on two threads), then test them all in parallel.
    let subsets = subsets();
    let mut composites = Vec::with_capacity(subsets.len());
    for s in &subsets {
        let models: Vec<&Knaf> = s.iter().map(|&i| &policies[i].model).collect();
        composites.push(if runtime.is_some() || models.len() == 1 {
            None
        } else {
            let start = Instant::now();
            let c = compose::compose(&models, opts)?;
            Some((c, start.elapsed().as_secs_f64() * 1e3))
        });
    }
    subsets
        .par_iter()
        .zip(composites)
        .map(|(s, composite)| {
            let models: Vec<&Knaf> = s.iter().map(|&i| &policies[i].model).collect();
            if let Some(r) = runtime {
                let c = r.build(&models, opts)?;
                let mut rewards = [0.0; 4];
                for (w, world) in WORLDS.iter().enumerate() {
                    let mut env = make_env(&world_file(world), &sim, 0)?;
                    rewards[w] = knaf::evaluate(&*c, &mut env, 1000, 0)?.reward;
                }
                let order = models.iter().map(|m| m.model_order()).sum();
                return Ok(Row {
                    rewards,
                    order,
                    compose_ms: 0.0,
                });
            }
            let (composite, compose_ms) = composite.unwrap_or_else(|| (models[0].clone(), 0.0));
            let mut rewards = [0.0; 4];
            for (w, world) in WORLDS.iter().enumerate() {
                let mut env = make_env(&world_file(world), &sim, 0)?;
                rewards[w] = knaf::evaluate(&composite, &mut env, 1000, 0)?.reward;
            }
            let lab = label(s);
            if models.len() > 1 {
                let provenance = Provenance {
                    source: format!("composite {lab}"),
                    seed: opts.seed,
                    steps: 0,
                    crate_version: env!("CARGO_PKG_VERSION").into(),
                    config: policies[0].provenance.config.clone(),
                };
                PolicyFile {
                    model: composite.clone(),
                    provenance,
                }
                .save(&comp_dir.join(format!("{}.knaf", lab.replace('/', "-"))))?;
            }
            Ok(Row {
                rewards,
                order: composite.model_order(),
                compose_ms,
            })
        })
        .collect()
}

pub fn crossval(args: CrossvalArgs) -> Result<()> {
    if args.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let opts = options(
        args.method,
        args.resolution,
        0,
        args.eps,
        (args.ridge, args.temperature),
    );
    let mut sets = Vec::new();
    for k in 0..args.seeds {
        let dir = if args.seeds == 1 {
            args.runs.clone()
        } else {
            args.runs.join(format!("seed{k}"))
        };
        let policies: Vec<PolicyFile> = WORLDS
            .iter()
            .map(|w| {
                let p = if args.seeds == 1 { args.runs.join(w).join("policy.knaf") } else { args.runs.join(w).join(format!("seed{k}")).join("policy.knaf") };
                PolicyFile::load(&p).with_context(|| format!("crossval needs trained policies (run `cargo xtask train-all --out {}` first)", args.runs.display()))
            })
            .collect::<Result<_>>()?;
        let rows = crossval_set(&dir, &policies, &opts, Runtime::of(args.method))?;
        if k == 0 {
            draw_composite(&args.runs, &policies, &opts, Runtime::of(args.method))?;
        }
        sets.push(rows);
    }
    write_tables(&args.runs, &sets)?;
    println!(
        "{}",
        std::fs::read_to_string(args.runs.join("crossval.md"))?
    );
    Ok(())
}

/// The composite cells of one policy set that keep their components' skill.
fn skill_cells(set: &[Row]) -> usize {
    PAPER_TABLE2
        .iter()
        .zip(set)
        .filter(|((lab, _), _)| lab.contains('/'))
        .map(|((lab, _), row)| {
            lab.split('/')
                .filter_map(|c| c.parse::<usize>().ok())
                .filter(|w| row.rewards[w - 1] >= 1000.0)
                .count()
        })
        .sum()
}

fn write_tables(dir: &Path, sets: &[Vec<Row>]) -> Result<()> {
    let n = sets.len() as f64;
    let mut csv = String::from("policy,round,maze,circuit2,circuit1\n");
    let mut md = String::from("# Table II: cross-validation of single and composed policies\n\n");
    let _ = writeln!(
        md,
        "Each cell: our 1,000-step test reward (mean over {} policy set{}), then the paper's. Policies: 1 Round, 2 Maze, 3 Circuit 2, 4 Circuit 1.\n",
        sets.len(),
        if sets.len() > 1 {
            "s, ± standard deviation"
        } else {
            ""
        }
    );
    md.push_str("| policy | Round | Maze | Circuit 2 | Circuit 1 | model order | compose time |\n|---|---|---|---|---|---|---|\n");
    let (mut kept, mut cells, mut pairs_kept) = (0, 0, 0);
    for (r, (lab, paper)) in PAPER_TABLE2.iter().enumerate() {
        let mut cols = String::new();
        let mut csv_cells = Vec::new();
        for (w, paper_cell) in paper.iter().enumerate() {
            let vals: Vec<f64> = sets.iter().map(|s| s[r].rewards[w]).collect();
            let mean = vals.iter().sum::<f64>() / n;
            let sd = (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
            csv_cells.push(format!("{mean}"));
            let own = lab
                .split('/')
                .any(|c| c.parse::<usize>().ok() == Some(w + 1));
            let bold = own && mean >= 1000.0;
            let ours = if sets.len() > 1 {
                format!("{mean:.0} ± {sd:.0}")
            } else {
                format!("{mean:.0}")
            };
            let _ = write!(
                cols,
                " {}{}{} ({}) |",
                if bold { "**" } else { "" },
                ours,
                if bold { "**" } else { "" },
                paper_cell
            );
            if own && lab.contains('/') {
                cells += 1;
                kept += usize::from(mean >= 1000.0);
                pairs_kept += vals.iter().filter(|v| **v >= 1000.0).count();
            }
        }
        let _ = writeln!(csv, "{lab},{}", csv_cells.join(","));
        let order = sets.iter().map(|s| s[r].order as f64).sum::<f64>() / n;
        let ms = sets.iter().map(|s| s[r].compose_ms).sum::<f64>() / n;
        let _ = writeln!(
            md,
            "| {lab} |{cols} {order:.0} | {} |",
            if lab.contains('/') {
                format!("{ms:.1} ms")
            } else {
                "-".into()
            }
        );
    }
    let _ = writeln!(
        md,
        "\nComposites that keep their components' skill (1000 on every world whose policy they contain): {kept} of {cells} cells (the paper: 17 of 28)."
    );
    if sets.len() > 1 {
        let _ = writeln!(
            md,
            "Cells counted above need all {} sets at 1000; counting each set's cells separately: {pairs_kept} of {}.",
            sets.len(),
            cells * sets.len()
        );
        let per_set: Vec<usize> = sets.iter().map(|s| skill_cells(s)).collect();
        let all4 = PAPER_TABLE2.iter().position(|(lab, _)| *lab == "1/2/3/4");
        let full = all4.map_or(0, |r| {
            sets.iter()
                .filter(|s| s[r].rewards.iter().all(|v| *v >= 1000.0))
                .count()
        });
        let _ = writeln!(
            md,
            "Per set: {} of {cells} cells; {} of {} sets keep all {cells}; the 1/2/3/4 composite scores 1000 on all four worlds in {full} of {} sets.",
            per_set
                .iter()
                .map(|k| k.to_string())
                .collect::<Vec<_>>()
                .join(", "),
            per_set.iter().filter(|k| **k == cells).count(),
            sets.len(),
            sets.len(),
        );
    }
    sim2d::write_atomic(dir.join("crossval.csv"), csv.as_bytes())?;
    if sets.len() > 1 {
        let mut per = String::from("set,policy,round,maze,circuit2,circuit1\n");
        for (k, set) in sets.iter().enumerate() {
            for ((lab, _), row) in PAPER_TABLE2.iter().zip(set) {
                let cells: Vec<String> = row.rewards.iter().map(|v| v.to_string()).collect();
                let _ = writeln!(per, "{k},{lab},{}", cells.join(","));
            }
        }
        sim2d::write_atomic(dir.join("crossval-sets.csv"), per.as_bytes())?;
    }
    sim2d::write_atomic(dir.join("crossval.md"), md.as_bytes())?;
    Ok(())
}

/// The 1/2/3/4 composite's test drive on each world, and its atoms in a 2-D projection; with
/// a `runtime` controller, its drives instead (it has no atoms of its own).
fn draw_composite(
    dir: &Path,
    policies: &[PolicyFile],
    opts: &ComposeOptions,
    runtime: Option<Runtime>,
) -> Result<()> {
    let models: Vec<&Knaf> = policies.iter().map(|p| &p.model).collect();
    let sim = toml::from_str::<TrainConfig>(&policies[0].provenance.config)
        .map(|c| c.sim)
        .unwrap_or_default();
    let pics = dir.join("pictures");
    std::fs::create_dir_all(&pics)?;
    if let Some(r) = runtime {
        let c = r.build(&models, opts)?;
        return draw_drives(&pics, &sim, &*c, r.name());
    }
    let composite = compose::compose(&models, opts)?;
    draw_drives(&pics, &sim, &composite, "composite")?;
    crate::atoms::write_atoms_svg(&pics.join("atoms-1-2-3-4.svg"), &models, &composite)?;
    if opts.method == Method::Blend {
        crate::atoms::write_shares_svg(&pics.join("shares-1-2-3-4.svg"), &models, opts)?;
    }
    Ok(())
}

/// `c`'s 1,000-step test drive in every world, as pictures/<what>-1-2-3-4-<world>.svg.
fn draw_drives<C: knaf::Controller + ?Sized>(
    pics: &Path,
    sim: &knaf::SimSettings,
    c: &C,
    what: &str,
) -> Result<()> {
    for world in WORLDS {
        let mut env = make_env(&world_file(world), sim, 0)?;
        let r = knaf::evaluate(c, &mut env, 1000, 0)?;
        let title = format!(
            "{what} 1/2/3/4 in {world}: reward {:.0}, {} crashes",
            r.reward, r.crashes
        );
        crate::train::write_test_drive(
            &world_file(world),
            &r,
            &title,
            &pics.join(format!("{what}-1-2-3-4-{world}.svg")),
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A set in which every cell scores 1000 except the listed (row label, world) cells.
    fn set(misses: &[(&str, usize)]) -> Vec<Row> {
        PAPER_TABLE2
            .iter()
            .map(|(lab, _)| {
                let mut rewards = [1000.0; 4];
                for (l, w) in misses {
                    if l == lab {
                        rewards[*w] = 799.0;
                    }
                }
                Row {
                    rewards,
                    order: 10,
                    compose_ms: 1.0,
                }
            })
            .collect()
    }

    #[test]
    fn tables_count_the_cells_that_keep_their_components_skill() {
        let dir = std::env::temp_dir().join(format!("crossval-tables-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Set 0 misses two own cells and one foreign cell (2 is not in 1/3); set 1 misses 1/2/3/4
        // in Maze only.
        let sets = vec![
            set(&[("1/4", 3), ("2/3/4", 1), ("1/3", 1)]),
            set(&[("1/2/3/4", 1)]),
        ];
        write_tables(&dir, &sets).unwrap();
        let md = std::fs::read_to_string(dir.join("crossval.md")).unwrap();
        // Both sets at 1000 in 25 own cells; pairs 26 + 27 = 53 of 56.
        assert!(md.contains("they contain): 25 of 28 cells"), "{md}");
        assert!(
            md.contains("counting each set's cells separately: 53 of 56"),
            "{md}"
        );
        assert!(
            md.contains("Per set: 26, 27 of 28 cells; 0 of 2 sets keep all 28"),
            "{md}"
        );
        assert!(md.contains("all four worlds in 1 of 2 sets"), "{md}");
        let csv = std::fs::read_to_string(dir.join("crossval.csv")).unwrap();
        assert!(csv.starts_with("policy,round,maze,circuit2,circuit1\n"));
        assert!(csv.contains("\n1/4,1000,1000,1000,899.5\n"), "{csv}");
        let per = std::fs::read_to_string(dir.join("crossval-sets.csv")).unwrap();
        assert_eq!(per.lines().count(), 1 + 2 * 15);
        assert!(per.contains("\n1,1/2/3/4,1000,799,1000,1000\n"), "{per}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// train-all for a few steps, then crossval end to end: the tables, every composite as a
    /// policy file that loads, and the pictures; then the run-time mixture.
    #[test]
    fn crossval_writes_its_tables_composites_and_pictures() {
        let dir = std::env::temp_dir().join(format!("crossval-e2e-{}", std::process::id()));
        crate::train::train_all(crate::train::TrainAllArgs {
            seeds: 1,
            max_steps: Some(3000),
            out: dir.clone(),
        })
        .unwrap();
        let args = |method| CrossvalArgs {
            runs: dir.clone(),
            seeds: 1,
            method,
            resolution: None,
            eps: ComposeOptions::default().eps,
            ridge: ComposeOptions::default().ridge,
            temperature: ComposeOptions::default().temperature,
        };
        crossval(args(MethodArg::Blend)).unwrap();
        let csv = std::fs::read_to_string(dir.join("crossval.csv")).unwrap();
        let labels: Vec<&str> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap())
            .collect();
        let want: Vec<&str> = PAPER_TABLE2.iter().map(|(l, _)| *l).collect();
        assert_eq!(labels, want);
        for (lab, _) in PAPER_TABLE2.iter().filter(|(l, _)| l.contains('/')) {
            let f = dir
                .join("composites")
                .join(format!("{}.knaf", lab.replace('/', "-")));
            let p = PolicyFile::load(&f).unwrap();
            assert_eq!(p.provenance.source, format!("composite {lab}"));
        }
        for pic in [
            "atoms-1-2-3-4.svg",
            "shares-1-2-3-4.svg",
            "composite-1-2-3-4-maze.svg",
        ] {
            let svg = std::fs::read_to_string(dir.join("pictures").join(pic)).unwrap();
            assert!(
                svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
                "{pic}"
            );
        }
        crossval(args(MethodArg::Mixture)).unwrap();
        assert!(dir.join("pictures/mixture-1-2-3-4-round.svg").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
