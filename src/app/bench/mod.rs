//! `sudav bench`'s use case: times the hot paths (feature extractor, renderer, kernel ridge) on
//! built-in inputs as hyperfine times a command: warm-up runs that are not counted, then N runs
//! of each section, and for every figure its mean, standard deviation, minimum and maximum over
//! the runs ([`Summary`]).

pub mod stats;

use std::time::Instant;

use crate::features::{extract_frames, synth, Family, FeatureSpec, Workspace};
use crate::{Error, Result};

pub use stats::Summary;

/// A part of `sudav bench`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Section {
    /// The feature extractor.
    Features,
    /// The simulator's renderer.
    Render,
    /// Kernel ridge fit, selection, update and prediction.
    Model,
}

impl Section {
    /// The section's name on the command line and in events.
    pub fn name(self) -> &'static str {
        match self {
            Section::Features => "features",
            Section::Render => "render",
            Section::Model => "model",
        }
    }

    /// Runs counted when none are asked for: 5 for the fast sections, 1 for the model section
    /// (one run fits n = 4000 and 8500 exact models and takes a minute or two).
    pub fn default_runs(self) -> usize {
        match self {
            Section::Features | Section::Render => 5,
            Section::Model => 1,
        }
    }

    /// Warm-up runs when none are asked for: 1, and 0 for the model section (its run is long
    /// enough to warm itself).
    pub fn default_warmup(self) -> usize {
        match self {
            Section::Features | Section::Render => 1,
            Section::Model => 0,
        }
    }
}

/// What to time.
#[derive(Clone, Debug)]
pub struct Options {
    /// The sections, in this order.
    pub sections: Vec<Section>,
    /// Threads for the multi-threaded figures (at least 1).
    pub threads: usize,
    /// Counted runs of every section (`None`: [`Section::default_runs`]).
    pub runs: Option<usize>,
    /// Warm-up runs of every section, not counted (`None`: [`Section::default_warmup`]).
    pub warmup: Option<usize>,
    /// The model section at a quarter of its sizes.
    pub quick: bool,
}

/// What the benchmark tells the caller while it runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Event {
    /// A run of `section` starts: `index` of `of` (from 1), a warm-up run or a counted one.
    Run {
        /// The section.
        section: Section,
        /// Which run, from 1 (warm-up and counted runs are numbered apart).
        index: usize,
        /// How many runs of this kind.
        of: usize,
        /// A warm-up run (not counted).
        warmup: bool,
    },
}

/// One figure over the counted runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// The JSON key (`features_ms`, `fit_s_4000`; the meaning of the keys of BENCHMARKS.md).
    pub key: String,
    /// What was measured, for the table.
    pub label: String,
    /// Its unit (`ms/frame`, `frames/s`, `s`, `ms`).
    pub unit: &'static str,
    /// Mean, standard deviation, range over the runs.
    pub summary: Summary,
}

/// The figures of all sections, in the order they were taken.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// Every figure.
    pub figures: Vec<Figure>,
    /// Threads of the multi-threaded figures.
    pub threads: usize,
}

/// One figure of one run.
#[derive(Clone, Debug, PartialEq)]
struct Sample {
    key: String,
    label: String,
    unit: &'static str,
    value: f64,
}

impl Sample {
    fn new(key: &str, label: &str, unit: &'static str, value: f64) -> Self {
        Sample {
            key: key.to_string(),
            label: label.to_string(),
            unit,
            value,
        }
    }
}

/// Runs the benchmarks of `opts`, telling `on_event` which run starts.
pub fn run(opts: &Options, on_event: &mut dyn FnMut(Event)) -> Result<Report> {
    run_with(opts, on_event, &mut |section| run_section(section, opts))
}

/// [`run`] with the runs of a section made by `one_run` (the tests' stand-in for the timings).
fn run_with(
    opts: &Options,
    on_event: &mut dyn FnMut(Event),
    one_run: &mut dyn FnMut(Section) -> Result<Vec<Sample>>,
) -> Result<Report> {
    if opts.threads == 0 {
        return Err(Error::invalid("threads", "0 (need at least 1)"));
    }
    if opts.runs == Some(0) {
        return Err(Error::invalid("runs", "0 (need at least 1)"));
    }
    let mut figures = Vec::new();
    for &section in &opts.sections {
        let warmup = opts.warmup.unwrap_or(section.default_warmup());
        let runs = opts.runs.unwrap_or(section.default_runs());
        for index in 1..=warmup {
            on_event(Event::Run {
                section,
                index,
                of: warmup,
                warmup: true,
            });
            one_run(section)?;
        }
        let mut per_run = Vec::with_capacity(runs);
        for index in 1..=runs {
            on_event(Event::Run {
                section,
                index,
                of: runs,
                warmup: false,
            });
            per_run.push(one_run(section)?);
        }
        figures.extend(gather(&per_run)?);
    }
    Ok(Report {
        figures,
        threads: opts.threads,
    })
}

