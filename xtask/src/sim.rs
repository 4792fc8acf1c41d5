//! `cargo xtask render` and `cargo xtask scan`: looking at worlds by hand.

use anyhow::{Result, bail};
use clap::Args;

/// Arguments of `cargo xtask render`.
#[derive(Debug, Args)]
pub struct RenderArgs {}

/// Arguments of `cargo xtask scan`.
#[derive(Debug, Args)]
pub struct ScanArgs {}

pub fn render(_args: RenderArgs) -> Result<()> {
    bail!("render: not implemented yet")
}

pub fn scan(_args: ScanArgs) -> Result<()> {
    bail!("scan: not implemented yet")
}
