//! The DAgger loop, unattended, in the simulator with the oracle expert as labeller.
//!
//! Iteration 0 is behaviour cloning: the expert flies the training forests and its commands are
//! the labels. Each further iteration lets the current model fly the same training forests (to
//! the end or to its failure), the expert relabels every visited frame from the state at that
//! frame, the frames join all earlier ones, and the model is refitted. Every model is evaluated on
//! held-out forests whose seeds are never used for training, and on validation forests (seeds
//! disjoint from both): the model that flies the validation forests best is the run's delivered
//! model, `DIR/model` (DAgger returns the best policy on validation, Ross, Gordon and Bagnell
//! 2011; rates within one standard error of the best are a tie, which the later iteration or,
//! when asked for, a playoff on more validation forests decides, [`report::choose`]), so the
//! held-out figure of the delivered model is not chosen on the forests it reports.
//!
//! With a heading hold the oracle's labels are fitted one of two ways ([`OracleFit`]). By
//! default (`joint`) the label is the expert's whole command, fitted as a person's labels are:
//! `a(x) + g(x) * hold(heading)`, both functions of the view fitted together at the frames'
//! headings ([`JointFit`]). With `parts` and the visible-only expert, whose command is
//! `clamp(gate * hold + avoid)` with the avoidance and the gate depending on the view alone,
//! two kernel ridge models are fitted on the same frames and landmarks, one to the avoidance
//! and one to how free the goal direction is (the gate model, saved beside it in the policy
//! directory), and the policy flies `clamp(avoid + clamp(free, 0, 1)^gate_power * hold)`. The
//! parts are labels no person can give; with the drone's camera the joint fit's delivered
//! models also fly more held-out forests (BENCHMARKS.md, "DAgger with the drone's camera").
//! Learning the command less the hold in one model instead asks the image for the heading
//! whenever the gate closes.

pub mod plot;
pub mod report;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::app::fly_forests::{self, sim_session_meta};
use crate::app::policy_fit::{self, Design};
use crate::app::training_set::training_target;
use crate::features::{FeatureSpec, Workspace};
use crate::flight::SimPose;
use crate::flight::{Observation, Policy, Recorder};
use crate::model::{FitOptions, FitReport, KernelRidge};
use crate::policy::{ComposedPolicy, FlightPolicy, Gate, HeadingHold, ModelPolicy};
use crate::relabel::scripted::PersonLabeller;
use crate::session::{LabelWriter, Pilot, Session, SessionWriter};
use crate::sim::{self, Flight, Forest, OracleExpert, SimSettings, Totals};
use crate::{Error, Result};

pub use report::{Choice, Chosen, DaggerReport, HeldOut, IterationReport, Playoff};

/// Held-out forests use seeds from `seed + EVAL_SEED_OFFSET`, far from any training seed.
pub const EVAL_SEED_OFFSET: u64 = 1_000_000;

/// Validation forests use seeds from `seed + VALIDATION_SEED_OFFSET`, disjoint from the training
/// and the held-out seeds.
pub const VALIDATION_SEED_OFFSET: u64 = 2_000_000;

/// The ridge of runs that fit the joint design (the oracle's default, and every run labelled by
/// a person) unless one is given: a person's labels carry noise and 0.1 steps, which 0.01 fits
/// (BENCHMARKS.md, "Choosing the ridge for a person's labels").
pub const JOINT_LAMBDA: f64 = 0.03;

/// The avoidance gain of runs that fit the joint design unless one is given: the joint fit's
/// avoidance, flown as fitted, turns too little at a trunk ahead (BENCHMARKS.md, "The
/// avoidance gain").
pub const JOINT_AVOID_GAIN: f64 = 1.6;

/// The turn weight of oracle runs that fit the joint design unless one is given: frames of
/// large turns weigh more (BENCHMARKS.md, "The turn weight": over five seeds it
/// delivered 486 of 500 test forests against 475). Runs labelled by a person, and oracle runs
/// that fit the parts, weigh every frame alike unless one is given (not measured).
pub const JOINT_TURN_WEIGHT: f64 = 2.0;

/// The ridge of oracle runs that fit the expert's parts apart ([`OracleFit::Parts`]).
pub const PARTS_LAMBDA: f64 = 0.01;

/// The avoidance gain of oracle runs that fit the expert's parts apart.
pub const PARTS_AVOID_GAIN: f64 = 1.0;

/// The delivered model's directory inside a run: a copy of the validation-chosen iteration's.
pub const DELIVERED_MODEL: &str = "model";

/// Everything the loop needs to know.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DaggerOptions {
    /// DAgger iterations after behaviour cloning (iteration 0).
    pub iterations: usize,
    /// Training forests flown each iteration (seeds `seed ..`).
    pub train_forests: usize,
    /// Held-out forests each model is evaluated on (seeds `seed + EVAL_SEED_OFFSET ..`).
    pub eval_forests: usize,
    /// Validation forests each model is flown through to choose the delivered model (seeds
    /// `seed + VALIDATION_SEED_OFFSET ..`); 0: the last iteration's model is delivered.
    #[serde(default)]
    pub validation_forests: usize,
    /// The first seed.
    pub seed: u64,
    /// Keep every k-th visited frame for training (neighbouring frames at 15 Hz are near copies).
    pub keep_every: usize,
    /// Nystroem landmarks of each model (bounds its per-frame cost); `None`: exact fit.
    pub landmarks: Option<usize>,
    /// Simulator settings (forest, vehicle, camera, expert, variation).
    pub sim: SimSettings,
    /// Feature spec of every model.
    pub spec: FeatureSpec,
    /// Threads (0: all cores).
    pub threads: usize,
    /// Heading hold added to every model's command (the model learns the rest); `None`: the
    /// model learns the expert's whole command from the image alone.
    pub hold: Option<HeadingHold>,
    /// Fixed ridge; `None`: leave-one-out selection (which, on frames 1/5 s apart, picks too
    /// small a ridge: neighbouring frames are near copies of each other).
    pub lambda: Option<f64>,
    /// Multiple of the median-heuristic kernel width.
    pub gamma_scale: f64,
    /// Every model's avoidance prediction is flown times this ([`ComposedPolicy::avoid_gain`]);
    /// runs saved before the option flew 1.
    #[serde(default = "crate::policy::composed::unit_gain")]
    pub avoid_gain: f64,
    /// Each training frame weighs `1 + turn_weight * |label|` in the fit, scaled to mean 1
    /// ([`policy_fit::turn_weights`]); 0 (runs saved before the option): every frame alike.
    #[serde(default)]
    pub turn_weight: f64,
    /// Who labels the visited frames.
    #[serde(default)]
    pub labeller: Labeller,
    /// How the oracle's labels make a policy when there is a heading hold (runs labelled by a
    /// person always fit the joint design); runs saved before the option fitted the parts.
    #[serde(default = "parts_before_the_option")]
    pub oracle_fit: OracleFit,
    /// How the delivered model is chosen among the iterations' models; runs saved before the
    /// option delivered the best validation rate ([`Choice::Best`]).
    #[serde(default = "best_before_the_option")]
    pub choice: Choice,
    /// Playoff forests: when validation rates tie under [`Choice::WithinError`], each tied
    /// iteration's model flies this many more validation forests (seeds after the first
    /// `validation_forests`) once the last iteration is done, and the most successes over both
    /// are delivered; 0 (the default: 40 forests chose no better over five seeds, BENCHMARKS.md
    /// "The playoff"): no playoff, the latest tied iteration.
    #[serde(default)]
    pub playoff_forests: usize,
    /// Keep every visited frame of the training flights as a PNG (for `relabel`, or to study
    /// them). Without it a training session keeps its rows, labels and the features of its kept
    /// frames (`stored-features.npy`): all that resuming and `train` need, at about a thirtieth
    /// of the disk. Runs saved before the option kept their frames.
    #[serde(default = "kept_before_the_option")]
    pub keep_frames: bool,
}

