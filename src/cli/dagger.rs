//! `sudav dagger --sim`: the whole DAgger loop, unattended, with the oracle expert as labeller.

use std::path::PathBuf;

use anyhow::Context;

use sudav::dagger::{self, report, DaggerOptions, Event};

/// Arguments of `sudav dagger`.
#[derive(clap::Args)]
pub struct Args {
    /// Run in the built-in forest simulator (the only vehicle DAgger runs unattended in).
    #[arg(long, required = true)]
    pub sim: bool,
    /// DAgger iterations after behaviour cloning (iteration 0).
    #[arg(long, default_value_t = 5)]
    pub iterations: usize,
    /// Training forests flown each iteration (seeds SEED, SEED+1, ...).
    #[arg(long, default_value_t = 4)]
    pub train_forests: usize,
    /// Held-out forests each model is evaluated on (seeds SEED+1000000, ...; never trained on).
    #[arg(long, default_value_t = 20)]
    pub eval_forests: usize,
    /// The first forest seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Randomise textures, light and trunk radii per forest.
    #[arg(long)]
    pub variation: bool,
    /// Keep every k-th visited frame for training (frames 1/15 s apart are near copies).
    #[arg(long, default_value_t = 3)]
    pub keep_every: usize,
    /// Nystroem landmarks per model (bounds the per-frame cost); 0 fits the exact model.
    #[arg(long, default_value_t = 1000)]
    pub landmarks: usize,
    /// Heading-hold gain per radian added to the model's command (0: the model learns the
    /// expert's whole command from the image alone).
    #[arg(long, default_value_t = 2.0)]
    pub hold_gain: f64,
    /// Fixed ridge lambda (default: chosen by leave-one-out).
    #[arg(long)]
    pub lambda: Option<f64>,
    /// Multiple of the median-heuristic kernel width gamma.
    #[arg(long, default_value_t = 1.0)]
    pub gamma_scale: f64,
    /// Threads (default: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Output directory: models, report.json, learning-curve.svg, paths/.
    #[arg(short, long, default_value = "dagger-out")]
    pub output: PathBuf,
    /// Print the report as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Runs the loop and prints the per-iteration table (or the JSON report).
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut opts = DaggerOptions {
        iterations: args.iterations,
        train_forests: args.train_forests,
        eval_forests: args.eval_forests,
        seed: args.seed,
        keep_every: args.keep_every.max(1),
        landmarks: (args.landmarks > 0).then_some(args.landmarks),
        threads: args.threads,
        hold: (args.hold_gain > 0.0)
            .then_some(sudav::policy::HeadingHold { gain_per_rad: args.hold_gain, goal_rad: 0.0 }),
        lambda: args.lambda,
        gamma_scale: args.gamma_scale,
        ..DaggerOptions::default()
    };
    opts.sim.variation = args.variation;
    if args.threads > 0 {
        rayon::ThreadPoolBuilder::new().num_threads(args.threads).build_global().ok();
    }
    let json = args.json;
    if !json {
        println!("{}", report::table_header());
    }
    let mut on_event = |event: Event| match event {
        Event::Phase { iteration, what } => {
            if !json {
                eprintln!("[iteration {iteration}] {what}");
            }
        }
        Event::Iteration(row) => {
            if !json {
                println!("{}", report::table_row(row));
            }
        }
    };
    let report = dagger::run(&opts, &args.output, &mut on_event)
        .with_context(|| format!("dagger run in {}", args.output.display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "wrote {}/report.json, learning-curve.svg and paths/ ({:.0} s)",
            args.output.display(),
            report.total_seconds
        );
    }
    Ok(())
}
