//! Labelled frames for fitting a model (`train`, DAgger): gathered from session directories
//! (their labels.csv, features from the session's feature cache) and FEATURES.npy matrices with
//! their LABELS.npy, and the one rule for the target of a model flown with a heading hold.

use crate::features::{cache::cached_features, FeatureSpec};
use crate::npy::{read_matrix_f32, read_vector_f64};
use crate::policy::HeadingHold;
use crate::session::{Session, Source};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// The training target of an expert's label at `heading_rad` for a model flown with `hold`: a
/// model flown with a heading hold learns the label less the hold (its command adds the hold
/// back), a model without one learns the label itself.
pub fn training_target(label: f64, heading_rad: f64, hold: Option<HeadingHold>) -> f64 {
    label - hold.map_or(0.0, |h| f64::from(h.command(heading_rad)))
}

/// Training frames gathered from all inputs.
#[derive(Clone, Debug, Default)]
pub struct TrainingSet {
    /// Row-major features.
    pub x: Vec<f32>,
    /// Features per frame.
    pub d: usize,
    /// Labels.
    pub y: Vec<f64>,
    /// The inputs, as given.
    pub sources: Vec<String>,
    /// Highest DAgger iteration seen in the sessions.
    pub dagger_iteration: Option<u32>,
    /// The heading at each labelled frame, where the session records it
    /// ([`super::headings::session_headings`]: the simulator's pose, the drone's navdata psi).
    pub headings: Vec<Option<f64>>,
    /// The simulator settings every input was flown in, when all are simulator sessions flown
    /// in the same settings (`None` otherwise): what `sudav compare` checks a model against.
    pub sim_settings: Option<serde_json::Value>,
}

impl TrainingSet {
    /// The targets of a model flown with `hold` ([`training_target`] of every label); `model`
    /// names the model in the error when a frame has no heading.
    pub fn targets(&self, hold: Option<HeadingHold>, model: &Path) -> Result<Vec<f64>> {
        let Some(h) = hold else {
            return Ok(self.y.clone());
        };
        self.y
            .iter()
            .zip(&self.headings)
            .enumerate()
            .map(|(i, (&label, heading))| match heading {
                Some(heading) => Ok(training_target(label, *heading, Some(h))),
                None => Err(Error::invalid(
                    "training frames",
                    format!(
                        "{} is flown with a heading hold (gain {}) and learns each label less \
                         the hold, but new frame {i} has no heading (simulator sessions and \
                         drone sessions with navdata.csv record it)",
                        model.display(),
                        h.gain_per_rad
                    ),
                )),
            })
            .collect()
    }
}

/// What gathering tells its caller.
pub enum Event<'a> {
    /// Something the user should know that does not stop the gathering.
    Warning(&'a str),
}

/// Whether `p` names a `.npy` matrix (else a session directory).
pub fn is_npy(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy"))
}

/// `(frame, yaw, heading)` of the labelled frames and the DAgger iteration of a session.
type SessionLabels = (Vec<(usize, f64, Option<f64>)>, Option<u32>);