fn kept_before_the_option() -> bool {
    true
}

fn parts_before_the_option() -> OracleFit {
    OracleFit::Parts
}

fn best_before_the_option() -> Choice {
    Choice::Best
}

/// How an oracle-labelled run with a heading hold fits its policy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OracleFit {
    /// The expert's whole command at every frame, fitted jointly at the frames' headings as a
    /// person's labels are ([`JointFit`]).
    #[default]
    Joint,
    /// The visible expert's avoidance and how free the goal direction is, fitted apart (labels
    /// no person can give); without the visible-only expert, the command less the hold.
    Parts,
}

impl OracleFit {
    /// The ridge a run of this design gets unless one is given.
    pub fn default_lambda(self) -> f64 {
        match self {
            OracleFit::Joint => JOINT_LAMBDA,
            OracleFit::Parts => PARTS_LAMBDA,
        }
    }

    /// The avoidance gain a run of this design gets unless one is given.
    pub fn default_avoid_gain(self) -> f64 {
        match self {
            OracleFit::Joint => JOINT_AVOID_GAIN,
            OracleFit::Parts => PARTS_AVOID_GAIN,
        }
    }

    /// The turn weight a run of this design gets unless one is given.
    pub fn default_turn_weight(self) -> f64 {
        match self {
            OracleFit::Joint => JOINT_TURN_WEIGHT,
            OracleFit::Parts => 0.0,
        }
    }
}

/// Who labels the frames of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Labeller {
    /// The oracle expert: its exact command for every frame, and in a gated run its parts (the
    /// avoidance and how free the goal direction is), which no person can give.
    #[default]
    Oracle,
    /// A scripted person at the relabel terminal ([`PersonLabeller`]): one rounded, noisy yaw
    /// per frame from the visible expert's whole command, some frames skipped. With a heading
    /// hold the policy is a joint fit ([`crate::model::JointFit`]) of the labels at the frames'
    /// headings.
    Person(PersonLabeller),
}

impl Default for DaggerOptions {
    fn default() -> Self {
        DaggerOptions {
            iterations: 5,
            train_forests: 8,
            eval_forests: 20,
            validation_forests: 20,
            seed: 0,
            keep_every: 3,
            landmarks: Some(2000),
            sim: SimSettings::default(),
            spec: FeatureSpec::default(),
            threads: 0,
            hold: Some(HeadingHold::towards_zero(2.0)),
            lambda: Some(JOINT_LAMBDA),
            gamma_scale: 0.25,
            avoid_gain: JOINT_AVOID_GAIN,
            turn_weight: JOINT_TURN_WEIGHT,
            labeller: Labeller::Oracle,
            oracle_fit: OracleFit::Joint,
            choice: Choice::WithinError,
            playoff_forests: 0,
            keep_frames: false,
        }
    }
}

/// What the loop tells its caller as it goes (the CLI prints it; nothing here prints).
pub enum Event<'a> {
    /// A phase of an iteration started.
    Phase {
        /// The iteration.
        iteration: usize,
        /// What it is doing.
        what: &'a str,
    },
    /// Steps of the current phase finished so far: flights flown, or saved sessions reloaded
    /// (sent after each one, so a caller can show progress and an ETA).
    Progress {
        /// The iteration.
        iteration: usize,
        /// Steps finished.
        done: usize,
        /// Steps in the phase.
        total: usize,
    },
    /// The fit of the current iteration started.
    Fitting {
        /// The iteration.
        iteration: usize,
        /// Frames it fits.
        frames: usize,
        /// Its expected duration: the previous fit's, scaled by the frames (a Nystroem fit's cost
        /// grows about linearly with them); `None` for the run's first fit.
        expected_s: Option<f64>,
    },
    /// An iteration finished.
    Iteration(&'a IterationReport),
    /// A tied iteration's model flew the playoff forests.
    Playoff {
        /// The iteration.
        iteration: usize,
        /// How it flew them.
        playoff: &'a Playoff,
    },
}

/// Runs `work` on a scoped thread while this thread hears its ticks: `on_tick(n)` after the
/// n-th. The loop's caller hears its events on its own thread (they need not be `Send`), while
/// the flights run on the rayon pool.
fn counting<T: Send>(
    work: impl FnOnce(&(dyn Fn() + Sync)) -> T + Send,
    mut on_tick: impl FnMut(usize),
) -> T {
    let (tx, rx) = std::sync::mpsc::channel::<()>();
    std::thread::scope(|s| {
        let worker = s.spawn(move || {
            let tick = move || {
                // The receiver outlives the work: a send cannot fail but is ignored if it does.
                let _ = tx.send(());
            };
            work(&tick)
        });
        for (n, ()) in rx.iter().enumerate() {
            on_tick(n + 1);
        }
        match worker.join() {
            Ok(value) => value,
            Err(panic) => std::panic::resume_unwind(panic),
        }
    })
}

/// The labelled frames aggregated so far: row-major features, expert labels.
#[derive(Default)]
struct Dataset {
    x: Vec<f32>,
    y: Vec<f64>,
    /// Gated runs: how free the goal direction is in each frame (the gate before its power).
    gate: Vec<f64>,
    /// Joint runs: the heading of each frame.
    headings: Vec<f64>,
    /// Frames visited by all training flights (every one labelled; only some kept).
    visited: usize,
}

/// Collects the frames of one training flight: features of every k-th frame and the expert's
/// label for it, computed from the state at that frame.
struct Collector {
    expert: OracleExpert,
    session: SessionWriter,
    relabels: Option<LabelWriter>,
    features: Workspace,
    buffer: Vec<f32>,
    keep_every: usize,
    hold: Option<HeadingHold>,
    x: Vec<f32>,
    y: Vec<f64>,
    /// Gated runs: the avoidance is the target and the gate is learned beside it.
    gated: bool,
    gate: Vec<f64>,
    /// Oracle runs of the joint design: the expert's command is the target, at the heading.
    joint: bool,
    /// The frame number of each row of `x` (stored in the session beside its rows).
    stored: Vec<usize>,
    /// Person-labelled runs: the expert's command at every frame (what the person steers by),
    /// and the number and heading of every kept frame; the labels come after the flight.
    person: Option<PersonLabeller>,
    truth: Vec<f32>,
    kept: Vec<(usize, f64)>,
    /// Joint runs: the heading of each row of `x`.
    headings: Vec<f64>,
}

