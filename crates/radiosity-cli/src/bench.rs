//! `radiosity bench`: prints a table of BVH rays/s, form factors/s per method and solve time per
//! solver on the Cornell box at several patch counts. Speed is reported, never asserted.

use anyhow::Result;

/// Arguments of `radiosity bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// Patch counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1000,4000,16000")]
    pub sizes: Vec<usize>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Runs the benchmarks.
pub fn run(_args: BenchArgs) -> Result<()> {
    anyhow::bail!("not yet")
}
