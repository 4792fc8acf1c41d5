//! `cargo xtask figures`: the paper's Fig. 3.

use anyhow::{Result, bail};
use clap::Args;

/// Arguments of `cargo xtask figures`.
#[derive(Debug, Args)]
pub struct FiguresArgs {}

pub fn figures(_args: FiguresArgs) -> Result<()> {
    bail!("figures: not implemented yet")
}