impl Collector {
    /// A person-labelled run's frame: recorded unlabelled, its truth noted, kept frames'
    /// features extracted.
    fn record_for_person(&mut self, obs: &Observation, pose: &SimPose, yaw: f32) -> Result<()> {
        let frame = self.session.write_with_label(obs, yaw, None)?;
        if frame != self.truth.len() {
            return Err(Error::invalid(
                "session",
                format!("frame {frame} written after {} frames", self.truth.len()),
            ));
        }
        self.truth.push(self.expert.command_at(pose));
        if frame.is_multiple_of(self.keep_every) {
            self.features.extract(&obs.frame, &mut self.buffer)?;
            self.x.extend_from_slice(&self.buffer);
            self.stored.push(frame);
            self.kept.push((frame, pose.heading_rad));
        }
        Ok(())
    }

    /// Has the person label the flight's frames (appended to labels.csv) and keeps the kept
    /// frames that got a label, with their targets.
    fn label_by_person(&mut self, person: &PersonLabeller, seed: u64) -> Result<usize> {
        let got = person.label(&self.truth, seed)?;
        let mut writer = LabelWriter::open(self.session.dir())?;
        for (&frame, &yaw) in &got.labels {
            writer.append(frame, yaw, PERSON_LABELLER)?;
        }
        writer.sync()?;
        let d = self.buffer.len();
        let x = std::mem::take(&mut self.x);
        for (row, &(frame, heading)) in self.kept.iter().enumerate() {
            let Some(&label) = got.labels.get(&frame) else {
                continue;
            };
            self.x.extend_from_slice(&x[row * d..(row + 1) * d]);
            self.y.push(f64::from(label));
            self.headings.push(heading);
        }
        Ok(got.labels.len())
    }
}

/// The labeller token of the scripted person's labels in labels.csv.
pub const PERSON_LABELLER: &str = "person";

/// The seed of the scripted person's noise and skips for one flight.
fn person_seed(run_seed: u64, iteration: usize, forest_seed: u64) -> u64 {
    run_seed
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add((iteration as u64) << 40)
        .wrapping_add(forest_seed)
}

impl Recorder for Collector {
    fn record(&mut self, obs: &Observation, yaw: f32) -> Result<()> {
        let pose = obs
            .pose
            .ok_or_else(|| Error::invalid("observation", "a simulator frame without its pose"))?;
        if self.person.is_some() {
            return self.record_for_person(obs, &pose, yaw);
        }
        let frame = self.session.write(obs, yaw, false)?;
        // One evaluation of the expert: its parts in a gated run, else its command.
        let parts = if self.gated {
            self.expert.visible_parts(&pose)
        } else {
            None
        };
        let label = match parts {
            Some(p) => p.command() as f32,
            None => self.expert.command_at(&pose),
        };
        if let Some(relabels) = &mut self.relabels {
            relabels.append(frame, label, "expert")?;
        }
        if !frame.is_multiple_of(self.keep_every) {
            return Ok(());
        }
        self.features.extract(&obs.frame, &mut self.buffer)?;
        self.x.extend_from_slice(&self.buffer);
        self.stored.push(frame);
        match parts {
            Some(parts) => {
                self.y.push(parts.avoid);
                self.gate.push(parts.free);
            }
            None if self.joint => {
                self.y.push(f64::from(label));
                self.headings.push(pose.heading_rad);
            }
            None => self.y.push(training_target(
                f64::from(label),
                pose.heading_rad,
                self.hold,
            )),
        }
        Ok(())
    }
}

/// One finished training flight with the frames it contributed.
pub struct TrainFlight {
    /// The flight.
    pub flight: Flight,
    /// Features of the kept frames, row-major.
    pub x: Vec<f32>,
    /// The model's targets for the kept frames (the expert's label less the hold, or in a gated
    /// run the expert's avoidance).
    pub y: Vec<f64>,
    /// Gated runs: how free the goal direction is in the kept frames (the gate model's target).
    pub gate: Vec<f64>,
    /// Joint runs: the kept frames' headings.
    pub headings: Vec<f64>,
    /// Person-labelled runs: frames the person labelled (of all visited).
    pub labelled: Option<usize>,
}

/// Whether a run learns the visible expert's avoidance and gate apart (an oracle run of
/// [`OracleFit::Parts`] with a heading hold and the visible-only expert): the model flies
/// `avoid + gate * hold`.
pub fn is_gated(opts: &DaggerOptions) -> bool {
    opts.labeller == Labeller::Oracle
        && opts.oracle_fit == OracleFit::Parts
        && opts.hold.is_some()
        && opts.sim.expert.visible.is_some()
        && opts.sim.expert.plan.is_none()
}

/// Whether a run is an oracle run that fits the expert's whole command jointly at the frames'
/// headings.
fn is_oracle_joint(opts: &DaggerOptions) -> bool {
    opts.labeller == Labeller::Oracle && opts.oracle_fit == OracleFit::Joint && opts.hold.is_some()
}

/// The design a run fits from its labels at the frames' headings (`None` for the oracle's
/// runs of [`OracleFit::Parts`] and those without a hold): with a heading hold the joint fit
/// ([`JointFit`]), a person's run without one the labels from the image alone. `sudav train
/// --design` builds the same from the run's sessions.
pub fn label_design(opts: &DaggerOptions) -> Option<Design> {
    if person_of(opts).is_none() && !is_oracle_joint(opts) {
        return None;
    }
    Some(match opts.hold {
        Some(h) => Design::Joint(h),
        None => Design::Plain,
    })
}

/// The fit options of iteration `iteration`'s model (its landmarks and median sample are
/// seeded by the run's seed plus the iteration).
pub fn fit_options(opts: &DaggerOptions, iteration: usize) -> FitOptions {
    FitOptions {
        spec: Some(opts.spec.clone()),
        landmarks: opts.landmarks,
        threads: opts.threads,
        seed: opts.seed.wrapping_add(iteration as u64),
        lambda: opts.lambda,
        gamma_multiples: vec![opts.gamma_scale],
        clamp: opts.hold.is_none(),
        ..FitOptions::default()
    }
}

/// The person of a person-labelled run.
fn person_of(opts: &DaggerOptions) -> Option<PersonLabeller> {
    match opts.labeller {
        Labeller::Person(p) => Some(p),
        Labeller::Oracle => None,
    }
}

/// The settings of the forest of `seed`, with variation applied by the simulator.
fn forest_for(seed: u64, settings: &SimSettings) -> Result<Arc<Forest>> {
    Ok(Arc::new(Forest::generate(seed, settings)?))
}

