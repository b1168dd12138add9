//! The guided DAgger loop, in the simulator or on an AR.Drone 2.0: a person flies and relabels.
//!
//! Iteration 0: the person flies each training forest (on a drone: one flight; as `sudav
//! record` does, the command is each frame's label) and a joint policy is fitted to those
//! labels ([`Design::Joint`]). Each further iteration: the current model flies the training
//! forests (on a drone: one flight from take-off to landing, as `sudav fly --drone` flies), the
//! person relabels the frames of each flight (labels appended to its `labels.csv`), the model is
//! updated with the new labels at the frames' headings ([`ComposedPolicy::update_joint`]; on a
//! drone the navdata heading from the flight's first frame) and saved as `iter-K/model`, and the
//! iteration's row joins `report.json`.
//!
//! Every step leaves a file that says it is done, so [`run`] on a directory that holds part of a
//! run continues at the first step not done: a session directory with its `session.json` (a
//! flight killed midway is kept as it is; one that recorded no frame is flown again),
//! `iter-K/NAME.relabelled` (relabelling was left by the person; a killed relabelling opens again
//! at the first unlabelled frame), `iter-K/model`, and the row in `report.json`. Nothing recorded
//! is removed.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::app::dagger::{self, DaggerOptions};
use crate::app::drone_flight::{self, ModelPilot};
use crate::app::fly_forests::{self, sim_session_meta, Sessions};
use crate::app::headings::{session_distance_m, session_headings};
use crate::app::policy_fit::{self, Design};
use crate::features::{FeatureSpec, Workspace};
use crate::flight::{Ending, Policy, Recorder, Vehicle};
use crate::policy::{ComposedPolicy, HeadingHold, ModelPolicy};
use crate::session::{Pilot, Session, SessionWriter};
use crate::sim::{Forest, SimSettings, SimVehicle};
use crate::{Error, Result};

/// A label this far from the command the model flew counts as changed.
pub const CHANGED: f32 = 0.05;

/// Everything the guided loop needs to know (saved as `options.json`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct GuidedOptions {
    /// Iterations after the person's own flights (iteration 0).
    pub iterations: usize,
    /// Training forests flown each iteration (seeds `seed ..`).
    pub train_forests: usize,
    /// The first seed.
    pub seed: u64,
    /// Keep every k-th labelled frame for training.
    pub keep_every: usize,
    /// Nystroem landmarks of the model; `None`: exact fit.
    pub landmarks: Option<usize>,
    /// Fixed ridge; `None`: leave-one-out selection.
    pub lambda: Option<f64>,
    /// Multiple of the median-heuristic kernel width.
    pub gamma_scale: f64,
    /// The heading hold the joint policy flies with.
    pub hold: HeadingHold,
    /// The policy's avoidance prediction is flown times this ([`ComposedPolicy::avoid_gain`]);
    /// runs saved before the option flew 1.
    #[serde(default = "crate::policy::composed::unit_gain")]
    pub avoid_gain: f64,
    /// Simulator settings.
    pub sim: SimSettings,
    /// Feature spec of the model.
    pub spec: FeatureSpec,
    /// Threads of the fit (0: all cores).
    pub threads: usize,
    /// The person's input device (`keyboard`, `joystick`), for session.json.
    pub device: String,
    /// Flown on an AR.Drone 2.0 (one flight per iteration) instead of the simulator.
    #[serde(default)]
    pub drone: bool,
}

impl Default for GuidedOptions {
    fn default() -> Self {
        let d = DaggerOptions::default();
        GuidedOptions {
            iterations: 3,
            train_forests: 2,
            seed: d.seed,
            keep_every: d.keep_every,
            landmarks: d.landmarks,
            lambda: Some(dagger::JOINT_LAMBDA),
            gamma_scale: d.gamma_scale,
            hold: HeadingHold::towards_zero(2.0),
            avoid_gain: dagger::JOINT_AVOID_GAIN,
            sim: d.sim,
            spec: d.spec,
            threads: 0,
            device: "keyboard".into(),
            drone: false,
        }
    }
}

