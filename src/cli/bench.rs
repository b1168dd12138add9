//! `sudav bench`: times the hot paths on built-in inputs and prints a table or one JSON object.
//!
//! Each section (features, renderer, model) is one function that adds its figures to the JSON
//! map and its rows to the table.

use crate::cli::out::outln;
use anyhow::Context;
use serde_json::{Map, Value};
use std::time::Instant;
use sudav::features::{extract_frames, synth, Family, FeatureSpec, Workspace};

/// Arguments of `sudav bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Threads for the multi-threaded figures (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Sections to run, comma-separated: features, render, model (the model section fits
    /// n = 4000 and 8500 exact models on d = 2646 and takes a minute or two).
    #[arg(long, value_delimiter = ',', default_value = "features,render,model")]
    pub sections: Vec<Section>,
    /// Model section at a quarter of the sizes (keys get a `_quick` suffix).
    #[arg(long)]
    pub quick: bool,
}

/// A part of `sudav bench`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Section {
    /// The feature extractor.
    Features,
    /// The simulator's renderer.
    Render,
    /// Kernel ridge fit, selection, update and prediction.
    Model,
}

/// One table row: figure, value, unit.
pub struct Row {
    /// What was measured.
    pub name: String,
    /// The figure.
    pub value: f64,
    /// Its unit.
    pub unit: &'static str,
}

/// Collected figures of all sections.
#[derive(Default)]
pub struct Report {
    /// The JSON object (`--json`).
    pub json: Map<String, Value>,
    /// The table rows.
    pub rows: Vec<Row>,
}

impl Report {
    /// Adds one figure under JSON key `key`, shown in the table as `name`.
    pub fn add(&mut self, key: &str, name: &str, value: f64, unit: &'static str) {
        self.json.insert(key.to_string(), Value::from(value));
        self.rows.push(Row {
            name: name.to_string(),
            value,
            unit,
        });
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        0.0
    } else {
        v[v.len() / 2]
    }
}

/// CPU time of the calling thread, seconds.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write to; the clock id is a constant the OS knows.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0.0;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Median wall-clock and thread-CPU milliseconds per frame of `f` over `passes` passes.
fn time_per_frame<F: FnMut(usize) -> anyhow::Result<()>>(
    frames: usize,
    passes: usize,
    mut f: F,
) -> anyhow::Result<(f64, f64)> {
    let mut wall = Vec::with_capacity(frames * passes);
    let mut cpu = Vec::with_capacity(frames * passes);
    for _ in 0..passes {
        for i in 0..frames {
            let c = thread_cpu_s();
            let t = Instant::now();
            f(i)?;
            wall.push(t.elapsed().as_secs_f64() * 1e3);
            cpu.push((thread_cpu_s() - c) * 1e3);
        }
    }
    Ok((median(wall), median(cpu)))
}

/// The feature extractor: per family, total (single thread), and batch throughput.
pub fn features_section(threads: usize, report: &mut Report) -> anyhow::Result<()> {
    let spec = FeatureSpec::default();
    let frames = synth::forest_frames(16, spec.width, spec.height, 2024);
    let mut ws = Workspace::new(&spec)?;
    let mut out = vec![0.0f32; spec.len()];
    // Warm up caches and the branch predictor.
    for f in &frames {
        ws.extract(f, &mut out)?;
    }
    let passes = 8;
    let mut family = |fam: Family| {
        time_per_frame(frames.len(), passes, |i| {
            Ok(ws.extract_family(&frames[i], fam, &mut out)?)
        })
    };
    let (tensor, _) = family(Family::Tensor)?;
    let (radon, _) = family(Family::Radon)?;
    let (laws, _) = family(Family::Laws)?;
    let (total, total_cpu) = time_per_frame(frames.len(), passes, |i| {
        Ok(ws.extract(&frames[i], &mut out)?)
    })?;
    report.add("tensor_ms", "structure tensor", tensor, "ms/frame");
    report.add("radon_ms", "radon", radon, "ms/frame");
    report.add("laws_ms", "laws", laws, "ms/frame");
    report.add(
        "features_ms",
        "features total (1 thread, median)",
        total,
        "ms/frame",
    );
    report.add(
        "features_cpu_ms",
        "features total, thread CPU time (median)",
        total_cpu,
        "ms/frame",
    );

    let batch: Vec<_> = (0..64).flat_map(|_| frames.iter().cloned()).collect();
    let rate = |pool: &rayon::ThreadPool| -> anyhow::Result<f64> {
        let t = Instant::now();
        pool.install(|| extract_frames(&batch, &spec, &|_| {}))?;
        Ok(batch.len() as f64 / t.elapsed().as_secs_f64())
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("thread pool")?;
    let many = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("thread pool")?;
    rate(&one)?; // warm-up
    rate(&many)?;
    // Alternate the two so that a change in the machine's speed hits both alike.
    let (mut ones, mut manys) = (Vec::new(), Vec::new());
    for _ in 0..5 {
        ones.push(rate(&one)?);
        manys.push(rate(&many)?);
    }
    let (fps_1t, fps_mt) = (median(ones), median(manys));
    report.add(
        "features_fps_1t",
        "features batch, 1 thread",
        fps_1t,
        "frames/s",
    );
    report.add(
        "features_fps_mt",
        &format!("features batch, {threads} threads"),
        fps_mt,
        "frames/s",
    );
    report.add(
        "features_threads",
        "threads for the batch figure",
        threads as f64,
        "",
    );
    Ok(())
}

/// The simulator's renderer: 320 x 240 frames per second on one thread.
pub fn render_section(report: &mut Report) -> anyhow::Result<()> {
    sudav::sim::bench_render_fps(200)?; // warm-up
    let fps = median(
        (0..3)
            .map(|_| sudav::sim::bench_render_fps(2000))
            .collect::<Result<_, _>>()?,
    );
    report.add("render_fps", "render 320x240 (1 thread)", fps, "frames/s");
    Ok(())
}

/// Kernel ridge: exact fit, LOO selection, incremental update, prediction, frame to yaw.
pub fn model_section(threads: usize, quick: bool, report: &mut Report) -> anyhow::Result<()> {
    let figures = sudav::model::bench::run(threads, quick)?;
    for (key, value) in figures {
        let unit = if key.contains("_ms_") { "ms" } else { "s" };
        let v = value.as_f64().unwrap_or(f64::NAN);
        report.add(&key, &key.replace('_', " "), v, unit);
    }
    Ok(())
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
    let mut report = Report::default();
    if args.sections.contains(&Section::Features) {
        features_section(threads, &mut report)?;
    }
    if args.sections.contains(&Section::Render) {
        render_section(&mut report)?;
    }
    if args.sections.contains(&Section::Model) {
        model_section(threads, args.quick, &mut report)?;
    }
    if args.json {
        outln!("{}", Value::Object(report.json));
    } else {
        let width = report.rows.iter().map(|r| r.name.len()).max().unwrap_or(0);
        for r in &report.rows {
            outln!("{:<width$}  {:>10.3} {}", r.name, r.value, r.unit);
        }
    }
    Ok(())
}
