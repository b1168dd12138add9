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
    /// Fly a vehicle with a policy (today: the simulator with its oracle expert) and report metrics.
    Fly(cli::fly::Args),
    /// Run the whole DAgger loop in the simulator, the oracle expert labelling every visited frame.
    Dagger(cli::dagger::Args),
    /// A pilot (keyboard, joystick or the expert) flies the simulator from the terminal; the
    /// flight is saved as a session whose labels are the pilot's commands.
    Record(cli::record::Args),
    /// Label a session frame by frame in the terminal, the model's yaw beside the expert's (or
    /// with the oracle expert: --expert).
    Relabel(cli::relabel::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bench(args) => cli::bench::run(args),
        Command::Fly(args) => cli::fly::run(args),
        Command::Dagger(args) => cli::dagger::run(args),
        Command::Record(args) => cli::record::run(args),
        Command::Relabel(args) => cli::relabel::run(args),
    };
    if let Err(err) = result {
        cli::report_error(&err);
        std::process::exit(1);
    }
}