/// Flies one training forest with the expert (`model` is `None`) or a model, collecting frames.
/// Flies one training forest with the expert (`model` is `None`) or a model, saving the flight
/// as a session in `dir` (the expert's label for every frame in labels.csv) and collecting the
/// kept frames.
pub fn train_flight(
    seed: u64,
    model: Option<&ComposedPolicy>,
    opts: &DaggerOptions,
    dir: &Path,
    iteration: usize,
) -> Result<TrainFlight> {
    let forest = forest_for(seed, &opts.sim)?;
    let pilot = match model {
        None => Pilot::Expert,
        Some(_) => Pilot::Model {
            path: format!("../iter-{}/model", iteration.saturating_sub(1)),
        },
    };
    let mut meta = sim_session_meta(&opts.sim, seed, pilot)?;
    meta.dagger_iteration = Some(iteration as u32);
    meta.frames = opts.keep_frames;
    let session = SessionWriter::create(dir, meta, true)?;
    let person = person_of(opts);
    let relabels = match model {
        Some(_) if person.is_none() => Some(LabelWriter::open(dir)?),
        _ => None,
    };
    let mut collector = Collector {
        session,
        relabels,
        expert: OracleExpert::new(forest.clone(), &opts.sim)?,
        features: Workspace::new(&opts.spec)?,
        buffer: vec![0.0; opts.spec.len()],
        keep_every: opts.keep_every.max(1),
        hold: opts.hold,
        x: Vec::new(),
        y: Vec::new(),
        gated: is_gated(opts),
        gate: Vec::new(),
        joint: is_oracle_joint(opts),
        stored: Vec::new(),
        person,
        truth: Vec::new(),
        kept: Vec::new(),
        headings: Vec::new(),
    };
    let flight = match model {
        None => {
            let mut expert = OracleExpert::new(forest.clone(), &opts.sim)?;
            sim::fly(forest, &opts.sim, &mut expert, &mut collector, true)?
        }
        Some(model) => {
            let mut pilot = ModelPolicy::with_spec(model.clone(), &opts.spec)?.with_hold(opts.hold);
            sim::fly(forest, &opts.sim, &mut pilot, &mut collector, true)?
        }
    };
    // Before the ending: a session with an ending has its stored features.
    collector
        .session
        .store_features(&opts.spec, &collector.stored, &collector.x)?;
    collector.session.finish(flight.metrics.ending)?;
    if let Some(relabels) = &mut collector.relabels {
        relabels.sync()?;
    }
    let labelled = match &person {
        Some(p) => Some(collector.label_by_person(p, person_seed(opts.seed, iteration, seed))?),
        None => None,
    };
    Ok(TrainFlight {
        flight,
        x: collector.x,
        y: collector.y,
        gate: collector.gate,
        headings: collector.headings,
        labelled,
    })
}

/// Fits a policy on everything aggregated so far.
fn fit(
    data: &Dataset,
    opts: &DaggerOptions,
    iteration: usize,
) -> Result<(ComposedPolicy, FitReport)> {
    let d = opts.spec.len();
    let fit_opts = fit_options(opts, iteration);
    let weights = policy_fit::turn_weights(&data.y, opts.turn_weight);
    let weights = weights.as_deref();
    if let Some(design) = label_design(opts) {
        let headings: Vec<Option<f64>> = data.headings.iter().map(|&h| Some(h)).collect();
        let (mut policy, report) =
            policy_fit::fit(design, &data.x, d, &data.y, &headings, weights, &fit_opts)?;
        policy_fit::set_provenance(&mut policy, Some(iteration as u32), &[]);
        policy.avoid_gain = opts.avoid_gain;
        return Ok((policy, report));
    }
    let (mut model, report, gate) = if is_gated(opts) {
        // Same frames, seed and options: the same landmarks, scaler and kernel width, and the
        // kernel blocks computed once for both targets.
        let mut fits =
            KernelRidge::fit_targets(&data.x, d, &[&data.y, &data.gate], weights, &fit_opts)?;
        let (mut gate, _) = fits
            .pop()
            .ok_or_else(|| Error::invalid("fit", "no gate model"))?;
        let (model, report) = fits
            .pop()
            .ok_or_else(|| Error::invalid("fit", "no avoidance model"))?;
        gate.provenance.dagger_iteration = Some(iteration as u32);
        let gate = Gate {
            model: Arc::new(gate),
            power: opts
                .sim
                .expert
                .visible
                .as_ref()
                .map_or(1.0, |v| v.gate_power),
        };
        (model, report, Some(gate))
    } else {
        let (model, report) = KernelRidge::fit(&data.x, d, &data.y, weights, &fit_opts)?;
        (model, report, None)
    };
    model.provenance.dagger_iteration = Some(iteration as u32);
    let policy = ComposedPolicy {
        avoid: Arc::new(model),
        gate,
        hold: opts.hold,
        joint: None,
        avoid_gain: opts.avoid_gain,
    };
    Ok((policy, report))
}

/// Flies a policy through `forests` forests from seed `opts.seed + offset` (keeping the paths
/// for the plots).
fn evaluate(
    model: &FlightPolicy,
    opts: &DaggerOptions,
    offset: u64,
    forests: usize,
    iteration: usize,
    on_event: &mut dyn FnMut(Event),
) -> Result<fly_forests::Report> {
    let mut reports = evaluate_groups(model, opts, &[(offset, forests)], iteration, on_event)?;
    reports
        .pop()
        .ok_or_else(|| Error::invalid("evaluation", "no report of its forests".to_string()))
}

/// Flies a policy through each group `(offset, forests)` of forests from seed `opts.seed +
/// offset` in one batch, a report per group (the held-out group keeps its paths for the
/// plots). One batch keeps every core busy until its last flight, where a batch per group
/// would leave one core idle at the end of each.
fn evaluate_groups(
    model: &FlightPolicy,
    opts: &DaggerOptions,
    groups: &[(u64, usize)],
    iteration: usize,
    on_event: &mut dyn FnMut(Event),
) -> Result<Vec<fly_forests::Report>> {
    let seeds: Vec<u64> = groups
        .iter()
        .flat_map(|&(offset, forests)| (0..forests as u64).map(move |j| opts.seed + offset + j))
        .collect();
    let total = seeds.len();
    let keep_paths = groups.iter().any(|&(offset, _)| offset == EVAL_SEED_OFFSET);
    let flights = fly_forests::Options {
        settings: &opts.sim,
        seeds,
        render_frames: true,
        sessions: None,
        threads: None,
        keep_paths,
        stop: None,
    };
    let policy = |_: &Arc<Forest>| -> Result<Box<dyn Policy>> {
        let pilot = ModelPolicy::with_spec(model.clone(), &opts.spec)?.with_hold(opts.hold);
        Ok(Box::new(pilot))
    };
    let all = counting(
        |tick| fly_forests::run(&flights, Some(&policy), &|_| tick()),
        |done| {
            on_event(Event::Progress {
                iteration,
                done,
                total,
            })
        },
    )?;
    let (mut flown, mut kept) = (all.flights.into_iter(), all.kept.into_iter());
    Ok(groups
        .iter()
        .map(|&(offset, forests)| {
            let flights: Vec<_> = flown.by_ref().take(forests).collect();
            // Every group's paths are kept (or none, when no group is held out): take this
            // group's, and hand them on only for the held-out forests.
            let paths: Vec<_> = kept.by_ref().take(forests).collect();
            fly_forests::Report {
                totals: Totals::of(&flights),
                flights,
                kept: if offset == EVAL_SEED_OFFSET {
                    paths
                } else {
                    Vec::new()
                },
            }
        })
        .collect())
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text =
        serde_json::to_string_pretty(value).map_err(|e| Error::invalid("report", e.to_string()))?;
    crate::atomic::write(path, (text + "\n").as_bytes())
}

