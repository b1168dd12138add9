//! `sudav compare --sim`: trained models flown through the same simulator forests, printed side
//! by side, with a warning for each model flown in settings it was not trained in.

use std::path::PathBuf;

use crate::cli::out::{outln, warnln};
use sudav::app::compare::{self, Entry, Event, Training};

/// Arguments of `sudav compare`.
#[derive(clap::Args)]
pub struct Args {
    /// Fly the built-in forest simulator (the only vehicle models are compared in).
    #[arg(long, required = true)]
    pub sim: bool,
    /// A trained model (or policy) directory; give it once per model, and each flies
    /// the same forests.
    #[arg(long = "model", value_name = "MODEL", required = true, num_args = 1)]
    pub models: Vec<PathBuf>,
    /// Seed of the first forest; forest i of --forests uses seed SEED + i (as `fly --sim`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of forests every model flies.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub forests: u64,
    /// Randomise textures, light and trunk radii per forest (drawn from each forest's seed).
    #[arg(long)]
    pub variation: bool,
    /// Simulator settings as JSON (fields of SimSettings; missing fields keep their defaults).
    #[arg(long, value_name = "FILE")]
    pub sim_settings: Option<PathBuf>,
    /// Number of trunks per forest (overrides the settings file).
    #[arg(long, value_name = "N")]
    pub trunks: Option<usize>,
    /// Forward speed in m/s (overrides the settings file).
    #[arg(long, value_name = "M_PER_S")]
    pub speed: Option<f64>,
    /// Print one JSON object: "models", each with its totals (the keys of `fly --json`), its
    /// "training_settings" ("match", "differ" or "unknown") and the fields that differ.
    #[arg(long)]
    pub json: bool,
    /// Threads for flying forests in parallel (default: all cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

/// Runs `sudav compare`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let settings = super::fly::sim_settings(
        args.sim_settings.as_deref(),
        args.variation,
        args.trunks,
        args.speed,
    )?;
    let seeds: Vec<u64> = (0..args.forests)
        .map(|i| args.seed.wrapping_add(i))
        .collect();
    let total = seeds.len() as u64 * args.models.len() as u64;
    let progress = indicatif::ProgressBar::new(total);
    progress.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} flights {msg} {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let opts = compare::Options {
        models: args.models.clone(),
        settings: &settings,
        seeds,
        threads: args.threads.map(|n| n.max(1)),
    };
    let report = compare::run(&opts, &|event| match event {
        Event::Model { dir, .. } => progress.set_message(dir.display().to_string()),
        Event::Flown(_) => progress.inc(1),
    })?;
    progress.finish_and_clear();
    for e in &report.entries {
        match &e.training {
            Training::Matches => {}
            Training::Differs(diffs) => {
                let fields: Vec<String> = diffs
                    .iter()
                    .map(|d| format!("{} trained {} flown {}", d.field, d.trained, d.flown))
                    .collect();
                warnln!(
                    "warning: {} is flown in simulator settings it was not trained in: {}",
                    e.dir.display(),
                    fields.join("; ")
                );
            }
            Training::Unknown(why) => warnln!(
                "note: cannot tell the simulator settings {} was trained in: {why}",
                e.dir.display()
            ),
        }
    }
    if args.json {
        let models = report
            .entries
            .iter()
            .map(entry_json)
            .collect::<anyhow::Result<Vec<_>>>()?;
        let value = serde_json::json!({
            "first_seed": args.seed,
            "forests": args.forests,
            "variation": settings.variation,
            "models": models,
        });
        outln!("{}", serde_json::to_string(&value)?);
    } else {
        print_table(&report.entries, args.seed, args.forests)?;
    }
    Ok(())
}

fn entry_json(e: &Entry) -> anyhow::Result<serde_json::Value> {
    let mut value = serde_json::to_value(&e.report.totals)?;
    if let serde_json::Value::Object(map) = &mut value {
        map.insert("model".into(), e.dir.display().to_string().into());
        let (kind, diffs) = match &e.training {
            Training::Matches => ("match", Vec::new()),
            Training::Differs(d) => ("differ", d.clone()),
            Training::Unknown(_) => ("unknown", Vec::new()),
        };
        map.insert("training_settings".into(), kind.into());
        let diffs: Vec<serde_json::Value> = diffs
            .iter()
            .map(|d| serde_json::json!({"field": d.field, "trained": d.trained, "flown": d.flown}))
            .collect();
        map.insert("settings_differ".into(), diffs.into());
    }
    Ok(value)
}

fn print_table(entries: &[Entry], seed: u64, forests: u64) -> anyhow::Result<()> {
    outln!(
        "{forests} forests, seeds {seed}..{}",
        seed.wrapping_add(forests - 1)
    );
    let width = entries
        .iter()
        .map(|e| e.dir.display().to_string().chars().count())
        .max()
        .unwrap_or(5)
        .max(5);
    outln!(
        "{:<width$}  {:>8}  {:>9}  {:>15}  {:>10}  {:>11}  {:>8}  {:>11}  {}",
        "model",
        "success",
        "reached",
        "mean_distance_m",
        "collisions",
        "left_forest",
        "timeouts",
        "min_clear_m",
        "trained_in"
    );
    for e in entries {
        let t = &e.report.totals;
        let trained = match &e.training {
            Training::Matches => "these settings".to_string(),
            Training::Differs(d) => format!("other settings ({} fields)", d.len()),
            Training::Unknown(_) => "unknown".to_string(),
        };
        outln!(
            "{:<width$}  {:>7.1}%  {:>9}  {:>15.1}  {:>10}  {:>11}  {:>8}  {:>11.3}  {}",
            e.dir.display(),
            100.0 * t.success_rate,
            format!("{}/{}", t.successes, t.forests),
            t.mean_distance_m,
            t.collisions,
            t.left_forest,
            t.timeouts,
            t.min_clearance_m,
            trained
        );
    }
    Ok(())
}
