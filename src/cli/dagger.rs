//! `sudav dagger --sim`: the whole DAgger loop, unattended, with the oracle expert as labeller.

use std::path::PathBuf;

use anyhow::Context;

use sudav::app::dagger::{self, report, DaggerOptions, Event, Labeller};
use sudav::relabel::scripted::PersonLabeller;

/// Arguments of `sudav dagger`.
#[derive(clap::Args)]
pub struct Args {
    /// Run in the built-in forest simulator (the only vehicle DAgger runs unattended in).
    #[arg(long, required = true)]
    pub sim: bool,
    /// Continue the run in this directory from its last finished iteration (its saved options
    /// are used; only --iterations may change them).
    #[arg(long, value_name = "DIR", conflicts_with = "output")]
    pub resume: Option<PathBuf>,
    /// DAgger iterations after behaviour cloning (iteration 0) [default: 5].
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Training forests flown each iteration (seeds SEED, SEED+1, ...).
    #[arg(long, default_value_t = 8)]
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
    #[arg(long, default_value_t = 2000)]
    pub landmarks: usize,
    /// Heading-hold gain per radian added to the model's command (0: the model learns the
    /// expert's whole command from the image alone).
    #[arg(long, default_value_t = 2.0)]
    pub hold_gain: f64,
    /// Ridge lambda (0: choose it by leave-one-out, which favours too small a ridge on
    /// near-duplicate neighbouring frames).
    #[arg(long, default_value_t = 0.01)]
    pub lambda: f64,
    /// Multiple of the median-heuristic kernel width gamma (below 1: a smoother model).
    #[arg(long, default_value_t = 0.25)]
    pub gamma_scale: f64,
    /// Who labels the visited frames: `oracle` (the expert's exact command, and with the heading
    /// hold its avoidance and gate apart, which no person can give) or `person` (a scripted
    /// person at the relabel terminal: the visible expert's whole command plus noise, rounded to
    /// the keys' 0.1 steps, some frames skipped, typed through the relabel state machine; the
    /// model is then the joint fit of the labels at the frames' headings, as `sudav train
    /// --design joint` builds it).
    #[arg(long, value_enum, default_value_t = LabellerArg::Oracle)]
    pub labeller: LabellerArg,
    /// The scripted person's error before rounding: standard deviation, command units.
    #[arg(long, default_value_t = 0.1, value_name = "SD")]
    pub label_noise: f64,
    /// Fraction of frames the scripted person skips (leaves unlabelled).
    #[arg(long, default_value_t = 0.1, value_name = "FRACTION")]
    pub label_skip: f64,
    /// Simulator settings as JSON (forest, vehicle, camera, expert; missing fields keep their
    /// defaults), e.g. `{"expert": {"margin_m": 0.4}}`.
    #[arg(long, value_name = "FILE")]
    pub sim_settings: Option<PathBuf>,
    /// Threads (default: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Output directory: sessions and models per iteration, report.json, learning-curve.svg,
    /// paths/ [default: dagger-out].
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Print the report as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// The labellers of `--labeller`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LabellerArg {
    /// The oracle expert.
    Oracle,
    /// A scripted person.
    Person,
}

/// Runs the loop and prints the per-iteration table (or the JSON report).
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut opts = DaggerOptions {
        iterations: args.iterations.unwrap_or(5),
        train_forests: args.train_forests,
        eval_forests: args.eval_forests,
        seed: args.seed,
        keep_every: args.keep_every.max(1),
        landmarks: (args.landmarks > 0).then_some(args.landmarks),
        threads: args.threads,
        hold: (args.hold_gain > 0.0).then_some(sudav::policy::HeadingHold {
            gain_per_rad: args.hold_gain,
            goal_rad: 0.0,
        }),
        lambda: (args.lambda > 0.0).then_some(args.lambda),
        gamma_scale: args.gamma_scale,
        labeller: match args.labeller {
            LabellerArg::Oracle => Labeller::Oracle,
            LabellerArg::Person => Labeller::Person(PersonLabeller {
                noise_sd: args.label_noise,
                skip_fraction: args.label_skip,
            }),
        },
        ..DaggerOptions::default()
    };
    if let Labeller::Person(p) = &opts.labeller {
        p.validate()?;
    }
    if let Some(path) = &args.sim_settings {
        let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
        opts.sim = serde_json::from_str(&text)
            .with_context(|| format!("{}: not valid simulator settings", path.display()))?;
    }
    opts.sim.variation |= args.variation;
    if args.threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(args.threads)
            .build_global()
            .ok();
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
    let (out, report) = match &args.resume {
        Some(dir) => (
            dir.clone(),
            dagger::resume(dir, args.iterations, &mut on_event),
        ),
        None => {
            let out = args
                .output
                .clone()
                .unwrap_or_else(|| PathBuf::from("dagger-out"));
            let report = dagger::run(&opts, &out, &mut on_event);
            (out, report)
        }
    };
    let report = report.with_context(|| format!("dagger run in {}", out.display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "wrote {}/report.json, learning-curve.svg and paths/ ({:.0} s)",
            out.display(),
            report.total_seconds
        );
    }
    Ok(())
}
