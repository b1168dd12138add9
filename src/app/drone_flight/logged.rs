//! The drone vehicle as the forward flight sees it ([`Logged`]: a navdata row per recorded
//! frame, the pilot's forward switch, a time limit) and the session it writes ([`Recording`]).

use super::{Options, SessionReport, HFOV_DEG};
use crate::drone::navlog::{FlightPhase, NavRow, NavdataLog};
use crate::drone::safety::HoverReason;
use crate::drone::vehicle::{DroneSettings, DroneVehicle};
use crate::flight::{Ending, Observation, Recorder, Step, Vehicle};
use crate::policy::ForwardFlag;
use crate::session::{Camera, Pilot, SessionMeta, SessionWriter, Source};
use crate::Result;
use std::cell::Cell;
use std::path::Path;
use std::rc::Rc;
use std::time::Instant;

/// The drone vehicle with a navdata row logged per recorded frame, the pilot's forward switch
/// and an optional time limit.
pub(super) struct Logged<'a> {
    vehicle: &'a mut DroneVehicle,
    log: Option<&'a mut NavdataLog>,
    pending: Option<(usize, f64, NavRow)>,
    deadline: Option<Instant>,
    forward: ForwardFlag,
    phase: Rc<Cell<FlightPhase>>,
    /// Whether the vehicle has landed (or tried to) on its own.
    pub land_attempted: bool,
    /// Frames commanded (the loop records each frame before commanding it).
    pub frames: usize,
}

impl<'a> Logged<'a> {
    /// Wraps `vehicle`, logging navdata to `log` and ending the flight at `deadline`.
    /// `phase` is set to each observed frame's flight phase (for [`PhasedRecorder`]).
    pub fn new(
        vehicle: &'a mut DroneVehicle,
        log: Option<&'a mut NavdataLog>,
        deadline: Option<Instant>,
        forward: ForwardFlag,
        phase: Rc<Cell<FlightPhase>>,
    ) -> Self {
        Logged {
            vehicle,
            log,
            pending: None,
            deadline,
            forward,
            phase,
            land_attempted: false,
            frames: 0,
        }
    }

    /// Appends the navdata row of the last observed frame, if it is still pending.
    pub fn flush_pending(&mut self) -> Result<()> {
        if let (Some(log), Some((i, t, row))) = (&mut self.log, self.pending.take()) {
            log.append(i, t, &row)?;
        }
        Ok(())
    }
}

impl Vehicle for Logged<'_> {
    fn observe(&mut self) -> Result<Observation> {
        let obs = self.vehicle.observe()?;
        let status = self.vehicle.status();
        // Forward flight: in the air with the forward switch on (as the last command flew it)
        // and no safety hover (navdata or video silent); anything else is a hover frame, which
        // is not training data.
        let safety_hover = matches!(
            status.hover,
            Some(HoverReason::NavdataSilent | HoverReason::VideoSilent)
        );
        let phase = if self.forward.is_on() && status.want_air && !safety_hover {
            FlightPhase::Forward
        } else {
            FlightPhase::Hover
        };
        self.phase.set(phase);
        if self.log.is_some() {
            let row = NavRow {
                phase: Some(phase),
                ..NavRow::of(&status)
            };
            self.pending = Some((obs.index, obs.t_s, row));
        }
        Ok(obs)
    }

    fn command(&mut self, yaw: f32) -> Result<Step> {
        self.frames += 1;
        // The recorder has written this frame: its navdata row follows it.
        self.flush_pending()?;
        self.vehicle.set_forward(self.forward.is_on());
        let step = self.vehicle.command(yaw);
        match step {
            Ok(Step::Continue) => {}
            _ => {
                // DroneVehicle lands before it reports the end (or fails landing).
                self.land_attempted = true;
                return step;
            }
        }
        if self.deadline.is_some_and(|d| Instant::now() >= d) {
            self.land_attempted = true;
            self.vehicle.land()?;
            return Ok(Step::Done(Ending::Timeout));
        }
        step
    }
}

/// The session's recorder that labels only forward flight: every frame is written with the
/// command flown, but a demonstrator's label only for frames of [`FlightPhase::Forward`].
pub(super) struct PhasedRecorder<'a> {
    /// The session.
    pub session: &'a mut SessionWriter,
    /// The phase of the frame being recorded, set by [`Logged`].
    pub phase: Rc<Cell<FlightPhase>>,
}

impl Recorder for PhasedRecorder<'_> {
    fn record(&mut self, obs: &Observation, yaw: f32) -> Result<()> {
        match self.phase.get() {
            FlightPhase::Forward => self.session.write(obs, yaw, false),
            FlightPhase::Hover => self.session.write_with_label(obs, yaw, None),
        }
        .map(|_| ())
    }
}

/// The session being written: frames and flown.csv (labels.csv for a person), and navdata.csv.
pub(super) struct Recording {
    /// Frames, flown.csv and labels.csv.
    pub session: SessionWriter,
    /// navdata.csv.
    pub navlog: NavdataLog,
}

impl Recording {
    /// Creates the session in `dir` with the flight's settings in session.json.
    pub fn create(
        dir: &Path,
        opts: &Options,
        pilot: Pilot,
        settings: &DroneSettings,
    ) -> Result<Recording> {
        let (width, height) = settings.config.frame_size;
        let camera = Camera {
            width,
            height,
            hfov_deg: HFOV_DEG,
        };
        let mut meta = SessionMeta::new(Source::Drone, camera, pilot);
        let c = &settings.config;
        meta.vehicle = serde_json::json!({
            "drone": c.address.to_string(),
            "at_port": c.at_port,
            "navdata_port": c.navdata_port,
            "video_port": c.video_port,
            "forward_pitch": settings.forward_pitch,
            "altitude_m": settings.altitude_m,
            "max_seconds": opts.max_seconds,
        });
        let session = SessionWriter::create(dir, meta, opts.overwrite)?;
        let navlog = NavdataLog::create(dir)?;
        Ok(Recording { session, navlog })
    }

    /// Syncs navdata.csv and finishes the session with `ending`.
    pub fn finish(&mut self, ending: Option<Ending>) -> Result<()> {
        self.navlog.sync()?;
        self.session.finish(ending)?;
        Ok(())
    }

    /// What was saved.
    pub fn report(&self) -> SessionReport {
        SessionReport {
            dir: self.session.dir().to_path_buf(),
            frames: self.session.frames_written(),
            navdata_rows: self.navlog.rows(),
        }
    }
}