/// A run saved in a directory: its options, and its report once an iteration finished.
#[derive(Clone, Debug)]
pub struct SavedRun {
    /// `options.json`.
    pub options: DaggerOptions,
    /// `report.json` (`None` when the run was stopped during iteration 0).
    pub report: Option<DaggerReport>,
}

/// The run saved in `out`, `None` when `out` holds none (no `options.json`).
pub fn saved_run(out: &Path) -> Result<Option<SavedRun>> {
    let options_path = out.join(OPTIONS_FILE);
    if !options_path.exists() {
        return Ok(None);
    }
    let options = read_json(&options_path)?;
    let report_path = out.join(REPORT_FILE);
    let report = if report_path.exists() {
        Some(read_json(&report_path)?)
    } else {
        None
    };
    Ok(Some(SavedRun { options, report }))
}

/// Whether `out` holds (part of) a run: its options, its report or an iteration directory.
pub fn holds_run(out: &Path) -> bool {
    out.join(OPTIONS_FILE).exists() || out.join(REPORT_FILE).exists() || out.join("iter-0").exists()
}

/// Removes what a run wrote in `out` (options, report, plots, paths, iteration directories),
/// leaving anything else there, so that [`run`] can start over.
pub fn clear(out: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(out) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let ours = matches!(
            name.as_str(),
            OPTIONS_FILE | REPORT_FILE | "learning-curve.svg" | "paths" | DELIVERED_MODEL
        ) || name
            .strip_prefix("iter-")
            .is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()))
            || crate::atomic::parse_temporary(&name)
                .is_some_and(|(t, _)| matches!(t, OPTIONS_FILE | REPORT_FILE));
        if !ours {
            continue;
        }
        let path = entry.path();
        let removed = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        removed.map_err(|e| Error::io(&path, e))?;
    }
    Ok(())
}

/// What a run writes to disk, estimated before it starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiskNeed {
    /// Frames its training flights record, each flown straight to the forest's end (a flight that
    /// ends in a collision records fewer; one that weaves, a few more).
    pub frames: u64,
    /// Bytes the sessions store: the `flown.csv` and `labels.csv` rows of those frames, the
    /// features of every kept one, and with `keep_frames` their PNGs (a frame of the first
    /// training forest encoded as the session writer encodes it).
    pub bytes: u64,
    /// Of `bytes`, the frames' PNGs (what `keep_frames` adds, or would add without it).
    pub frame_bytes: u64,
    /// Bytes the models take beside the sessions (not in `bytes`): every iteration's model
    /// (its support vectors, a gate model's, and a joint fit's sums) and the delivered copy,
    /// under [`Choice::Mean`] as many members as iterations at most.
    pub model_bytes: u64,
}

/// A `flown.csv` row of a simulator frame and its `labels.csv` row, bytes (rounded up).
const ROW_BYTES: u64 = 160;

/// Estimates what a run with `opts` writes: its training sessions hold nearly all of it (the
/// models, reports and plots are small beside the frames).
pub fn disk_need(opts: &DaggerOptions) -> Result<DiskNeed> {
    opts.sim.validate()?;
    let v = &opts.sim.vehicle;
    let f = &opts.sim.forest;
    let steps = ((f.length_m - f.start_x_m).max(0.0) / (v.speed_mps * v.dt_s))
        .min(v.timeout_s / v.dt_s)
        .ceil() as u64
        + 1;
    let flights = (opts.iterations as u64 + 1) * opts.train_forests as u64;
    let mut vehicle = sim::SimVehicle::new(forest_for(opts.seed, &opts.sim)?, &opts.sim)?;
    let first = crate::flight::Vehicle::observe(&mut vehicle)?;
    let png = crate::session::stored_frame_bytes(&first.frame)? as u64;
    let frames = steps * flights;
    let kept = steps.div_ceil(opts.keep_every.max(1) as u64) * flights;
    let frame_bytes = frames * png;
    let bytes = frames * ROW_BYTES
        + kept * opts.spec.len() as u64 * 4
        + if opts.keep_frames { frame_bytes } else { 0 };
    Ok(DiskNeed {
        frames,
        bytes,
        frame_bytes,
        model_bytes: model_bytes(opts, kept),
    })
}

/// [`DiskNeed::model_bytes`] of a run whose training sets reach `kept` frames.
fn model_bytes(opts: &DaggerOptions, kept: u64) -> u64 {
    let d = opts.spec.len() as u64;
    let joint = label_design(opts).is_some_and(|design| matches!(design, Design::Joint(_)));
    let models = if joint || is_gated(opts) { 2 } else { 1 };
    // An exact fit keeps every frame as support, and its Cholesky factor.
    let (support, exact) = match opts.landmarks {
        Some(m) => (m as u64, 0),
        None => (kept, kept * kept * 8),
    };
    // Per model its support, its scaler (means and deviations) and about 4 kB of JSON.
    let policy = models * (support * d * 4 + exact + 2 * d * 8 + 4096);
    // The joint sums: the packed lower triangle over both models' coefficients.
    let sums = if joint {
        let m = models * support + 2;
        m * (m + 1) / 2 * 8
    } else {
        0
    };
    let iterations = opts.iterations as u64 + 1;
    let delivered = match opts.choice {
        Choice::Mean => iterations * policy,
        _ => policy + sums,
    };
    iterations * (policy + sums) + delivered
}

/// Runs the loop, writing models, `report.json` and plots under `out`; `on_event` hears progress.
/// A run already in `out` is an error: [`resume`] continues it, [`clear`] removes it first.
pub fn run(
    opts: &DaggerOptions,
    out: &Path,
    on_event: &mut dyn FnMut(Event),
) -> Result<DaggerReport> {
    if holds_run(out) {
        return Err(Error::invalid(
            "output directory",
            format!(
                "{} already holds a DAgger run: continue it with --resume {0} or start over \
                 with --overwrite",
                out.display()
            ),
        ));
    }
    start(opts, out, on_event)
}

/// `opts` with the heading hold clamped as the oracle's visible expert clamps its own
/// (`expert.visible.hold_max`), so that the models learn against the hold the labels were made
/// with. The run's `options.json` records the clamp, so a resume keeps it.
fn with_expert_hold_max(opts: &DaggerOptions) -> DaggerOptions {
    let mut o = opts.clone();
    let max = o.sim.expert.visible.as_ref().map_or(0.0, |v| v.hold_max);
    if o.labeller == Labeller::Oracle && max > 0.0 {
        if let Some(h) = &mut o.hold {
            h.max = Some(max);
        }
    }
    o
}

