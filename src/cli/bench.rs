//! `sudav bench`: times the hot paths on built-in inputs (`app::bench`) and prints each figure
//! as hyperfine does (mean ± σ, min … max over the runs), or one JSON object.

use crate::cli::out::outln;
use serde_json::{Map, Value};
use sudav::app::bench::{self, Event, Figure, Section};

/// Arguments of `sudav bench`.
#[derive(clap::Args)]
#[command(after_help = "\
Every section runs --warmup times uncounted, then --runs times; each figure is shown as its \
mean ± sample standard deviation and its min … max over the counted runs (a figure is itself \
a median or a rate inside one run, as its label says). With --json each key (`features_ms`, \
`fit_s_4000`, ...: the keys of BENCHMARKS.md) holds an object \
{\"mean\", \"stddev\", \"min\", \"max\", \"runs\", \"unit\"}; `threads` is the thread count of \
the multi-threaded figures.")]
pub struct Args {
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Threads for the multi-threaded figures (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Sections to run, comma-separated: features, render, model (one run of the model section
    /// fits n = 4000 and 8500 exact models on d = 2646 and takes a minute or two).
    #[arg(long, value_delimiter = ',', default_value = "features,render,model")]
    pub sections: Vec<SectionArg>,
    /// Counted runs of each section (default: 5 for features and render, 1 for model).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=10_000))]
    pub runs: Option<u64>,
    /// Uncounted warm-up runs before each section's counted runs (default: 1 for features and
    /// render, 0 for model).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(0..=10_000))]
    pub warmup: Option<u64>,
    /// Model section at a quarter of the sizes (the labels give the sizes used; the JSON keys
    /// keep their full-size names with `_quick` appended).
    #[arg(long)]
    pub quick: bool,
}

/// A part of `sudav bench`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SectionArg {
    /// The feature extractor.
    Features,
    /// The simulator's renderer.
    Render,
    /// Kernel ridge fit, selection, update and prediction.
    Model,
}

impl From<SectionArg> for Section {
    fn from(s: SectionArg) -> Self {
        match s {
            SectionArg::Features => Section::Features,
            SectionArg::Render => Section::Render,
            SectionArg::Model => Section::Model,
        }
    }
}

/// Runs the benchmarks.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = match args.threads {
        Some(0) => anyhow::bail!("invalid --threads: 0 (need at least 1)"),
        Some(n) => n,
        None => std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
    };
    // Each section once, in the order of the three sections.
    let sections: Vec<Section> = [SectionArg::Features, SectionArg::Render, SectionArg::Model]
        .into_iter()
        .filter(|s| args.sections.contains(s))
        .map(Section::from)
        .collect();
    let opts = bench::Options {
        sections,
        threads,
        runs: args.runs.map(|n| n as usize),
        warmup: args.warmup.map(|n| n as usize),
        quick: args.quick,
    };
    // On stderr (indicatif's default), hidden when it is not a terminal.
    let progress = indicatif::ProgressBar::new_spinner();
    progress.set_style(
        indicatif::ProgressStyle::with_template("{spinner} {msg} {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    progress.enable_steady_tick(std::time::Duration::from_millis(120));
    let report = bench::run(&opts, &mut |event| match event {
        Event::Run {
            section,
            index,
            of,
            warmup,
        } => progress.set_message(format!(
            "{}: {} {index}/{of}",
            section.name(),
            if warmup { "warm-up run" } else { "run" }
        )),
    })?;
    progress.finish_and_clear();
    if args.json {
        let mut json = Map::new();
        for f in &report.figures {
            let mut value = serde_json::to_value(f.summary)?;
            if let Value::Object(map) = &mut value {
                map.insert("unit".into(), f.unit.into());
            }
            json.insert(f.key.clone(), value);
        }
        json.insert("threads".into(), report.threads.into());
        outln!("{}", Value::Object(json));
    } else {
        for (i, f) in report.figures.iter().enumerate() {
            if i > 0 {
                outln!("");
            }
            print_figure(f)?;
        }
    }
    Ok(())
}

/// One figure as hyperfine prints a command's time.
fn print_figure(f: &Figure) -> anyhow::Result<()> {
    let s = &f.summary;
    let kind = if f.unit == "s" || f.unit == "ms" || f.unit.starts_with("ms/") {
        "Time"
    } else {
        "Rate"
    };
    let u = f.unit;
    outln!("{}  [{}]", f.label, f.key);
    let head = format!("{kind} (mean ± σ):");
    outln!(
        "  {head:<18}  {:>10} {u} ± {:>9} {u}",
        number(s.mean),
        number(s.stddev)
    );
    outln!(
        "  {:<18}  {:>10} {u} … {:>9} {u}    {} run{}",
        "Range (min … max):",
        number(s.min),
        number(s.max),
        s.runs,
        if s.runs == 1 { "" } else { "s" }
    );
    Ok(())
}

/// Four significant figures or so, never in exponent form.
fn number(v: f64) -> String {
    let a = v.abs();
    if a >= 1000.0 {
        format!("{v:.0}")
    } else if a >= 100.0 {
        format!("{v:.1}")
    } else if a >= 10.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}
