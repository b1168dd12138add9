//! Flying N simulator forests in parallel (`fly --sim`, DAgger's held-out evaluation): each
//! forest from its seed, a policy made for it, and, when asked, the flight saved as a session
//! `DIR/forest-SEED/` with its `metrics.json` and a top-down `plot.png` and `plot.svg` (the
//! SVG with the expert's path beside a policy's, flown again only for the plot).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;

use crate::flight::{NoRecorder, Policy, Recorder};
use crate::image::{INPUT_HEIGHT, INPUT_WIDTH};
use crate::session::{Camera, Pilot, SessionMeta, SessionWriter, Source};
use crate::sim::{self, plot, FlightMetrics, Forest, SimSettings, Totals};
use crate::stop::StopHandle;
use crate::{Error, Result};

/// The session metadata of a simulator flight in the forest of `seed` (the one place the
/// session's camera is made from the simulator's camera settings): the frames are the camera's
/// turned into the features' input.
pub fn sim_session_meta(settings: &SimSettings, seed: u64, pilot: Pilot) -> Result<SessionMeta> {
    let camera = Camera {
        width: INPUT_WIDTH,
        height: INPUT_HEIGHT,
        hfov_deg: settings.camera.view_hfov_deg(),
    };
    let mut meta = SessionMeta::new(Source::Sim, camera, pilot);
    meta.seed = Some(seed);
    meta.vehicle =
        serde_json::to_value(settings).map_err(|e| Error::invalid("settings", e.to_string()))?;
    Ok(meta)
}

/// Where and how the flights are saved.
#[derive(Clone, Debug)]
pub struct Sessions {
    /// The directory holding one `forest-SEED/` session per flight.
    pub dir: PathBuf,
    /// Replace sessions that already exist.
    pub overwrite: bool,
    /// Who flew, for session.json.
    pub pilot: Pilot,
}

/// What to fly.
pub struct Options<'a> {
    /// The simulator settings of every forest.
    pub settings: &'a SimSettings,
    /// The forests' seeds, in the order of the report.
    pub seeds: Vec<u64>,
    /// Render camera frames (off only for pose-only policies such as the expert).
    pub render_frames: bool,
    /// Save each flight as a session, or not.
    pub sessions: Option<Sessions>,
    /// Threads of a pool of its own; `None`: the caller's rayon pool.
    pub threads: Option<usize>,
    /// Keep each forest and flown path in [`Report::kept`] (for plots).
    pub keep_paths: bool,
    /// Ends each flight with a policy once a stop is requested of it (`None`: flights end only
    /// in the simulator).
    pub stop: Option<StopHandle>,
}

/// Makes the policy that flies a forest (`None`: the oracle expert, through
/// [`sim::fly_expert`]).
pub type PolicyFor<'a> = Option<&'a (dyn Fn(&Arc<Forest>) -> Result<Box<dyn Policy>> + Sync)>;

/// What one flight tells the caller (from any of the flying threads).
pub enum Event<'a> {
    /// A forest was flown.
    Flown(&'a FlightMetrics),
}

/// The flights, in the order of [`Options::seeds`].
pub struct Report {
    /// Every flight's metrics.
    pub flights: Vec<FlightMetrics>,
    /// Their totals.
    pub totals: Totals,
    /// With [`Options::keep_paths`]: each forest and its flight.
    pub kept: Vec<(Arc<Forest>, sim::Flight)>,
}

/// Flies every forest of `opts` with the policy `policy` makes (the expert for `None`).
pub fn run(
    opts: &Options<'_>,
    policy: PolicyFor<'_>,
    on_event: &(dyn Fn(Event<'_>) + Sync),
) -> Result<Report> {
    if let Some(s) = &opts.sessions {
        std::fs::create_dir_all(&s.dir).map_err(|e| Error::io(&s.dir, e))?;
    }
    let fly_all = || {
        opts.seeds
            .par_iter()
            .map(|&seed| {
                let (forest, flight) = fly_one(seed, opts, policy)?;
                on_event(Event::Flown(&flight.metrics));
                Ok((forest, flight))
            })
            .collect::<Result<Vec<_>>>()
    };
    let flown = match opts.threads {
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n.max(1))
            .build()
            .map_err(|e| Error::invalid("threads", format!("cannot start the pool: {e}")))?
            .install(fly_all)?,
        None => fly_all()?,
    };
    let flights: Vec<FlightMetrics> = flown.iter().map(|(_, f)| f.metrics.clone()).collect();
    let totals = Totals::of(&flights);
    let kept = if opts.keep_paths { flown } else { Vec::new() };
    Ok(Report {
        flights,
        totals,
        kept,
    })
}

/// Flies the forest of `seed`, saving it as a session when asked.
fn fly_one(
    seed: u64,
    opts: &Options<'_>,
    policy: PolicyFor<'_>,
) -> Result<(Arc<Forest>, sim::Flight)> {
    let settings = opts.settings;
    let mut writer = match &opts.sessions {
        Some(s) => {
            let meta = sim_session_meta(settings, seed, s.pilot.clone())?;
            let sub = s.dir.join(format!("forest-{seed:06}"));
            Some(SessionWriter::create(&sub, meta, s.overwrite)?)
        }
        None => None,
    };
    let recorder: &mut dyn Recorder = match &mut writer {
        Some(w) => w,
        None => &mut NoRecorder,
    };
    let in_forest = |e: Error| Error::InForest {
        seed,
        source: Box::new(e),
    };
    let (forest, flight) = match policy {
        None => sim::fly_expert(seed, settings, recorder, opts.render_frames),
        Some(make) => Forest::generate(seed, settings)
            .map(Arc::new)
            .and_then(|forest| {
                let mut policy = make(&forest)?;
                let flight = sim::fly_until(
                    forest.clone(),
                    settings,
                    policy.as_mut(),
                    recorder,
                    opts.render_frames,
                    opts.stop.as_ref(),
                )?;
                Ok((forest, flight))
            }),
    }
    .map_err(in_forest)?;
    if let Some(w) = &mut writer {
        w.finish(flight.metrics.ending)?;
        let (who, legend) = match &w.meta().pilot {
            Pilot::Model { path } => (format!("model {path}"), "model"),
            Pilot::Expert => ("the expert".to_string(), "expert"),
            Pilot::Human { .. } => ("a person".to_string(), "person"),
        };
        // The expert's own flight is the flown path; a policy's is shown beside the expert's.
        let expert = match policy {
            None => None,
            Some(_) => Some(sim::expert_path(&forest, settings).map_err(in_forest)?),
        };
        save_flight(w.dir(), &forest, &flight, (&who, legend), expert.as_deref())?;
    }
    Ok((forest, flight))
}

/// Writes `metrics.json`, `plot.png` and `plot.svg` into the session directory `sub`.
fn save_flight(
    sub: &Path,
    forest: &Forest,
    flight: &sim::Flight,
    (who, legend): (&str, &str),
    expert_path: Option<&[(f64, f64)]>,
) -> Result<()> {
    let title = sim::plot_title(flight, who);
    let plot = plot::TopDown {
        forest,
        title: &title,
        path: &flight.path,
        pilot: legend,
        failure: flight.failure_point(),
        expert_path,
    };
    plot::write_png(&sub.join("plot.png"), &plot)?;
    plot::write_svg(&sub.join("plot.svg"), &plot)?;
    let json = serde_json::to_string_pretty(&flight.metrics)
        .map_err(|e| Error::invalid("metrics", e.to_string()))?;
    crate::atomic::write(&sub.join("metrics.json"), (json + "\n").as_bytes())
}
