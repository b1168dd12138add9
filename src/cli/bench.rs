//! `sudav bench`: times the hot paths on built-in inputs and prints a table or one JSON object.

/// Arguments of `sudav bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Threads for the multi-threaded figures (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Runs the benchmarks.
pub fn run(args: Args) -> anyhow::Result<()> {
    let _ = args;
    anyhow::bail!("no benchmarks yet")
}
