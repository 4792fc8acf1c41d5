//! `cargo xtask`: the project's runner. Every subcommand is parsed here, in one place, and
//! implemented in a module of its own. This binary owns the terminal; the library crates never
//! print.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Parser, Subcommand};

mod compose;
mod figures;
mod r#gen;
mod heldout;
mod perf;
mod sim;
mod stress;
mod train;

#[derive(Debug, Parser)]
#[command(
    name = "cargo xtask",
    about = "Train, compose, cross-validate and draw KNAF policies"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Draw a world (and optionally a policy's test drive) as SVG.
    Render(sim::RenderArgs),
    /// Print the lidar reading at a pose.
    Scan(sim::ScanArgs),
    /// Train one policy in one world.
    Train(train::TrainArgs),
    /// Train the paper's four worlds in parallel and write Table I.
    TrainAll(train::TrainAllArgs),
    /// Test a policy with the paper's 1,000-step protocol.
    Eval(train::EvalArgs),
    /// Everything: train-all, crossval and figures, into one directory.
    Reproduce(train::TrainAllArgs),
    /// Compose policy files into one (Algorithm 2).
    Compose(compose::ComposeArgs),
    /// Compose all 15 subsets of the four trained policies and test each on all four worlds
    /// (Table II).
    Crossval(compose::CrossvalArgs),
    /// The paper's Fig. 3: 10 seeds on Round, reward, Bellman error and model order.
    Figures(figures::FiguresArgs),
    /// Test policies in worlds none of them trained in (the held-out suite), from several
    /// starts, clean and with noise.
    Heldout(heldout::HeldoutArgs),
    /// Train specialists in generated worlds, compose them, and test the composite on the
    /// held-out suite beside every baseline.
    Generalist(heldout::GeneralistArgs),
    /// Generate one world of a procedural family (validated closed and drivable).
    GenWorld(r#gen::GenWorldArgs),
    /// Generate every world of a manifest next to it, and its contact sheet.
    GenSuite(r#gen::GenSuiteArgs),
    /// Replay the reliability cases (concurrent runs, resume mismatches, kill -9, invalid
    /// configs, worlds, files and flags, a huge eval) and print their outcomes and peak memory.
    Stress(stress::StressArgs),
    /// Turn a ROS map_server occupancy map (YAML + PGM or PNG) into a world file and picture.
    ImportMap(lab::inspect::ImportMap),
    /// Draw the KOMP scaling figure (time per step against model order) from criterion's
    /// estimates.
    PerfFigure(perf::PerfFigureArgs),
    /// Run exactly what CI runs: tests, formatting, clippy and the layering check.
    Ci,
}

/// The repository root, found from this crate's manifest directory.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives one level below the repository root")
        .to_path_buf()
}

fn main() -> std::process::ExitCode {
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", lab::report::error_chain(e.as_ref()));
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render(args) => sim::render(args),
        Command::Scan(args) => sim::scan(args),
        Command::Train(args) => train::train(args),
        Command::TrainAll(args) => train::train_all(args),
        Command::Eval(args) => train::eval(args),
        Command::Reproduce(args) => reproduce(args),
        Command::Compose(args) => compose::compose_cmd(args),
        Command::Crossval(args) => compose::crossval(args),
        Command::Figures(args) => figures::figures(args),
        Command::Heldout(args) => heldout::heldout(args),
        Command::Generalist(args) => heldout::generalist(args),
        Command::GenWorld(args) => r#gen::gen_world(args),
        Command::GenSuite(args) => r#gen::gen_suite(args),
        Command::Stress(args) => stress::stress(args),
        Command::PerfFigure(args) => perf::perf_figure(args),
        Command::ImportMap(a) => Ok(lab::inspect::import_map(&a).map(|l| println!("{l}"))?),
        Command::Ci => ci(),
    }
}

fn reproduce(args: train::TrainAllArgs) -> Result<()> {
    train::train_all(args.clone())?;
    compose::crossval(compose::CrossvalArgs {
        runs: args.out.clone(),
        seeds: args.seeds,
        combine: lab::CombineSpec::default(),
    })?;
    figures::figures(figures::FiguresArgs {
        seeds: 10,
        steps: 100_000,
        out: lab::RunLayout::new(&args.out, args.seeds).figures(),
    })
}

fn ci() -> Result<()> {
    let status = std::process::Command::new("bash")
        .arg(repo_root().join(".ci/run"))
        .current_dir(repo_root())
        .status()?;
    anyhow::ensure!(status.success(), ".ci/run failed ({status})");
    Ok(())
}