/// The figures of the runs of one section, each summarised over the runs (every run yields the
/// same keys in the same order).
fn gather(per_run: &[Vec<Sample>]) -> Result<Vec<Figure>> {
    let Some(first) = per_run.first() else {
        return Ok(Vec::new());
    };
    first
        .iter()
        .enumerate()
        .map(|(i, sample)| {
            let values: Vec<f64> = per_run
                .iter()
                .map(|run| run.get(i).map_or(f64::NAN, |s| s.value))
                .collect();
            let summary = Summary::of(&values)
                .ok_or_else(|| Error::invalid(&sample.key, "a run gave no finite value"))?;
            Ok(Figure {
                key: sample.key.clone(),
                label: sample.label.clone(),
                unit: sample.unit,
                summary,
            })
        })
        .collect()
}

fn run_section(section: Section, opts: &Options) -> Result<Vec<Sample>> {
    match section {
        Section::Features => features(opts.threads),
        Section::Render => render(),
        Section::Model => Ok(crate::model::bench::run(opts.threads, opts.quick)?
            .into_iter()
            .map(|t| Sample {
                key: t.key,
                label: t.label,
                unit: t.unit,
                value: t.value,
            })
            .collect()),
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
fn time_per_frame<F: FnMut(usize) -> Result<()>>(
    frames: usize,
    passes: usize,
    mut f: F,
) -> Result<(f64, f64)> {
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
    Ok((stats::median(wall), stats::median(cpu)))
}

fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::invalid("threads", format!("cannot start the pool: {e}")))
}

/// One run of the feature extractor: per family, total (single thread), and batch throughput.
fn features(threads: usize) -> Result<Vec<Sample>> {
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
            ws.extract_family(&frames[i], fam, &mut out)
        })
    };
    let (tensor, _) = family(Family::Tensor)?;
    let (radon, _) = family(Family::Radon)?;
    let (laws, _) = family(Family::Laws)?;
    let (total, total_cpu) =
        time_per_frame(frames.len(), passes, |i| ws.extract(&frames[i], &mut out))?;

    let batch: Vec<_> = (0..64).flat_map(|_| frames.iter().cloned()).collect();
    let rate = |pool: &rayon::ThreadPool| -> Result<f64> {
        let t = Instant::now();
        pool.install(|| extract_frames(&batch, &spec, &|_| {}))?;
        Ok(batch.len() as f64 / t.elapsed().as_secs_f64())
    };
    let (one, many) = (pool(1)?, pool(threads)?);
    // Alternate the two so that a change in the machine's speed hits both alike.
    let (mut ones, mut manys) = (Vec::new(), Vec::new());
    for _ in 0..5 {
        ones.push(rate(&one)?);
        manys.push(rate(&many)?);
    }
    let per_frame = "ms/frame";
    Ok(vec![
        Sample::new("tensor_ms", "structure tensor (median)", per_frame, tensor),
        Sample::new("radon_ms", "radon (median)", per_frame, radon),
        Sample::new("laws_ms", "laws (median)", per_frame, laws),
        Sample::new(
            "features_ms",
            "features total (1 thread, median)",
            per_frame,
            total,
        ),
        Sample::new(
            "features_cpu_ms",
            "features total, thread CPU time (median)",
            per_frame,
            total_cpu,
        ),
        Sample::new(
            "features_fps_1t",
            "features batch, 1 thread (median of 5)",
            "frames/s",
            stats::median(ones),
        ),
        Sample::new(
            "features_fps_mt",
            &format!("features batch, {threads} threads (median of 5)"),
            "frames/s",
            stats::median(manys),
        ),
    ])
}

