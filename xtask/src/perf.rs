//! `cargo xtask perf-figure`: the KOMP scaling figure of docs/PERFORMANCE.md from criterion's
//! saved estimates ([`lab::perf`] reads them, fits and draws; this writes and prints).

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

/// Arguments of `cargo xtask perf-figure`.
#[derive(Debug, Args)]
pub struct PerfFigureArgs {
    /// criterion's output directory (holding `<group>/<bench>/new/estimates.json`).
    #[arg(long, default_value = "target/criterion")]
    pub criterion: PathBuf,
    /// The SVG to write.
    #[arg(long, default_value = "docs/img/komp-scaling.svg")]
    pub out: PathBuf,
    /// A line under the title (the machine, the load).
    #[arg(long, default_value = "")]
    pub note: String,
    /// `ID=ORDER`: plot bench ID at the model order it actually ran at (the benches print it;
    /// a budget holds the order only near its nominal value). Repeatable.
    #[arg(long = "at", value_name = "ID=ORDER")]
    pub at: Vec<String>,
}

pub fn perf_figure(args: PerfFigureArgs) -> Result<()> {
    let mut at = BTreeMap::new();
    for a in &args.at {
        let (id, order) = a
            .rsplit_once('=')
            .with_context(|| format!("--at {a:?}: expected ID=ORDER"))?;
        let order: f64 = order
            .parse()
            .with_context(|| format!("--at {a:?}: the order is not a number"))?;
        at.insert(id.to_string(), order);
    }
    let figure = lab::perf::scaling_figure(&args.criterion, &at, &args.note)?;
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    sim2d::fsio::write_atomic(&args.out, figure.svg.as_bytes())?;
    for line in &figure.lines {
        println!("{line}");
    }
    println!("{}; wrote {}", figure.fit_line(), args.out.display());
    Ok(())
}