/// The labelled frames of a session: `(frame, yaw)` from `labels.csv` (a later row for the same
/// frame replaces an earlier one), and the session's DAgger iteration.
fn session_labels(
    dir: &Path,
    keep_every: Option<usize>,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<SessionLabels> {
    let session = Session::open(dir)?;
    for w in &session.warnings {
        on_event(Event::Warning(&w.to_string()));
    }
    // The heading the policy flew with: the simulator's pose, or the drone's navdata psi.
    let headings = super::headings::session_headings(&session)?;
    let labels = session
        .labels()
        .iter()
        .filter(|(&f, _)| f.is_multiple_of(keep_every.unwrap_or(1).max(1)))
        .map(|(&f, l)| {
            let heading = headings.get(f).copied().flatten();
            (f, f64::from(l.yaw), heading)
        })
        .collect();
    Ok((labels, session.meta.dagger_iteration))
}

/// The features of the labelled frames `lab` from the features `session` stores, when it
/// stores them with `spec` for every one of those frames; `None` when a session with frames
/// should compute them from its frames instead. Of a session without frames, `keep_every`
/// `None` takes the labelled frames it stores (dropping the others from `lab`, with a warning);
/// a frame it cannot give is otherwise an error naming the session and what is missing.
fn stored_rows(
    session: &Session,
    lab: &mut Vec<(usize, f64, Option<f64>)>,
    spec: &FeatureSpec,
    keep_every: Option<usize>,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<Option<Vec<f32>>> {
    let stored = session.stored_features()?;
    let dir = session.dir().display();
    let Some(stored) = stored else {
        if session.has_frames() {
            return Ok(None);
        }
        return Err(Error::invalid(
            "session",
            format!(
                "{dir} was written without its frames and stores no features (its writer was \
                 killed before the flight finished?)"
            ),
        ));
    };
    if stored.spec != *spec {
        if session.has_frames() {
            return Ok(None);
        }
        return Err(Error::invalid(
            "session",
            format!(
                "{dir} was written without its frames and stores features of another feature \
                 spec than this one ({} features against {}): train with the spec of the run \
                 that wrote it",
                stored.spec.len(),
                spec.len()
            ),
        ));
    }
    let every = stored.frames.get(1).map_or(1, |f| f - stored.frames[0]);
    if !session.has_frames() && keep_every.is_none() {
        let before = lab.len();
        lab.retain(|&(frame, _, _)| stored.row(frame).is_some());
        if lab.len() < before {
            on_event(Event::Warning(&format!(
                "{dir} was written without its frames and stores the features of one frame in \
                 {every}: {} of its {before} labelled frames are used",
                lab.len()
            )));
        }
    }
    let mut x = Vec::with_capacity(lab.len() * spec.len());
    for &(frame, _, _) in lab.iter() {
        match stored.row(frame) {
            Some(row) => x.extend_from_slice(row),
            None if session.has_frames() => return Ok(None),
            None => {
                let asked = keep_every.unwrap_or(1);
                return Err(Error::invalid(
                    "session",
                    format!(
                        "{dir} was written without its frames and stores the features of one \
                         frame in {every} only, but frame {frame} has a label (--keep-every \
                         {asked}): train with --keep-every {every}, or without --keep-every"
                    ),
                ));
            }
        }
    }
    Ok(Some(x))
}

/// A progress callback for one session's feature extraction (frames done since the last call);
/// dropped when that session's features are ready.
pub type Progress = Box<dyn Fn(usize) + Sync>;

/// Reads every input with `spec` (features of sessions, reporting to the progress callback
/// `progress` makes for each; of a session only the labelled frames whose number is a multiple
/// of `keep_every`, as DAgger keeps them, or with `None` every labelled frame it can give: of a
/// session written without frames, those whose features it stores) and checks they agree on
/// the number of features.
pub fn gather(
    inputs: &[PathBuf],
    labels: &[PathBuf],
    spec: &FeatureSpec,
    keep_every: Option<usize>,
    progress: &dyn Fn(&Path) -> Progress,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<TrainingSet> {
    let n_npy = inputs.iter().filter(|p| is_npy(p)).count();
    if n_npy != labels.len() {
        return Err(Error::invalid(
            "--labels",
            format!(
                "{n_npy} FEATURES.npy input(s) but {} --labels file(s); give one LABELS.npy per \
                 matrix",
                labels.len()
            ),
        ));
    }
    let mut set = TrainingSet::default();
    let mut label_files = labels.iter();
    // `None` until an input is read; then the settings all inputs share, `Some(None)` if any
    // input is not a simulator session or the settings differ.
    let mut shared: Option<Option<serde_json::Value>> = None;
    for input in inputs {
        let (rows, d, y, headings) = if is_npy(input) {
            let (x, d) = read_matrix_f32(input)?;
            let lp = label_files
                .next()
                .ok_or_else(|| Error::invalid("--labels", "missing --labels"))?;
            let y = read_vector_f64(lp)?;
            // The same rule as labels.csv: a yaw label is a command in [-1, 1].
            if let Some((i, v)) = y
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && (-1.0..=1.0).contains(*v)))
            {
                return Err(Error::parse(
                    lp,
                    0,
                    format!("label {i}: {v} is outside [-1, 1]"),
                ));
            }
            if y.len() * d != x.len() {
                return Err(Error::invalid(
                    "--labels",
                    format!(
                        "{} frames in {} but {} labels in {}",
                        x.len() / d.max(1),
                        input.display(),
                        y.len(),
                        lp.display()
                    ),
                ));
            }
            let headings = vec![None; y.len()];
            shared = Some(None);
            (x, d, y, headings)
        } else {
            let (mut lab, it) = session_labels(input, keep_every, on_event)?;
            if lab.is_empty() {
                on_event(Event::Warning(&format!(
                    "{} has no labelled frames (labels.csv); skipped",
                    input.display()
                )));
                continue;
            }
            set.dagger_iteration = set.dagger_iteration.max(it);
            let done = progress(input);
            let session = Session::open(input)?;
            let settings = (session.meta.source == Source::Sim && session.meta.vehicle.is_object())
                .then(|| session.meta.vehicle.clone());
            shared = Some(match shared {
                None => settings,
                Some(earlier) => earlier.filter(|e| Some(e) == settings.as_ref()),
            });
            if let Some(rows) = stored_rows(&session, &mut lab, spec, keep_every, on_event)? {
                done(lab.len());
                drop(done);
                let y = lab.iter().map(|&(_, yaw, _)| yaw).collect();
                let headings = lab.iter().map(|&(_, _, h)| h).collect();
                (rows, spec.len(), y, headings)
            } else {
                let frames = session.frame_paths();
                let size = (session.meta.camera.width, session.meta.camera.height);
                let cached = cached_features(input, &frames, size, spec, &*done)?;
                drop(done);
                if let Some(why) = &cached.not_cached {
                    on_event(Event::Warning(&format!(
                        "the features of {} are not cached (computed again next time): {why}",
                        input.display()
                    )));
                }
                let m = cached.matrix;
                let mut x = Vec::with_capacity(lab.len() * m.cols);
                let mut y = Vec::with_capacity(lab.len());
                let mut headings = Vec::with_capacity(lab.len());
                for (frame, yaw, heading) in lab {
                    if frame >= m.rows {
                        return Err(Error::parse(
                            input.join("labels.csv"),
                            0,
                            format!(
                                "label for frame {frame}, but the session has {} frames",
                                m.rows
                            ),
                        ));
                    }
                    x.extend_from_slice(m.row(frame));
                    y.push(yaw);
                    headings.push(heading);
                }
                (x, m.cols, y, headings)
            }
        };
        if set.d != 0 && d != set.d {
            return Err(Error::invalid(
                "inputs",
                format!(
                    "{} has {d} features per frame, earlier inputs {} (made with another feature \
                     spec?)",
                    input.display(),
                    set.d
                ),
            ));
        }
        set.d = d;
        set.x.extend_from_slice(&rows);
        set.y.extend_from_slice(&y);
        set.headings.extend(headings);
        set.sources.push(input.display().to_string());
    }
    set.sim_settings = shared.flatten();
    Ok(set)
}