impl GuidedOptions {
    /// The unattended loop's options with these fit settings (for [`dagger::fit_options`]).
    fn as_dagger(&self) -> DaggerOptions {
        DaggerOptions {
            iterations: self.iterations,
            train_forests: self.train_forests,
            seed: self.seed,
            keep_every: self.keep_every,
            landmarks: self.landmarks,
            sim: self.sim.clone(),
            spec: self.spec.clone(),
            threads: self.threads,
            hold: Some(self.hold),
            lambda: self.lambda,
            gamma_scale: self.gamma_scale,
            avoid_gain: self.avoid_gain,
            ..DaggerOptions::default()
        }
    }
}

/// The person at the terminal: flies a forest and relabels a flight (the CLI's terminal UIs).
pub trait Person {
    /// Flies `vehicle` until the flight ends, each frame and command going to `recorder`
    /// (the session, where the command is the frame's label); returns how it ended and the frames.
    fn fly(
        &mut self,
        vehicle: &mut dyn Vehicle,
        recorder: &mut dyn Recorder,
    ) -> Result<(Ending, usize)>;
    /// Relabels `session` beside `model`'s commands, appending to its `labels.csv`; returns when
    /// the person is done with it.
    fn relabel(&mut self, session: &Session, model: &ComposedPolicy) -> Result<()>;
    /// Flies the drone once as `flight` says (its `output` is the session): `model` steers, or
    /// with `None` the person does (their yaw labels each frame). `Err` only when nothing
    /// flew; a flight that failed after take-off returns its report (the session is saved).
    fn fly_drone(
        &mut self,
        flight: &drone_flight::Options,
        model: Option<&mut ModelPilot>,
    ) -> Result<drone_flight::Report>;
}

/// One iteration of the guided loop.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct GuidedRow {
    /// Iteration; 0 is the person's own flights.
    pub iteration: usize,
    /// Frames flown this iteration.
    pub frames: usize,
    /// Frames of this iteration's flights that have a label.
    pub labels: usize,
    /// Labels more than [`CHANGED`] from the command flown (0 at iteration 0).
    pub changed: usize,
    /// Labelled frames added to the model (every `keep_every`-th).
    pub trained: usize,
    /// Distance flown along the forests, metres (all flights).
    pub distance_m: f64,
    /// Flights that ended in a collision.
    pub collisions: usize,
    /// Flights of the model the person ended (landed) before anything else did.
    #[serde(default)]
    pub interventions: usize,
    /// Wall time of the iteration, seconds (of the last process, on a resumed iteration).
    pub seconds: f64,
}

/// The run's report: one row per finished iteration (`report.json`).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct GuidedReport {
    /// Format tag, `sudav-guided-report/1`.
    pub format: String,
    /// One row per finished iteration.
    pub iterations: Vec<GuidedRow>,
}

/// What the loop tells its caller as it goes.
pub enum Event<'a> {
    /// A step started.
    Phase {
        /// The iteration.
        iteration: usize,
        /// What it is doing.
        what: String,
    },
    /// An iteration finished (or was found finished on a resume).
    Iteration(&'a GuidedRow),
}

const OPTIONS_FILE: &str = "options.json";
const REPORT_FILE: &str = "report.json";
const REPORT_FORMAT: &str = "sudav-guided-report/1";

/// The options saved in `out`, `None` when it holds no run.
pub fn saved_options(out: &Path) -> Result<Option<GuidedOptions>> {
    let path = out.join(OPTIONS_FILE);
    if !path.exists() {
        return Ok(None);
    }
    read_json(&path).map(Some)
}

/// Whether `out` holds (part of) a run.
pub fn holds_run(out: &Path) -> bool {
    out.join(OPTIONS_FILE).exists() || out.join(REPORT_FILE).exists() || out.join("iter-0").exists()
}

/// Removes what a run wrote in `out` (what [`dagger::clear`] removes), leaving anything else.
pub fn clear(out: &Path) -> Result<()> {
    dagger::clear(out)
}

/// The session directory of the flight of forest `seed` in iteration `k`.
pub fn session_dir(out: &Path, k: usize, seed: u64) -> PathBuf {
    out.join(format!("iter-{k}")).join(flight_name(Some(seed)))
}

/// The session directory of iteration `k`'s drone flight.
pub fn drone_session_dir(out: &Path, k: usize) -> PathBuf {
    out.join(format!("iter-{k}")).join(flight_name(None))
}

/// `forest-SEED` for a simulator flight, `flight` for the drone's one flight.
fn flight_name(seed: Option<u64>) -> String {
    match seed {
        Some(seed) => format!("forest-{seed:06}"),
        None => "flight".into(),
    }
}