/// One run of the simulator's frames per second on one thread (render, then the features'
/// input), for the default camera (the drone's 640 x 360 pinhole at 81 degrees), its published
/// lens, and the old 320 x 240 pinhole at 92 degrees.
fn render() -> Result<Vec<Sample>> {
    use crate::sim::{settings::CameraSettings, Lens};
    let cameras = [
        (
            "render_fps",
            "frame 640x360 pinhole",
            CameraSettings::default(),
        ),
        (
            "render_fps_lens",
            "frame 640x360 drone lens",
            CameraSettings {
                lens: Lens::ArdroneFront,
                ..CameraSettings::default()
            },
        ),
        (
            "render_fps_320",
            "frame 320x240 pinhole",
            CameraSettings::pinhole_92(),
        ),
    ];
    let mut out = Vec::new();
    for (key, label, camera) in cameras {
        let fps = stats::median(
            (0..3)
                .map(|_| crate::sim::bench_render_fps(2000, &camera))
                .collect::<Result<_>>()?,
        );
        out.push(Sample::new(
            key,
            &format!("{label} (1 thread, median of 3 x 2000 frames)"),
            "frames/s",
            fps,
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_of(values: &[(&str, f64)]) -> Vec<Sample> {
        values
            .iter()
            .map(|&(k, v)| Sample::new(k, k, "s", v))
            .collect()
    }

    #[test]
    fn gather_summarises_each_key_over_the_runs() {
        let runs = vec![
            run_of(&[("a", 1.0), ("b", 10.0)]),
            run_of(&[("a", 2.0), ("b", 30.0)]),
            run_of(&[("a", 3.0), ("b", 20.0)]),
        ];
        let figures = gather(&runs).unwrap();
        assert_eq!(figures.len(), 2);
        assert_eq!(figures[0].key, "a");
        assert_eq!(figures[0].summary.mean, 2.0);
        assert_eq!(figures[0].summary.stddev, 1.0);
        assert_eq!(
            (figures[1].summary.min, figures[1].summary.max),
            (10.0, 30.0)
        );
        assert_eq!(figures[1].summary.mean, 20.0);
        assert_eq!(figures[1].summary.stddev, 10.0);
        assert_eq!(figures[1].summary.runs, 3);
    }

    #[test]
    fn zero_runs_or_threads_are_refused_by_name() {
        let opts = Options {
            sections: vec![Section::Render],
            threads: 1,
            runs: Some(0),
            warmup: None,
            quick: false,
        };
        let err = run(&opts, &mut |_| {}).unwrap_err().to_string();
        assert!(err.contains("runs"), "{err}");
        let opts = Options {
            threads: 0,
            runs: None,
            ..opts
        };
        let err = run(&opts, &mut |_| {}).unwrap_err().to_string();
        assert!(err.contains("threads"), "{err}");
    }

    #[test]
    fn warm_up_runs_come_first_and_are_not_counted() {
        let opts = Options {
            sections: vec![Section::Render, Section::Features],
            threads: 1,
            runs: Some(2),
            warmup: Some(1),
            quick: false,
        };
        let mut events = Vec::new();
        // Run k (from 1, warm-ups included) of a section yields k: a counted warm-up would
        // show in the mean and the minimum.
        let mut calls = 0.0;
        let mut fake = |section: Section| {
            calls += 1.0;
            Ok(run_of(&[(section.name(), calls)]))
        };
        let report = run_with(&opts, &mut |e| events.push(e), &mut fake).unwrap();
        let kinds: Vec<(Section, usize, usize, bool)> = events
            .iter()
            .map(
                |&Event::Run {
                     section,
                     index,
                     of,
                     warmup,
                 }| (section, index, of, warmup),
            )
            .collect();
        use Section::{Features, Render};
        assert_eq!(
            kinds,
            vec![
                (Render, 1, 1, true),
                (Render, 1, 2, false),
                (Render, 2, 2, false),
                (Features, 1, 1, true),
                (Features, 1, 2, false),
                (Features, 2, 2, false),
            ]
        );
        let keys: Vec<&str> = report.figures.iter().map(|f| f.key.as_str()).collect();
        assert_eq!(keys, vec!["render", "features"]);
        let render = &report.figures[0].summary;
        assert_eq!(
            (render.min, render.max, render.mean, render.runs),
            (2.0, 3.0, 2.5, 2)
        );
        let features = &report.figures[1].summary;
        assert_eq!((features.min, features.max, features.runs), (5.0, 6.0, 2));
    }

    #[test]
    fn defaults_give_the_model_section_one_run_without_warm_up() {
        let opts = Options {
            sections: vec![Section::Model, Section::Render],
            threads: 1,
            runs: None,
            warmup: None,
            quick: true,
        };
        let mut events = Vec::new();
        let mut fake = |section: Section| Ok(run_of(&[(section.name(), 1.0)]));
        run_with(&opts, &mut |e| events.push(e), &mut fake).unwrap();
        let count = |s: Section, w: bool| {
            events
                .iter()
                .filter(
                    |&&Event::Run {
                         section, warmup, ..
                     }| section == s && warmup == w,
                )
                .count()
        };
        assert_eq!(
            (count(Section::Model, true), count(Section::Model, false)),
            (0, 1)
        );
        assert_eq!(
            (count(Section::Render, true), count(Section::Render, false)),
            (1, 5)
        );
    }
}
