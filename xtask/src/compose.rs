//! `cargo xtask compose` and `crossval`: merging policy files, and Table II with its pictures.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use compose::{ComposeOptions, Method, Resolution, Shares};
use knaf::{Knaf, PolicyFile, Provenance};
use lab::{Combine, Protocol, RunLayout, Table2, paper};

use crate::train::{worlds_dir, write_test_drive};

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

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ResolutionArg {
    /// The learned density rho as a count of visits.
    Learned,
    /// Sum of kernels over each policy's dictionary.
    Dictionary,
    /// The learned density divided by its mass (a probability density).
    Normalized,
    /// The policy with the nearest atom.
    Nearest,
}

/// How policies are combined: the flags `compose` and `crossval` share.
#[derive(Debug, Clone, Args)]
pub struct CombineArgs {
    #[arg(long, value_enum, default_value_t = MethodArg::Blend)]
    pub method: MethodArg,
    /// Conflict resolution [default: nearest for switching, dictionary otherwise].
    #[arg(long, value_enum)]
    pub resolution: Option<ResolutionArg>,
    /// Seed of the visiting order (`--method sequential` and `single-pass` only).
    #[arg(long, default_value_t = 0, value_parser = crate::domain::any_u64, allow_hyphen_values = true)]
    pub seed: u64,
    /// KOMP budget of the final compression (a finite number >= 0).
    #[arg(
        long,
        default_value_t = ComposeOptions::default().eps,
        value_parser = crate::domain::non_negative_f64,
        allow_hyphen_values = true
    )]
    pub eps: f64,
    /// Ridge of the interpolation solve (1e-2 smooths conflicting neighbours; see
    /// `ComposeOptions::ridge`; a finite number >= 0).
    #[arg(
        long,
        default_value_t = ComposeOptions::default().ridge,
        value_parser = crate::domain::non_negative_f64,
        allow_hyphen_values = true
    )]
    pub ridge: f64,
    /// Temperature T > 0 of the blend's shares rho exp(V / T) (`inf`: by density alone).
    #[arg(
        long,
        default_value_t = Shares::default().temperature,
        value_parser = crate::domain::positive_or_inf_f64,
        allow_hyphen_values = true
    )]
    pub temperature: f64,
}

impl Default for CombineArgs {
    fn default() -> Self {
        let o = ComposeOptions::default();
        CombineArgs {
            method: MethodArg::Blend,
            resolution: None,
            seed: 0,
            eps: o.eps,
            ridge: o.ridge,
            temperature: Shares::default().temperature,
        }
    }
}

impl CombineArgs {
    /// What the flags say.
    pub fn combine(&self) -> Combine {
        let resolution = self
            .resolution
            .unwrap_or(if self.method == MethodArg::Switching {
                ResolutionArg::Nearest
            } else {
                ResolutionArg::Dictionary
            });
        let resolution = match resolution {
            ResolutionArg::Learned => Resolution::Learned,
            ResolutionArg::Dictionary => Resolution::Dictionary,
            ResolutionArg::Normalized => Resolution::Normalized,
            ResolutionArg::Nearest => Resolution::Nearest,
        };
        let shares = Shares {
            resolution,
            temperature: self.temperature,
        };
        let sequential = |refine| Method::Sequential {
            resolution,
            seed: self.seed,
            refine,
        };
        let method = match self.method {
            MethodArg::Switching => return Combine::Switching(resolution),
            MethodArg::Mixture => return Combine::Mixture(shares),
            MethodArg::Blend => Method::Blend(shares),
            MethodArg::Sequential => sequential(true),
            MethodArg::SinglePass => sequential(false),
            MethodArg::LeastSquares => Method::LeastSquares,
        };
        Combine::Merge(
            ComposeOptions::default()
                .method(method)
                .eps(self.eps)
                .ridge(self.ridge),
        )
    }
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
    #[command(flatten)]
    pub combine: CombineArgs,
}

/// Arguments of `cargo xtask crossval`.
#[derive(Debug, Args)]
pub struct CrossvalArgs {
    /// Directory holding <world>/policy.knaf (or <world>/seed<k>/policy.knaf with --seeds).
    #[arg(long, default_value = "runs")]
    pub runs: PathBuf,
    /// Independently trained policy sets to average over (>= 1).
    #[arg(long, default_value_t = 1, value_parser = crate::domain::at_least_one, allow_hyphen_values = true)]
    pub seeds: u64,
    #[command(flatten)]
    pub combine: CombineArgs,
}

