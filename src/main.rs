//! The `sudav` command line: clap definitions only; each subcommand runs in `cli/`.

mod cli;

use clap::{Parser, Subcommand};

/// Teach a small drone to fly through a forest from a pilot's demonstrations (DAgger).
#[derive(Parser)]
#[command(name = "sudav", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Time the feature extractor (and, as they land, renderer and model) on built-in frames.
    Bench(cli::bench::Args),
    /// Run the whole DAgger loop in the simulator, the oracle expert labelling every visited frame.
    Dagger(cli::dagger::Args),
    /// Emulate an AR.Drone 2.0 on loopback, flying in the simulated forest (tests, rehearsal).
    Emulate(cli::emulate::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bench(args) => cli::bench::run(args),
        Command::Dagger(args) => cli::dagger::run(args),
        Command::Emulate(args) => cli::emulate::run(args),
    };
    if let Err(err) = result {
        cli::report_error(&err);
        std::process::exit(1);
    }
}
