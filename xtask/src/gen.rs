//! `cargo xtask gen-world` and `cargo xtask gen-suite`: generated worlds, one at a time or a
//! whole manifest (the held-out suite) with its contact sheet ([`lab::suite`]).

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use lab::suite::GeneratedWorld;
use sim2d::{Family, Picture};

/// Arguments of `cargo xtask gen-world`.
#[derive(Debug, Args)]
pub struct GenWorldArgs {
    /// The family: corridor-loop, zigzag, junctions, open-room, furnished, polygon-room, mixed.
    #[arg(long)]
    pub family: String,
    /// The seed.
    #[arg(long, value_parser = lab::domain::any_u64, allow_hyphen_values = true)]
    pub seed: u64,
    /// Where to write the world file (TOML).
    #[arg(long)]
    pub out: PathBuf,
    /// A family parameter, `name=value`; repeat for more. `--param help` lists them.
    #[arg(long = "param")]
    pub params: Vec<String>,
    /// The world's name (default: the file's stem).
    #[arg(long)]
    pub name: Option<String>,
    /// Also draw it to this SVG.
    #[arg(long)]
    pub svg: Option<PathBuf>,
}

/// Arguments of `cargo xtask gen-suite`.
#[derive(Debug, Args)]
pub struct GenSuiteArgs {
    /// The manifest: `[[world]]` tables of `name`, `family`, `seed` and `params`.
    #[arg(long, default_value = "worlds/heldout/manifest.toml")]
    pub manifest: PathBuf,
}

/// `cargo xtask gen-world`.
pub fn gen_world(args: GenWorldArgs) -> Result<()> {
    let family: Family = args.family.parse()?;
    if args.params.iter().any(|p| p == "help") {
        print!("{}", family.params_help());
        return Ok(());
    }
    if let Some(svg) = &args.svg {
        lab::refuse_overwrite(svg, &[args.out.as_path()], "world")?;
    }
    let params = lab::suite::family_params(family, &args.params)?;
    let w = GeneratedWorld::generate(&args.out, args.name.as_deref(), &params, args.seed)?;
    w.generated.write(&w.path)?;
    println!("{}", w.summary());
    if let Some(svg) = &args.svg {
        Picture::new(&w.generated.world).write(svg)?;
        eprintln!("wrote {}", svg.display());
    }
    Ok(())
}

/// `cargo xtask gen-suite`.
pub fn gen_suite(args: GenSuiteArgs) -> Result<()> {
    let suite = lab::suite::write_suite(&args.manifest, &mut |line| println!("{line}"))?;
    let (sheet, n) = (suite.sheet_path.display(), suite.worlds.len());
    println!("wrote {sheet} ({n} worlds)");
    Ok(())
}