pub fn compose_cmd(args: ComposeArgs) -> Result<()> {
    let combine = args.combine.combine();
    let Combine::Merge(opts) = combine else {
        bail!(
            "{0} does not merge policies into one file; use `cargo xtask crossval --method {0}` to test it",
            combine.name()
        );
    };
    let files: Vec<PolicyFile> = args
        .policies
        .iter()
        .map(|p| PolicyFile::load(p))
        .collect::<knaf::Result<_>>()?;
    let models: Vec<&Knaf> = files.iter().map(|f| &f.model).collect();
    let start = Instant::now();
    let composite = compose::compose(&models, &opts)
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
        ..lab::crossval::composite_provenance("", &files, &opts)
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

pub fn crossval(args: CrossvalArgs) -> Result<()> {
    let layout = RunLayout::new(&args.runs, args.seeds);
    if args.seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    let combine = args.combine.combine();
    let worlds: Vec<PathBuf> = paper::WORLDS
        .iter()
        .map(|w| paper::world_file(&worlds_dir(), w))
        .collect();
    let mut sets = Vec::new();
    let mut protocol = Protocol::default();
    for k in 0..args.seeds {
        let policies: Vec<PolicyFile> = paper::WORLDS
            .iter()
            .map(|w| {
                PolicyFile::load(&layout.run(w, k).policy()).with_context(|| {
                    format!(
                        "crossval needs trained policies (run `cargo xtask train-all --out {}` first)",
                        args.runs.display()
                    )
                })
            })
            .collect::<Result<_>>()?;
        protocol = policies[0].config().map_or(protocol, Protocol::of);
        let set = lab::crossval_set(&policies, &worlds, &combine, protocol)?;
        for (row, c) in set.rows.iter().zip(&set.composites) {
            if let (Some(c), Combine::Merge(opts)) = (c, &combine) {
                let label = lab::crossval::label(&row.subset);
                let path = layout.composite(k, &label);
                std::fs::create_dir_all(path.parent().expect("in a directory"))?;
                PolicyFile {
                    model: c.clone(),
                    provenance: lab::crossval::composite_provenance(&label, &policies, opts),
                }
                .save(&path)?;
            }
        }
        if k == 0 {
            draw(
                &layout.pictures(),
                &policies,
                &set,
                &combine,
                &worlds,
                protocol,
            )?;
        }
        sets.push(set.rows);
    }
    let (md, csv, per_set) = lab::report::table2(&Table2 { sets, protocol });
    let (md_path, csv_path, sets_path) = layout.crossval();
    sim2d::write_atomic(&csv_path, csv.as_bytes())?;
    if let Some(per) = per_set {
        sim2d::write_atomic(&sets_path, per.as_bytes())?;
    }
    sim2d::write_atomic(&md_path, md.as_bytes())?;
    println!("{md}");
    Ok(())
}

/// The full set's controller: its test drive in every world, and for a merged composite its
/// atoms in a 2-D projection and who speaks where in it.
fn draw(
    pics: &Path,
    policies: &[PolicyFile],
    set: &lab::SetResult,
    combine: &Combine,
    worlds: &[PathBuf],
    protocol: Protocol,
) -> Result<()> {
    std::fs::create_dir_all(pics).with_context(|| format!("creating {}", pics.display()))?;
    let models: Vec<&Knaf> = policies.iter().map(|p| &p.model).collect();
    let sim = policies[0].sim_settings();
    let runtime = combine.runtime(&models)?;
    let composite = set.composites.last().and_then(Option::as_ref);
    let controller: &dyn knaf::Controller = match (&runtime, composite) {
        (Some(r), _) => r.as_ref(),
        (None, Some(c)) => c,
        (None, None) => bail!("a set of one policy has no composite to draw"),
    };
    let label = lab::crossval::label(&(0..policies.len()).collect::<Vec<_>>());
    let what = combine.name();
    for (name, world) in paper::WORLDS.iter().zip(worlds) {
        let r = lab::crossval::test_in(controller, world, sim, protocol)?;
        let title = format!(
            "{what} {label} in {name}: reward {:.0}, {} crashes",
            r.reward, r.crashes
        );
        let file = format!("{what}-{}-{name}.svg", label.replace('/', "-"));
        write_test_drive(world, &r, &title, &pics.join(file))?;
    }
    if let (Combine::Merge(opts), Some(c)) = (combine, composite) {
        let atoms = lab::atoms::atoms_svg(&models, c)?;
        sim2d::write_atomic(pics.join("atoms-1-2-3-4.svg"), atoms.as_bytes())?;
        if let Method::Blend(shares) = &opts.method {
            let shares = lab::atoms::shares_svg(&models, shares)?;
            sim2d::write_atomic(pics.join("shares-1-2-3-4.svg"), shares.as_bytes())?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
            combine: CombineArgs {
                method,
                ..CombineArgs::default()
            },
        };
        crossval(args(MethodArg::Blend)).unwrap();
        let csv = std::fs::read_to_string(dir.join("crossval.csv")).unwrap();
        let labels: Vec<&str> = csv
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap())
            .collect();
        let want: Vec<&str> = paper::TABLE2.iter().map(|(l, _)| *l).collect();
        assert_eq!(labels, want);
        let layout = RunLayout::new(&dir, 1);
        for (lab, _) in paper::TABLE2.iter().filter(|(l, _)| l.contains('/')) {
            let p = PolicyFile::load(&layout.composite(0, lab)).unwrap();
            assert_eq!(p.provenance.source, format!("composite {lab}"));
        }
        for pic in [
            "atoms-1-2-3-4.svg",
            "shares-1-2-3-4.svg",
            "composite-1-2-3-4-maze.svg",
        ] {
            let svg = std::fs::read_to_string(layout.pictures().join(pic)).unwrap();
            assert!(
                svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
                "{pic}"
            );
        }
        for w in paper::WORLDS {
            let run = layout.run(w, 0);
            for f in [run.metrics(), run.tests(), run.curves(), run.trajectory()] {
                assert!(f.exists(), "{}", f.display());
            }
        }
        crossval(args(MethodArg::Mixture)).unwrap();
        assert!(layout.pictures().join("mixture-1-2-3-4-round.svg").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