/// [`run`] without the check for an earlier run (a resume of a run stopped in iteration 0).
fn start(
    opts: &DaggerOptions,
    out: &Path,
    on_event: &mut dyn FnMut(Event),
) -> Result<DaggerReport> {
    opts.sim.validate()?;
    opts.spec.validate()?;
    let opts = &with_expert_hold_max(opts);
    if opts.labeller == Labeller::Oracle
        && opts.oracle_fit == OracleFit::Parts
        && opts.sim.expert.plan.is_some()
    {
        return Err(Error::invalid(
            "--oracle-fit parts",
            "fits the visible expert's parts, which the planning expert (expert.plan in the \
             simulator settings) has none of: use --oracle-fit joint",
        ));
    }
    if opts.train_forests == 0 || opts.eval_forests == 0 {
        return Err(Error::invalid(
            "forests",
            "need at least one training and one held-out forest",
        ));
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    write_json(&out.join(OPTIONS_FILE), opts)?;
    let report = DaggerReport {
        format: REPORT_FORMAT.into(),
        seed: opts.seed,
        train_forests: opts.train_forests,
        eval_forests: opts.eval_forests,
        variation: opts.sim.variation,
        validation_forests: opts.validation_forests,
        iterations: Vec::new(),
        chosen: None,
        total_seconds: 0.0,
    };
    iterate(opts, out, report, Dataset::default(), None, on_event)
}

/// Continues an interrupted (or finished) run in `out` up to `iterations` (default: the run's
/// own), rebuilding the aggregated frames from its saved sessions. The finished iterations'
/// rows are reported first (as [`Event::Iteration`]); a run stopped during iteration 0 starts
/// again from it, and a run that already has its iterations returns its report unchanged.
pub fn resume(
    out: &Path,
    iterations: Option<usize>,
    on_event: &mut dyn FnMut(Event),
) -> Result<DaggerReport> {
    let Some(saved) = saved_run(out)? else {
        return Err(Error::io(
            out.join(OPTIONS_FILE),
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "no DAgger run to resume here (start one with -o)",
            ),
        ));
    };
    let mut opts = saved.options;
    if let Some(n) = iterations {
        opts.iterations = n;
        write_json(&out.join(OPTIONS_FILE), &opts)?;
    }
    let Some(report) = saved.report.filter(|r| !r.iterations.is_empty()) else {
        // Stopped during iteration 0: nothing finished, so it starts again.
        return start(&opts, out, on_event);
    };
    for row in &report.iterations {
        on_event(Event::Iteration(row));
    }
    let done = report.iterations.len();
    if done > opts.iterations {
        // The iterations are done, the playoff perhaps not (a run stopped during it), or the
        // delivered model not (a run stopped while it was written).
        let mut report = report;
        playoff(&opts, out, &mut report, on_event)?;
        let before = report.chosen.clone();
        deliver(&opts, out, &mut report, None)?;
        if report.chosen != before {
            write_json(&out.join(REPORT_FILE), &report)?;
        }
        fly_delivered(&opts, out, &mut report, on_event)?;
        return Ok(report);
    }
    on_event(Event::Phase {
        iteration: done - 1,
        what: "reloading the saved sessions",
    });
    let mut data = Dataset::default();
    let sessions = done * opts.train_forests;
    for k in 0..done {
        for (j, seed) in train_seeds(&opts).into_iter().enumerate() {
            let mut expert = OracleExpert::new(forest_for(seed, &opts.sim)?, &opts.sim)?;
            let session =
                Session::open(out.join(format!("iter-{k}")).join(format!("train-{seed}")))?;
            reload_session(&opts, &session, &mut expert, &mut data)?;
            on_event(Event::Progress {
                iteration: done - 1,
                done: k * opts.train_forests + j + 1,
                total: sessions,
            });
        }
    }
    let model = ComposedPolicy::load(&out.join(format!("iter-{}", done - 1)).join("model"))?;
    iterate(&opts, out, report, data, Some(model), on_event)
}

/// Adds the kept, labelled frames of one saved training session to `data`. `expert` (one per
/// flight, in the session's forest) sees every frame in flight order.
fn reload_session(
    opts: &DaggerOptions,
    session: &Session,
    expert: &mut OracleExpert,
    data: &mut Dataset,
) -> Result<()> {
    let gated = is_gated(opts);
    // Person and joint runs fit the saved labels at the frames' headings.
    let at_headings = label_design(opts).is_some();
    data.visited += session.frame_count();
    let stored = session.stored_features()?;
    if let Some(stored) = &stored {
        if stored.spec != opts.spec {
            return Err(Error::invalid(
                "stored features",
                format!(
                    "{} stores features of another spec than the run's options.json",
                    session.dir().display()
                ),
            ));
        }
    }
    // Sessions saved before they stored their features: extracted from the frames.
    let mut extract: Option<(Workspace, Vec<f32>)> = None;
    for (i, row) in session.flown().iter().enumerate() {
        // The expert's parts depend on the pose (and, with side memory, on the frames
        // before), so they are recomputed at every frame, in order.
        let parts = match row.pose {
            Some(pose) if gated => expert.visible_parts(&pose),
            _ => None,
        };
        if i % opts.keep_every.max(1) != 0 {
            continue;
        }
        let (Some(label), Some(pose)) = (session.labels().get(&i), row.pose) else {
            continue;
        };
        match &stored {
            Some(stored) => {
                let features = stored.row(i).ok_or_else(|| {
                    Error::invalid(
                        "stored features",
                        format!(
                            "{}: frame {i} is kept for training but its features are \
                             not stored",
                            session.dir().display()
                        ),
                    )
                })?;
                data.x.extend_from_slice(features);
            }
            None => {
                let (ws, buffer) = match &mut extract {
                    Some(e) => e,
                    None => {
                        extract.insert((Workspace::new(&opts.spec)?, vec![0.0; opts.spec.len()]))
                    }
                };
                ws.extract(&session.load_frame(i)?, buffer)?;
                data.x.extend_from_slice(buffer);
            }
        }
        if at_headings {
            data.y.push(f64::from(label.yaw));
            data.headings.push(pose.heading_rad);
            continue;
        }
        match parts {
            Some(parts) => {
                data.y.push(parts.avoid);
                data.gate.push(parts.free);
            }
            None => data.y.push(training_target(
                f64::from(label.yaw),
                pose.heading_rad,
                opts.hold,
            )),
        }
    }
    Ok(())
}

const OPTIONS_FILE: &str = "options.json";
const REPORT_FILE: &str = "report.json";
const REPORT_FORMAT: &str = "sudav-dagger-report/1";

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::parse(path, e.line(), e.to_string()))
}

fn train_seeds(opts: &DaggerOptions) -> Vec<u64> {
    (0..opts.train_forests as u64)
        .map(|i| opts.seed + i)
        .collect()
}

