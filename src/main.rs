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
    /// Time the feature extractor, the renderer and the kernel ridge model on built-in inputs.
    Bench(cli::bench::Args),
    /// Fly trained models through the same simulator forests and print them side by side
    /// (success rate, mean distance, collisions), warning of a model flown in simulator settings
    /// it was not trained in.
    Compare(cli::compare::Args),
    /// Fly a vehicle (the simulator) with a policy (the expert or a trained model) and report metrics.
    Fly(cli::fly::Args),
    /// Compute the feature matrix of a session (cached beside it) or of images, as .npy.
    Features(cli::features::Args),
    /// Run the whole DAgger loop in the simulator, the oracle expert labelling every visited frame
    /// (or, with --pilot, a person flying and relabelling at the terminal).
    #[command(after_long_help = cli::dagger::RUN_TIME)]
    Dagger(cli::dagger::Args),
    /// Connect to an AR.Drone 2.0 (or `sudav emulate`) and report battery, state, navdata and video.
    Check(cli::check::Args),
    /// Fit an RBF kernel ridge model on the labelled frames of sessions (or update one).
    Train(cli::train::Args),
    /// Predict one yaw per frame of a session or a feature matrix with a model: the raw regression,
    /// or the policy's command as flown (--as-flown); with the RMSE against the labels.
    Predict(cli::predict::Args),
    /// Emulate an AR.Drone 2.0 on loopback, flying in the simulated forest (tests, rehearsal).
    Emulate(cli::emulate::Args),
    /// A pilot (keyboard, joystick or the expert) flies the simulator or an AR.Drone 2.0 from the
    /// terminal; the flight is saved as a session whose labels are the pilot's commands. Or
    /// import footage recorded elsewhere with its labels (--video FILE --labels CSV).
    Record(cli::record::Args),
    /// Label a session in the terminal, the model's yaw (as flown) beside the expert's: frame by
    /// frame, or in slowed playback (space; the held arrow or the joystick is the label), with
    /// range accept / keep (m, A, K) and jumps to the crash, the next unlabelled frame and the
    /// next disagreement (c, u, d); ? lists the keys. Or with the oracle expert: --expert.
    Relabel(cli::relabel::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Bench(args) => cli::bench::run(args),
        Command::Compare(args) => cli::compare::run(args),
        Command::Fly(args) => cli::fly::run(args),
        Command::Features(args) => cli::features::run(args),
        Command::Dagger(args) => cli::dagger::run(args),
        Command::Check(args) => cli::check::run(args),
        Command::Train(args) => cli::train::run(args),
        Command::Predict(args) => cli::predict::run(args),
        Command::Emulate(args) => cli::emulate::run(args),
        Command::Record(args) => cli::record::run(args),
        Command::Relabel(args) => cli::relabel::run(args),
    };
    if let Err(err) = result {
        if cli::out::is_closed(&err) {
            // The reader of the output went away (`sudav ... | head`): nothing is wrong with the
            // command itself, and nobody is left to tell.
            std::process::exit(0);
        }
        cli::report_error(&err);
        std::process::exit(1);
    }
}
