//! The oracle expert labelling a simulator session (`relabel --expert`): the forest is rebuilt
//! from the session's seed and settings, and every frame without an expert label gets the
//! expert's command at its pose, appended to labels.csv at once (a killed run resumes). The
//! expert looks at every frame in flight order, labelled or not, because with `side_memory` its
//! label depends on the frames before.

use crate::session::{LabelWriter, Session, Source};
use crate::sim::{Forest, OracleExpert, SimSettings};
use crate::{Error, Result};
use std::sync::Arc;

/// What the expert did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Report {
    /// Labels added.
    pub added: usize,
    /// Frames of the session.
    pub frames: usize,
}

/// What the labelling tells its caller as it goes.
pub enum Event {
    /// A frame was looked at (labelled now, or already labelled by the expert).
    Frame(usize),
}

/// Labels every frame of `session` that has no expert label yet with the oracle expert.
pub fn run(session: &Session, on_event: &mut dyn FnMut(Event)) -> Result<Report> {
    let dir = session.dir();
    if session.meta.source != Source::Sim {
        return Err(Error::invalid(
            "session",
            format!(
                "{}: --expert needs a simulator session (source is {})",
                dir.display(),
                session.meta.source.as_str()
            ),
        ));
    }
    let meta_path = dir.join("session.json");
    let Some(seed) = session.meta.seed else {
        return Err(Error::parse(
            &meta_path,
            0,
            "session.json has no forest seed, so the expert cannot rebuild the forest",
        ));
    };
    let settings: SimSettings = if session.meta.vehicle.is_null() {
        SimSettings::default()
    } else {
        serde_json::from_value(session.meta.vehicle.clone()).map_err(|e| {
            Error::parse(
                &meta_path,
                0,
                format!("\"vehicle\" is not simulator settings: {e}"),
            )
        })?
    };
    settings.validate().map_err(|e| {
        Error::parse(
            &meta_path,
            0,
            format!("\"vehicle\" has invalid simulator settings: {e}"),
        )
    })?;
    let forest = Arc::new(Forest::generate(seed, &settings)?);
    let mut expert = OracleExpert::new(forest, &settings)?;
    let mut writer = LabelWriter::open(dir)?;
    let mut added = 0;
    for row in session.flown() {
        on_event(Event::Frame(row.frame));
        let labelled = session
            .labels()
            .get(&row.frame)
            .is_some_and(|l| l.labeller == "expert");
        let Some(pose) = row.pose else {
            if labelled {
                continue;
            }
            return Err(Error::parse(
                dir.join("flown.csv"),
                0,
                format!(
                    "frame {} has no pose, so the expert cannot label it",
                    row.frame
                ),
            ));
        };
        // Every frame, in order: an expert with side memory labels from the flight so far.
        let yaw = expert.command_at(&pose);
        if labelled {
            continue;
        }
        writer.append(row.frame, yaw, "expert")?;
        added += 1;
    }
    writer.sync()?;
    Ok(Report {
        added,
        frames: session.frame_count(),
    })
}
