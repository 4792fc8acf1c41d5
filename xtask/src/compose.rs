//! `cargo xtask compose` and `crossval`: merging policy files (`lab::compose_files`), and
//! Table II with its pictures (`lab::crossval::run_seeds`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use clap::builder::TypedValueParser as _;
use compose::{ComposeOptions, Shares};
use lab::{CombineSpec, MethodName, ResolutionName, RunLayout};

use lab::domain;

/// The names of a lab enum as clap's possible values.
macro_rules! names_parser {
    ($ty:ty) => {
        clap::builder::PossibleValuesParser::new(<$ty>::ALL.iter().map(|v| v.name()))
            .map(|s| s.parse::<$ty>().expect("a possible value"))
    };
}

/// How policies are combined: the flags `compose` and `crossval` share.
#[derive(Debug, Clone, Args)]
pub struct CombineArgs {
    /// blend: mixed by density (tilted by value) at every pooled atom, then interpolated;
    /// sequential: Algorithm 2 refined to the interpolant of its winning atoms; single-pass:
    /// Algorithm 2 exactly; least-squares: the authors' first approach; switching: act with the
    /// densest policy; mixture: the blend's mixture of actions at run time.
    #[arg(long, default_value = "blend", value_parser = names_parser!(MethodName))]
    pub method: MethodName,
    /// Conflict resolution: learned (rho as a count), dictionary (kernels over each
    /// dictionary), normalized (rho as a density), nearest (the nearest atom) [default: nearest
    /// for switching, dictionary otherwise].
    #[arg(long, value_parser = names_parser!(ResolutionName))]
    pub resolution: Option<ResolutionName>,
    /// Seed of the visiting order (`--method sequential` and `single-pass` only).
    #[arg(long, default_value_t = 0, value_parser = domain::any_u64, allow_hyphen_values = true)]
    pub seed: u64,
    /// KOMP budget of the final compression (a finite number >= 0).
    #[arg(long, default_value_t = ComposeOptions::default().eps,
          value_parser = domain::non_negative_f64, allow_hyphen_values = true)]
    pub eps: f64,
    /// Ridge of the interpolation solve (1e-2 smooths conflicting neighbours; see
    /// `ComposeOptions::ridge`; a finite number >= 0).
    #[arg(long, default_value_t = ComposeOptions::default().ridge,
          value_parser = domain::non_negative_f64, allow_hyphen_values = true)]
    pub ridge: f64,
    /// Temperature T > 0 of the blend's shares rho exp(V / T) (`inf`: by density alone).
    #[arg(long, default_value_t = Shares::default().temperature,
          value_parser = domain::positive_or_inf_f64, allow_hyphen_values = true)]
    pub temperature: f64,
}

impl CombineArgs {
    /// What the flags say.
    pub fn spec(&self) -> CombineSpec {
        CombineSpec {
            method: self.method,
            resolution: self.resolution,
            seed: self.seed,
            eps: self.eps,
            ridge: self.ridge,
            temperature: self.temperature,
        }
    }
}

impl Default for CombineArgs {
    fn default() -> Self {
        let s = CombineSpec::default();
        CombineArgs {
            method: s.method,
            resolution: s.resolution,
            seed: s.seed,
            eps: s.eps,
            ridge: s.ridge,
            temperature: s.temperature,
        }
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
    #[arg(long, default_value_t = 1, value_parser = domain::at_least_one, allow_hyphen_values = true)]
    pub seeds: u64,
    #[command(flatten)]
    pub combine: CombineArgs,
}

pub fn compose_cmd(args: ComposeArgs) -> Result<()> {
    let opts = args.combine.spec().merge()?;
    let (files, labels) = lab::policies::load_all(&args.policies)?;
    let start = Instant::now();
    let composite = lab::compose_policies(&files, &labels, &opts)
        .with_context(|| format!("composing {:?}", args.policies))?;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    composite.save(&args.out)?;
    println!(
        "composed {} policies into {} (model order {}) in {ms:.1} ms",
        args.policies.len(),
        args.out.display(),
        composite.model.model_order()
    );
    Ok(())
}

pub fn crossval(args: CrossvalArgs) -> Result<()> {
    let layout = RunLayout::new(&args.runs, args.seeds);
    let md = lab::crossval::run_seeds(
        &layout,
        &crate::train::worlds_dir(),
        &args.combine.spec().combine(),
    )?;
    println!("{md}");
    Ok(())
}
