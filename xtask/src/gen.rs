//! `cargo xtask gen-world` and `cargo xtask gen-suite`: generated worlds, one at a time or a
//! whole manifest (the held-out suite) with its contact sheet.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use rayon::prelude::*;
use sim2d::{Family, FamilyParams, Generated, Picture, contact_sheet, generate};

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

/// The parameter table of a family, for `--param help` and error messages.
fn params_help(family: Family) -> String {
    let mut s = format!("{family} parameters:\n");
    for p in family.params_info() {
        let range = format!(
            "[{}, {}]{}",
            p.min,
            p.max,
            if p.integer { " whole" } else { "" }
        );
        s.push_str(&format!(
            "  {:<14} default {:<6} {range:<16} {}\n",
            p.name,
            p.default,
            p.doc.trim()
        ));
    }
    s
}

/// `cargo xtask gen-world`.
pub fn gen_world(args: GenWorldArgs) -> Result<()> {
    let family: Family = args.family.parse()?;
    if args.params.iter().any(|p| p == "help") {
        print!("{}", params_help(family));
        return Ok(());
    }
    let mut params = FamilyParams::defaults(family);
    for kv in &args.params {
        let Some((k, v)) = kv.split_once('=') else {
            bail!(
                "--param {kv:?}: expected name=value\n{}",
                params_help(family)
            );
        };
        params
            .set_str(k.trim(), v)
            .with_context(|| format!("--param {kv}"))?;
    }
    let name = args.name.clone().unwrap_or_else(|| {
        args.out.file_stem().map_or_else(
            || format!("{family}-{}", args.seed),
            |s| s.to_string_lossy().into_owned(),
        )
    });
    let t = Instant::now();
    let g = generate(&name, &params, args.seed)?;
    let secs = t.elapsed().as_secs_f64();
    g.write(&args.out)?;
    report(&args.out, &g, secs);
    if let Some(svg) = &args.svg {
        Picture::new(&g.world).write(svg)?;
        eprintln!("wrote {}", svg.display());
    }
    Ok(())
}

fn report(path: &Path, g: &Generated, secs: f64) {
    let r = g.report();
    println!(
        "{}: {} obstacles, attempt {}, {} of {} free states viable ({:.3}), {:.2} s",
        path.display(),
        g.world.obstacles().len(),
        g.attempt,
        r.viable_states,
        r.free_states,
        r.viable_fraction,
        secs
    );
}

/// `cargo xtask gen-suite`.
pub fn gen_suite(args: GenSuiteArgs) -> Result<()> {
    let manifest = lab::suite::Manifest::load(&args.manifest)?;
    let dir = args
        .manifest
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let params: Vec<FamilyParams> = manifest
        .world
        .iter()
        .map(|e| e.family_params())
        .collect::<lab::Result<_>>()?;
    let generated: Vec<(Generated, f64)> = manifest
        .world
        .par_iter()
        .zip(&params)
        .map(|(e, p)| {
            let t = Instant::now();
            let g = generate(&e.name, p, e.seed).with_context(|| format!("world {:?}", e.name))?;
            Ok((g, t.elapsed().as_secs_f64()))
        })
        .collect::<Result<_>>()?;
    for (e, (g, secs)) in manifest.world.iter().zip(&generated) {
        let path = dir.join(format!("{}.toml", e.name));
        g.write(&path)?;
        report(&path, g, *secs);
    }
    let pictures: Vec<Picture<'_>> = generated
        .iter()
        .map(|(g, _)| Picture::new(&g.world))
        .collect();
    let sheet = dir.join("contact-sheet.svg");
    sim2d::write_atomic(&sheet, contact_sheet(&pictures, 6, 320.0).as_bytes())?;
    println!("wrote {} ({} worlds)", sheet.display(), generated.len());
    Ok(())
}