/// The iterations from `report.iterations.len()` to `opts.iterations`.
fn iterate(
    opts: &DaggerOptions,
    out: &Path,
    mut report: DaggerReport,
    mut data: Dataset,
    mut model: Option<ComposedPolicy>,
    on_event: &mut dyn FnMut(Event),
) -> Result<DaggerReport> {
    let start = Instant::now();
    let earlier = report.total_seconds;
    let train_seeds = train_seeds(opts);
    // The previous fit's duration and frames, for the next fit's expected duration.
    let mut last_fit: Option<(f64, usize)> = None;
    for iteration in report.iterations.len()..=opts.iterations {
        let t0 = Instant::now();
        let what = if iteration == 0 {
            "expert flies the training forests"
        } else {
            "model flies the training forests"
        };
        on_event(Event::Phase { iteration, what });
        let iter_dir = out.join(format!("iter-{iteration}"));
        let total = train_seeds.len();
        let flights = counting(
            |tick| {
                train_seeds
                    .par_iter()
                    .map(|&s| {
                        let dir = iter_dir.join(format!("train-{s}"));
                        let flight = train_flight(s, model.as_ref(), opts, &dir, iteration);
                        tick();
                        flight
                    })
                    .collect::<Result<Vec<_>>>()
            },
            |done| {
                on_event(Event::Progress {
                    iteration,
                    done,
                    total,
                })
            },
        )?;
        let train_ok = flights.iter().filter(|f| f.flight.metrics.success).count();
        let visited: usize = flights.iter().map(|f| f.flight.metrics.frames).sum();
        for f in &flights {
            data.x.extend_from_slice(&f.x);
            data.y.extend_from_slice(&f.y);
            data.gate.extend_from_slice(&f.gate);
            data.headings.extend_from_slice(&f.headings);
        }
        data.visited += visited;
        on_event(Event::Phase {
            iteration,
            what: "fitting",
        });
        let frames = data.y.len();
        on_event(Event::Fitting {
            iteration,
            frames,
            expected_s: last_fit.map(|(s, n)| s * frames as f64 / n.max(1) as f64),
        });
        let fit_start = Instant::now();
        let (mut fitted, fit_report) = fit(&data, opts, iteration)?;
        last_fit = Some((fit_start.elapsed().as_secs_f64(), frames));
        policy_fit::set_sim_settings(&mut fitted, &opts.sim)?;
        fitted.save(&iter_dir.join("model"))?;
        let policy = FlightPolicy::from(fitted.clone());
        let mut groups = vec![(EVAL_SEED_OFFSET, opts.eval_forests)];
        if opts.validation_forests > 0 {
            groups.push((VALIDATION_SEED_OFFSET, opts.validation_forests));
        }
        on_event(Event::Phase {
            iteration,
            what: if opts.validation_forests > 0 {
                "evaluating on held-out and validation forests"
            } else {
                "evaluating on held-out forests"
            },
        });
        let mut reports = evaluate_groups(&policy, opts, &groups, iteration, on_event)?.into_iter();
        let eval = reports
            .next()
            .ok_or_else(|| Error::invalid("evaluation", "no held-out report".to_string()))?;
        let validation = reports.next().map(|r| r.totals);
        let row = IterationReport {
            iteration,
            frames: data.visited,
            train_frames: data.y.len(),
            loo_error: fit_report.loo_rmse,
            gamma: fitted.avoid.gamma(),
            lambda: fitted.avoid.lambda(),
            success_rate: eval.totals.success_rate,
            mean_distance_m: eval.totals.mean_distance_m,
            mean_distance_between_collisions_m: eval.totals.distance_between_collisions_m(),
            collisions: eval.totals.collisions,
            train_success_rate: train_ok as f64 / flights.len().max(1) as f64,
            validation_success_rate: validation.as_ref().map(|t| t.success_rate),
            validation_mean_distance_m: validation.as_ref().map(|t| t.mean_distance_m),
            playoff: None,
            seconds: t0.elapsed().as_secs_f64(),
        };
        on_event(Event::Iteration(&row));
        report.iterations.push(row);
        deliver(opts, out, &mut report, Some((iteration, &fitted)))?;
        report.total_seconds = earlier + start.elapsed().as_secs_f64();
        write_json(&out.join(REPORT_FILE), &report)?;
        write_plots(&report, &eval, out, opts)?;
        model = Some(fitted);
    }
    playoff(opts, out, &mut report, on_event)?;
    fly_delivered(opts, out, &mut report, on_event)?;
    Ok(report)
}

/// A delivered ensemble ([`Choice::Mean`] with more than one tied model) flies the held-out
/// forests once the iterations are done, so the run reports the figure of what it delivers;
/// saved as `chosen.held_out`, so a run stopped during it flies it on `--resume`.
fn fly_delivered(
    opts: &DaggerOptions,
    out: &Path,
    report: &mut DaggerReport,
    on_event: &mut dyn FnMut(Event),
) -> Result<()> {
    let Some(chosen) = &report.chosen else {
        return Ok(());
    };
    if chosen.members.len() < 2 || chosen.held_out.is_some() || opts.eval_forests == 0 {
        return Ok(());
    }
    let iteration = chosen.iteration;
    let start = Instant::now();
    let earlier = report.total_seconds;
    on_event(Event::Phase {
        iteration,
        what: "the delivered mean of the tied models flies the held-out forests",
    });
    let policy = FlightPolicy::load(&out.join(DELIVERED_MODEL))?;
    let flown = evaluate(
        &policy,
        opts,
        EVAL_SEED_OFFSET,
        opts.eval_forests,
        iteration,
        on_event,
    )?;
    if let Some(c) = &mut report.chosen {
        c.held_out = Some(HeldOut {
            forests: opts.eval_forests,
            success_rate: flown.totals.success_rate,
            mean_distance_m: flown.totals.mean_distance_m,
            collisions: flown.totals.collisions,
        });
    }
    report.total_seconds = earlier + start.elapsed().as_secs_f64();
    write_json(&out.join(REPORT_FILE), &*report)
}

/// Sets `report.chosen` by the run's rule and saves the chosen model (or the mean of the
/// chosen models, [`Choice::Mean`]) as `DIR/model` when the choice moved; `newest` is the
/// iteration just fitted, whose model is still in memory.
fn deliver(
    opts: &DaggerOptions,
    out: &Path,
    report: &mut DaggerReport,
    newest: Option<(usize, &ComposedPolicy)>,
) -> Result<()> {
    let step_m = opts.sim.vehicle.speed_mps * opts.sim.vehicle.dt_s;
    let chosen = report::choose(
        &report.iterations,
        opts.choice,
        opts.validation_forests,
        step_m,
    );
    let mut chosen = chosen;
    let members = chosen.as_ref().map(Chosen::iterations);
    if let (Some(new), Some(old)) = (&mut chosen, &report.chosen) {
        // The same models make the same policy: its held-out flights stand.
        if Some(old.iterations()) == members {
            new.held_out = old.held_out;
        }
    }
    let newest_iteration = newest.map(|(k, _)| k);
    if members != report.chosen.as_ref().map(Chosen::iterations)
        || members
            .as_ref()
            .is_some_and(|m| newest_iteration.is_some_and(|k| m.contains(&k)))
        || !out.join(DELIVERED_MODEL).exists()
    {
        // The choice moved (to the newest model, by a playoff, or on resuming a run chosen by
        // another rule), or the delivered copy is missing: a run written before runs
        // delivered one.
        if let Some(members) = &members {
            let policies = members
                .iter()
                .map(|&k| match newest {
                    Some((n, model)) if n == k => Ok(model.clone()),
                    _ => ComposedPolicy::load(&out.join(format!("iter-{k}")).join("model")),
                })
                .collect::<Result<Vec<_>>>()?;
            FlightPolicy::mean(policies)?.save(&out.join(DELIVERED_MODEL))?;
        }
    }
    report.chosen = chosen;
    Ok(())
}