/// One flight of an iteration: a simulator forest, or the drone's flight.
#[derive(Clone, Copy)]
enum Flight<'a> {
    Forest(u64),
    Drone(&'a drone_flight::Options),
}

impl Flight<'_> {
    /// The forest's seed (`None` on the drone).
    fn seed(self) -> Option<u64> {
        match self {
            Flight::Forest(seed) => Some(seed),
            Flight::Drone(_) => None,
        }
    }

    /// What is flown, for the progress events.
    fn what(self) -> String {
        match self {
            Flight::Forest(seed) => format!("forest {seed}"),
            Flight::Drone(_) => "the drone".into(),
        }
    }
}

/// Runs (or, on a directory holding part of a run with the same options, continues) the loop
/// under `out`, the person flying and relabelling through `person`; `drone` is the drone flight
/// of a run with [`GuidedOptions::drone`] (its `output` is set per flight).
pub fn run(
    opts: &GuidedOptions,
    out: &Path,
    person: &mut dyn Person,
    drone: Option<&drone_flight::Options>,
    on_event: &mut dyn FnMut(Event),
) -> Result<GuidedReport> {
    if opts.drone != drone.is_some() {
        return Err(Error::invalid(
            "guided run",
            if opts.drone {
                "a drone run needs the drone's flight settings"
            } else {
                "a simulator run takes no drone flight settings"
            },
        ));
    }
    opts.sim.validate()?;
    opts.spec.validate()?;
    if opts.train_forests == 0 || opts.keep_every == 0 {
        return Err(Error::invalid(
            "options",
            "need at least one training forest and keep_every >= 1",
        ));
    }
    let gain = opts.hold.gain_per_rad;
    if !(gain.is_finite() && gain > 0.0) {
        return Err(Error::invalid(
            "hold",
            "the guided loop fits a joint policy, which needs a heading-hold gain > 0",
        ));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    match saved_options(out)? {
        Some(saved) if saved.drone != opts.drone => {
            return Err(Error::invalid(
                "output directory",
                format!(
                    "{} holds a guided run {}: resume it there",
                    out.display(),
                    if saved.drone {
                        "on a drone (--drone)"
                    } else {
                        "in the simulator (--sim)"
                    }
                ),
            ))
        }
        Some(saved) if saved.iterations != opts.iterations || saved.device != opts.device => {
            let mut same = saved.clone();
            same.iterations = opts.iterations;
            same.device = opts.device.clone();
            if &same != opts {
                return Err(options_differ(out));
            }
            write_json(&out.join(OPTIONS_FILE), opts)?;
        }
        Some(saved) if &saved != opts => return Err(options_differ(out)),
        Some(_) => {}
        None => write_json(&out.join(OPTIONS_FILE), opts)?,
    }
    let report_path = out.join(REPORT_FILE);
    let mut report: GuidedReport = if report_path.exists() {
        read_json(&report_path)?
    } else {
        GuidedReport {
            format: REPORT_FORMAT.into(),
            iterations: Vec::new(),
        }
    };
    for row in &report.iterations {
        on_event(Event::Iteration(row));
    }
    // The flights of each iteration: a forest each in the simulator, one drone flight.
    let flights: Vec<Flight> = match drone {
        Some(d) => vec![Flight::Drone(d)],
        None => (0..opts.train_forests as u64)
            .map(|i| Flight::Forest(opts.seed + i))
            .collect(),
    };
    let mut model: Option<ComposedPolicy> = None;
    for k in 0..=opts.iterations {
        let iter_dir = out.join(format!("iter-{k}"));
        let model_dir = iter_dir.join("model");
        if k < report.iterations.len() && model_dir.exists() {
            model = None; // loaded when a later iteration needs it
            continue;
        }
        let previous = match (k, model.take()) {
            (0, _) => None,
            (_, Some(m)) => Some(m),
            (_, None) => Some(ComposedPolicy::load(
                &out.join(format!("iter-{}", k - 1)).join("model"),
            )?),
        };
        let t0 = Instant::now();
        std::fs::create_dir_all(&iter_dir).map_err(|e| Error::io(&iter_dir, e))?;
        for &flight in &flights {
            let dir = iter_dir.join(flight_name(flight.seed()));
            if needs_flight(&dir)? {
                on_event(Event::Phase {
                    iteration: k,
                    what: match previous {
                        None => format!("you fly {}", flight.what()),
                        Some(_) => format!("the model flies {}", flight.what()),
                    },
                });
                match (flight, &previous) {
                    (Flight::Forest(seed), None) => person_flight(opts, seed, &dir, person)?,
                    (Flight::Forest(seed), Some(m)) => model_flight(opts, seed, &iter_dir, m, k)?,
                    (Flight::Drone(d), previous) => {
                        drone_flight_into(d, &dir, out, k, previous.as_ref(), person)?
                    }
                }
            }
            let Some(m) = &previous else { continue };
            let done = iter_dir.join(format!("{}.relabelled", flight_name(flight.seed())));
            if !done.exists() {
                on_event(Event::Phase {
                    iteration: k,
                    what: match flight {
                        Flight::Forest(seed) => format!("you relabel the flight of forest {seed}"),
                        Flight::Drone(_) => "you relabel the drone's flight".into(),
                    },
                });
                person.relabel(&Session::open(&dir)?, m)?;
                crate::atomic::write(&done, b"")?;
            }
        }
        let mut row = GuidedRow {
            iteration: k,
            frames: 0,
            labels: 0,
            changed: 0,
            trained: 0,
            distance_m: 0.0,
            collisions: 0,
            interventions: 0,
            seconds: 0.0,
        };
        let mut ws = Workspace::new(&opts.spec)?;
        let mut buffer = vec![0.0f32; opts.spec.len()];
        let (mut x, mut y, mut h) = (Vec::new(), Vec::new(), Vec::new());
        for &flight in &flights {
            let session = Session::open(iter_dir.join(flight_name(flight.seed())))?;
            let headings = session_headings(&session)?;
            let flown = session.flown();
            row.frames += flown.len();
            row.distance_m += session_distance_m(&session)?.unwrap_or(0.0);
            match session.meta.ending {
                Some(Ending::Collision) => row.collisions += 1,
                Some(Ending::Stopped) if k > 0 => row.interventions += 1,
                _ => {}
            }
            for (&i, label) in session.labels() {
                row.labels += 1;
                if k > 0
                    && flown
                        .get(i)
                        .is_some_and(|r| (r.yaw_flown - label.yaw).abs() > CHANGED)
                {
                    row.changed += 1;
                }
                if i % opts.keep_every != 0 {
                    continue;
                }
                ws.extract(&session.load_frame(i)?, &mut buffer)?;
                x.extend_from_slice(&buffer);
                y.push(f64::from(label.yaw));
                h.push(headings.get(i).copied().flatten());
            }
        }
        row.trained = y.len();
        let fitted = if model_dir.exists() {
            ComposedPolicy::load(&model_dir)?
        } else {
            on_event(Event::Phase {
                iteration: k,
                what: if k == 0 {
                    "fitting"
                } else {
                    "updating the model"
                }
                .into(),
            });
            let mut policy = match previous {
                None => {
                    if y.is_empty() {
                        return Err(Error::invalid(
                            "iteration 0",
                            format!(
                                "the flights in {} hold no labelled frame to fit a model to \
                                 (one frame in {} is kept): remove their session directories \
                                 and --resume to fly them again",
                                out.join("iter-0").display(),
                                opts.keep_every
                            ),
                        ));
                    }
                    let fit_opts = dagger::fit_options(&opts.as_dagger(), 0);
                    let (mut p, _) = policy_fit::fit(
                        Design::Joint(opts.hold),
                        &x,
                        opts.spec.len(),
                        &y,
                        &h,
                        None,
                        &fit_opts,
                    )?;
                    policy_fit::set_provenance(&mut p, Some(0), &[]);
                    p.avoid_gain = opts.avoid_gain;
                    p
                }
                Some(mut p) => {
                    if !y.is_empty() {
                        p.update_joint(&x, &y, &h, None, crate::model::par_for(opts.threads))?;
                    }
                    Arc::make_mut(&mut p.avoid).provenance.dagger_iteration = Some(k as u32);
                    p
                }
            };
            if !opts.drone {
                policy_fit::set_sim_settings(&mut policy, &opts.sim)?;
            }
            policy.save(&model_dir)?;
            policy
        };
        row.seconds = t0.elapsed().as_secs_f64();
        on_event(Event::Iteration(&row));
        report.iterations.truncate(k);
        report.iterations.push(row);
        write_json(&report_path, &report)?;
        model = Some(fitted);
    }
    Ok(report)
}

/// Whether the flight of session `dir` is still to be flown: no `session.json`, or a session
/// that recorded no frame (nothing to keep: a drone that never got off the ground).
fn needs_flight(dir: &Path) -> Result<bool> {
    if !dir.join("session.json").exists() {
        return Ok(true);
    }
    Ok(Session::open(dir)?.frame_count() == 0)
}

/// One drone flight into the session `dir`: the person's (iteration 0) or `model`'s, loaded
/// from `iter-(k-1)/model`. A flight that failed after take-off is an error once its session
/// is saved (the drone's state needs the person's eyes before the loop goes on).
fn drone_flight_into(
    flight: &drone_flight::Options,
    dir: &Path,
    out: &Path,
    k: usize,
    model: Option<&ComposedPolicy>,
    person: &mut dyn Person,
) -> Result<()> {
    let mut opts = flight.clone();
    opts.output = Some(dir.to_path_buf());
    // needs_flight: no session there, or one without a frame.
    opts.overwrite = true;
    let report = match model {
        None => person.fly_drone(&opts, None)?,
        Some(m) => {
            let path = out.join(format!("iter-{}", k - 1)).join("model");
            let mut pilot = ModelPilot::new(path, m.clone())?;
            opts.config.frame_size = pilot.frame_size();
            person.fly_drone(&opts, Some(&mut pilot))?
        }
    };
    if let Some(f) = report.failure {
        return Err(Error::invalid(
            "drone flight",
            format!(
                "iteration {k}: the flight failed ({:?}: {}); its session {} is kept and \
                 --resume goes on from it",
                f.phase,
                f.error,
                dir.display()
            ),
        ));
    }
    Ok(())
}

/// The person flies the forest of `seed` into the session `dir`.
fn person_flight(
    opts: &GuidedOptions,
    seed: u64,
    dir: &Path,
    person: &mut dyn Person,
) -> Result<()> {
    let pilot = Pilot::Human {
        device: Some(opts.device.clone()),
    };
    let meta = sim_session_meta(&opts.sim, seed, pilot)?;
    // No session.json: whatever is there was never a session (a flight killed before its
    // first write), so it is replaced.
    let mut writer = SessionWriter::create(dir, meta, true)?;
    let forest = Arc::new(Forest::generate(seed, &opts.sim)?);
    let mut vehicle = SimVehicle::new(forest, &opts.sim)?;
    let (ending, _) = person.fly(&mut vehicle, &mut writer)?;
    writer.finish(Some(ending))
}

/// The model flies the forest of `seed`, saved as a session under `iter_dir`.
fn model_flight(
    opts: &GuidedOptions,
    seed: u64,
    iter_dir: &Path,
    model: &ComposedPolicy,
    k: usize,
) -> Result<()> {
    let flights = fly_forests::Options {
        settings: &opts.sim,
        seeds: vec![seed],
        render_frames: true,
        sessions: Some(Sessions {
            dir: iter_dir.to_path_buf(),
            overwrite: true,
            pilot: Pilot::Model {
                path: format!("iter-{}/model", k - 1),
            },
        }),
        threads: None,
        keep_paths: false,
        stop: None,
    };
    let policy = |_: &Arc<Forest>| -> Result<Box<dyn Policy>> {
        Ok(Box::new(ModelPolicy::with_spec(model.clone(), &opts.spec)?))
    };
    fly_forests::run(&flights, Some(&policy), &|_| {})?;
    Ok(())
}

fn options_differ(out: &Path) -> Error {
    Error::invalid(
        "output directory",
        format!(
            "{} holds a guided run with other options (only --iterations may change on \
             --resume): resume it without them, or start over with --overwrite",
            out.display()
        ),
    )
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text =
        serde_json::to_string_pretty(value).map_err(|e| Error::invalid("report", e.to_string()))?;
    crate::atomic::write(path, (text + "\n").as_bytes())
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::parse(path, e.line(), e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::LabelWriter;

    /// A scripted person: flies a gentle right turn for `frames` frames, or fails after
    /// `fail_flight_at` of them; labels the first `labels` frames of a flight -0.3 each,
    /// failing after `fail_relabel_at` new labels.
    struct Scripted {
        frames: usize,
        fail_flight_at: Option<usize>,
        labels: usize,
        fail_relabel_at: Option<usize>,
        flights: usize,
        relabels: usize,
    }

    impl Person for Scripted {
        fn fly(
            &mut self,
            vehicle: &mut dyn Vehicle,
            recorder: &mut dyn Recorder,
        ) -> Result<(Ending, usize)> {
            self.flights += 1;
            for i in 0..self.frames {
                if Some(i) == self.fail_flight_at {
                    return Err(Error::Terminal("killed mid-flight".into()));
                }
                let obs = vehicle.observe()?;
                recorder.record(&obs, 0.1)?;
                if let crate::flight::Step::Done(e) = vehicle.command(0.1)? {
                    return Ok((e, i + 1));
                }
            }
            Ok((Ending::Stopped, self.frames))
        }

        fn relabel(&mut self, session: &Session, _: &ComposedPolicy) -> Result<()> {
            self.relabels += 1;
            let mut w = LabelWriter::open(session.dir())?;
            let mut added = 0;
            for i in 0..self.labels.min(session.frame_count()) {
                if session.labels().contains_key(&i) {
                    continue;
                }
                if Some(added) == self.fail_relabel_at {
                    return Err(Error::Terminal("killed mid-relabel".into()));
                }
                w.append(i, -0.3, "human")?;
                added += 1;
            }
            w.sync()
        }

        fn fly_drone(
            &mut self,
            _: &drone_flight::Options,
            _: Option<&mut ModelPilot>,
        ) -> Result<drone_flight::Report> {
            Err(Error::Terminal("no drone here".into()))
        }
    }

    #[test]
    fn a_run_interrupted_in_the_flight_and_the_relabelling_resumes_and_keeps_everything() {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("run");
        let mut opts = GuidedOptions {
            iterations: 1,
            train_forests: 1,
            seed: 3,
            landmarks: Some(30),
            ..GuidedOptions::default()
        };
        opts.sim.forest.length_m = 22.0;
        opts.sim.forest.trunks = 110;
        let mut person = Scripted {
            frames: 40,
            fail_flight_at: Some(30),
            labels: 12,
            fail_relabel_at: Some(5),
            flights: 0,
            relabels: 0,
        };
        // 1: killed in the person's flight: its 30 frames are kept and not flown again.
        assert!(run(&opts, &out, &mut person, None, &mut |_| {}).is_err());
        let s0 = Session::open(session_dir(&out, 0, 3)).unwrap();
        assert_eq!((s0.frame_count(), s0.labels().len()), (30, 30));
        // 2: the model is fitted on them, flies, and the relabelling stops after 5 labels.
        assert!(run(&opts, &out, &mut person, None, &mut |_| {}).is_err());
        assert_eq!(person.flights, 1);
        assert!(out.join("iter-0/model").is_dir());
        let s1 = Session::open(session_dir(&out, 1, 3)).unwrap();
        assert_eq!(s1.labels().len(), 5);
        // 3: the relabelling opens again, gets the rest; the model is updated.
        person.fail_relabel_at = None;
        let report = run(&opts, &out, &mut person, None, &mut |_| {}).unwrap();
        assert_eq!((person.flights, person.relabels), (1, 2));
        let s1 = Session::open(session_dir(&out, 1, 3)).unwrap();
        assert_eq!(s1.labels().len(), 12);
        assert_eq!(report.iterations.len(), 2);
        let r = &report.iterations[1];
        assert_eq!((r.labels, r.trained, r.frames), (12, 4, s1.frame_count()));
        let p0 = ComposedPolicy::load(&out.join("iter-0/model")).unwrap();
        let p1 = ComposedPolicy::load(&out.join("iter-1/model")).unwrap();
        let frames = |p: &ComposedPolicy| p.joint.as_ref().unwrap().frames;
        assert_eq!(frames(&p1), frames(&p0) + 4);
        // Both record the simulator settings they were trained in (`sudav compare` reads them).
        for p in [&p0, &p1] {
            let trained_in = p.avoid.provenance.sim_settings.as_ref().unwrap();
            assert_eq!(trained_in["forest"]["trunks"], 110);
        }
        // 4: a finished run asks nothing more of the person; other options are refused.
        let again = run(&opts, &out, &mut person, None, &mut |_| {}).unwrap();
        assert_eq!(again, report);
        assert_eq!((person.flights, person.relabels), (1, 2));
        opts.keep_every = 2;
        assert!(run(&opts, &out, &mut person, None, &mut |_| {}).is_err());
    }
}