/// The playoff of [`DaggerOptions::playoff_forests`]: every iteration tied on the validation
/// forests that has not flown the playoff forests flies them (each result saved in
/// `report.json` as it comes, so a stopped run resumes with the rest), then the choice is made
/// again over both.
fn playoff(
    opts: &DaggerOptions,
    out: &Path,
    report: &mut DaggerReport,
    on_event: &mut dyn FnMut(Event),
) -> Result<()> {
    if opts.playoff_forests == 0
        || opts.validation_forests == 0
        || opts.choice != Choice::WithinError
    {
        return Ok(());
    }
    let tied = report::tied(&report.iterations, opts.validation_forests);
    if tied.len() < 2 {
        return Ok(());
    }
    let start = Instant::now();
    let earlier = report.total_seconds;
    let names: Vec<String> = tied.iter().map(usize::to_string).collect();
    let what = format!(
        "playoff: {} more validation forests for each of the tied iterations {}",
        opts.playoff_forests,
        names.join(", ")
    );
    for &k in &tied {
        let Some(index) = report.iterations.iter().position(|r| r.iteration == k) else {
            continue;
        };
        if report.iterations[index].playoff.is_some() {
            continue;
        }
        on_event(Event::Phase {
            iteration: k,
            what: &what,
        });
        let model = FlightPolicy::from(ComposedPolicy::load(
            &out.join(format!("iter-{k}")).join("model"),
        )?);
        let flown = evaluate(
            &model,
            opts,
            VALIDATION_SEED_OFFSET + opts.validation_forests as u64,
            opts.playoff_forests,
            k,
            on_event,
        )?;
        let result = Playoff {
            forests: opts.playoff_forests,
            success_rate: flown.totals.success_rate,
            mean_distance_m: flown.totals.mean_distance_m,
        };
        on_event(Event::Playoff {
            iteration: k,
            playoff: &result,
        });
        report.iterations[index].playoff = Some(result);
        report.total_seconds = earlier + start.elapsed().as_secs_f64();
        write_json(&out.join(REPORT_FILE), &*report)?;
    }
    deliver(opts, out, report, None)?;
    report.total_seconds = earlier + start.elapsed().as_secs_f64();
    write_json(&out.join(REPORT_FILE), &*report)
}

/// Writes the learning curve and the top-down paths of the latest evaluation.
fn write_plots(
    report: &DaggerReport,
    eval: &fly_forests::Report,
    out: &Path,
    opts: &DaggerOptions,
) -> Result<()> {
    let svg =
        plot::learning_curve_svg(report, opts.sim.forest.length_m - opts.sim.forest.start_x_m);
    let path = out.join("learning-curve.svg");
    crate::atomic::write(&path, svg.as_bytes())?;
    let dir: PathBuf = out.join("paths");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    // The expert's paths beside the model's: one flight per forest, without frames, on all cores.
    let experts = eval
        .kept
        .par_iter()
        .map(|(forest, _)| sim::expert_path(forest, &opts.sim))
        .collect::<Result<Vec<_>>>()?;
    for ((forest, flight), expert) in eval.kept.iter().zip(experts) {
        let png = dir.join(format!("forest-{}.png", flight.metrics.seed));
        let title = sim::plot_title(
            flight,
            &format!(
                "iteration {}'s model",
                report.iterations.len().saturating_sub(1)
            ),
        );
        let plot = sim::plot::TopDown {
            forest,
            title: &title,
            path: &flight.path,
            pilot: "model",
            failure: flight.failure_point(),
            expert_path: Some(&expert),
        };
        sim::plot::write_png(&png, &plot)?;
        sim::plot::write_svg(&png.with_extension("svg"), &plot)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::{Step, Vehicle};
    use crate::sim::SimVehicle;

    #[test]
    fn the_planning_expert_has_no_parts_to_fit() {
        let mut opts = DaggerOptions {
            oracle_fit: OracleFit::Parts,
            ..DaggerOptions::default()
        };
        opts.sim.expert.plan = Some(Default::default());
        assert!(!is_gated(&opts));
        let tmp = tempfile::tempdir().unwrap();
        let err = run(&opts, &tmp.path().join("run"), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("--oracle-fit parts") && err.contains("joint"),
            "{err}"
        );
        assert!(!tmp.path().join("run").exists(), "nothing written");
    }

    #[test]
    fn a_resume_replays_an_expert_with_side_memory_at_every_frame_in_order() {
        let mut opts = DaggerOptions {
            oracle_fit: OracleFit::Parts,
            ..DaggerOptions::default()
        };
        opts.sim.expert.visible.as_mut().unwrap().side_memory = 0.15;
        assert!(is_gated(&opts));
        // The expert flies forest 4 and labels its frames, as iteration 0 does.
        let forest = forest_for(4, &opts.sim).unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("train-4");
        let meta = sim_session_meta(&opts.sim, 4, Pilot::Expert).unwrap();
        let mut w = SessionWriter::create(&dir, meta, false).unwrap();
        let mut v = SimVehicle::new(forest.clone(), &opts.sim).unwrap();
        let mut pilot = OracleExpert::new(forest.clone(), &opts.sim).unwrap();
        for _ in 0..300 {
            let obs = v.observe().unwrap();
            let yaw = pilot.command_at(&obs.pose.unwrap());
            w.write_with_label(&obs, yaw, Some((yaw, "expert")))
                .unwrap();
            if v.command(yaw).unwrap() != Step::Continue {
                break;
            }
        }
        w.finish(None).unwrap();
        let session = Session::open(&dir).unwrap();
        let mut data = Dataset::default();
        let mut expert = OracleExpert::new(forest.clone(), &opts.sim).unwrap();
        reload_session(&opts, &session, &mut expert, &mut data).unwrap();
        // The truth: one expert through every saved pose in order, read at the kept frames;
        // an expert that saw only the kept frames gives other targets.
        let mut every = OracleExpert::new(forest.clone(), &opts.sim).unwrap();
        let mut kept_only = OracleExpert::new(forest, &opts.sim).unwrap();
        let (mut want, mut skipping) = (Vec::new(), Vec::new());
        for (i, row) in session.flown().iter().enumerate() {
            let pose = row.pose.unwrap();
            let parts = every.visible_parts(&pose).unwrap();
            if i % opts.keep_every == 0 {
                want.push((parts.avoid, parts.free));
                let p = kept_only.visible_parts(&pose).unwrap();
                skipping.push((p.avoid, p.free));
            }
        }
        let got: Vec<(f64, f64)> = data
            .y
            .iter()
            .copied()
            .zip(data.gate.iter().copied())
            .collect();
        assert_eq!(got, want);
        assert_ne!(got, skipping, "the memory must matter in this flight");
        assert_eq!(data.x.len(), want.len() * opts.spec.len());
    }
}
