//! The one AR.Drone 2.0 flight of `fly --drone` and `record --drone`: flat trim, take-off and
//! climb, the start key, then forward at a constant pitch through [`crate::flight::run`] with a
//! pluggable [`DronePilot`] (a model, or a person in the cockpit), the session (frames,
//! flown.csv, labels.csv for a person, navdata.csv) saved as it flies, and a landing however the
//! flight ends.

mod logged;
mod pilots;
mod report;
mod watch;

pub use pilots::{ModelPilot, PersonPilot, ViewFactory};
pub use report::{land_reason_name, Event, Failure, Phase, Report, SessionReport};
pub use watch::{
    Borrowed, FrameRate, ViewThrottle, WatchStatus, Watched, Watcher, WatcherFactory, VIEW_PERIOD,
};

use crate::drone::client::{install_safety_hooks, DroneConfig, StatusHandle};
use crate::drone::navdata::state;
use crate::drone::navlog::FlightPhase;
use crate::drone::setup;
use crate::drone::vehicle::{DroneKeys, DroneSettings, DroneVehicle, KeyAction};
use crate::flight::{Ending, NoRecorder, Recorder, Vehicle};
use crate::policy::{ForwardFlag, PilotInput};
use crate::session::Pilot;
use crate::stop::StopHandle;
use crate::{Error, Result};
use logged::{Logged, PhasedRecorder, Recording};
use report::at;
use std::cell::Cell;
use std::path::PathBuf;
use std::rc::Rc;
use std::time::{Duration, Instant};

/// Horizontal field of view of the AR.Drone 2.0 front camera, degrees: the simulator's default
/// camera, after the ROS AR.Drone simulator's model of it.
pub const HFOV_DEG: f64 = 81.0;

/// The flight settings shared by `fly --drone` and `record --drone` (checked by [`Options::new`]).
#[derive(Clone, Debug)]
pub struct Options {
    /// The connection (address, ports, frame size).
    pub config: DroneConfig,
    /// Forward pitch in (0, 1].
    pub pitch: f32,
    /// Altitude to climb to, metres.
    pub altitude_m: f32,
    /// End the forward flight after this long.
    pub max: Option<Duration>,
    /// The --max-seconds flag as given (for session.json).
    pub max_seconds: Option<f64>,
    /// Fly forward right after the climb.
    pub start_now: bool,
    /// The session directory, if the flight is saved.
    pub output: Option<PathBuf>,
    /// Replace a session already in the output directory.
    pub overwrite: bool,
}

impl Options {
    /// Checks the values (defaults: pitch 0.1, altitude 1.0 m, no time limit).
    pub fn new(
        config: DroneConfig,
        altitude_m: Option<f32>,
        pitch: Option<f32>,
        start_now: bool,
        max_seconds: Option<f64>,
    ) -> Result<Options> {
        let pitch = pitch.unwrap_or(0.1);
        if !(pitch.is_finite() && pitch > 0.0 && pitch <= 1.0) {
            return Err(Error::invalid("--pitch", format!("{pitch} (0 < P <= 1)")));
        }
        let altitude_m = altitude_m.unwrap_or(1.0);
        if !(altitude_m.is_finite() && (0.0..=5.0).contains(&altitude_m)) {
            return Err(Error::invalid(
                "--altitude",
                format!("{altitude_m} m (0 <= M <= 5)"),
            ));
        }
        let max = match max_seconds {
            Some(s) if !(s.is_finite() && s > 0.0) => {
                return Err(Error::invalid("--max-seconds", format!("{s} (S > 0)")))
            }
            Some(s) => Some(Duration::from_secs_f64(s)),
            None => None,
        };
        Ok(Options {
            config,
            pitch,
            altitude_m,
            max,
            max_seconds,
            start_now,
            output: None,
            overwrite: false,
        })
    }
}

/// What the forward flight gets from the shared part.
pub struct Forward<'a> {
    /// The drone (with navdata logging, the time limit and the forward switch applied).
    pub vehicle: &'a mut dyn Vehicle,
    /// The session, or nothing.
    pub recorder: &'a mut dyn Recorder,
    /// Lands or cuts the drone from the pilot's keys.
    pub stop: StopHandle,
    /// Forward flight on or off (the pilot's start/stop key); read before each command.
    pub forward: ForwardFlag,
    /// The drone's state for a view.
    pub status: StatusHandle,
}

/// Who steers the drone's yaw in forward flight.
pub trait DronePilot {
    /// Who flew, for session.json (a model, or a person with a device).
    fn session_pilot(&self) -> Pilot;

    /// Whether the vehicle reads the keys during the forward flight (false when the pilot
    /// reads the terminal itself and applies them to [`Forward::stop`]).
    fn vehicle_reads_keys(&self) -> bool;

    /// A start or quit from a device other than the terminal (a gamepad) while hovering.
    fn poll_start(&mut self) -> Option<PilotInput> {
        None
    }

    /// Flies forward until the vehicle, the pilot or an error ends the flight.
    fn fly(&mut self, forward: Forward<'_>) -> Result<(Ending, usize)>;
}

/// Flies the drone with `pilot`, reading the start and safety keys from `keys` (`None`: no
/// keys, with [`Options::start_now`]); `on_event` hears progress, and an error from it ends the
/// flight. `Err` only when nothing flew (the session or the connection failed).
pub fn run(
    opts: &Options,
    pilot: &mut dyn DronePilot,
    keys: Option<Box<dyn DroneKeys>>,
    on_event: &mut dyn FnMut(Event<'_>) -> Result<()>,
) -> std::result::Result<Report, Failure> {
    install_safety_hooks().map_err(at(Phase::Connect))?;
    let reads_keys = keys.is_some();
    let ip = opts.config.address;
    let mut config = opts.config.clone();
    // The drone's ceiling defaults to 3 m: set it above the altitude asked for.
    config.setup.altitude_max_mm = setup::ceiling_mm(opts.altitude_m);
    let settings = DroneSettings {
        config,
        forward_pitch: opts.pitch,
        altitude_m: opts.altitude_m,
        ..DroneSettings::default()
    };
    let mut recording = match &opts.output {
        Some(dir) => Some(
            Recording::create(dir, opts, pilot.session_pilot(), &settings)
                .map_err(at(Phase::CreateSession))?,
        ),
        None => None,
    };
    let c = &settings.config;
    on_event(Event::Progress(&format!(
        "drone {ip}: AT udp/{}, navdata udp/{}, video tcp/{}: connecting",
        c.at_port, c.navdata_port, c.video_port
    )))
    .map_err(at(Phase::Caller))?;
    let mut vehicle = match DroneVehicle::connect(settings) {
        Ok(v) => v,
        Err(e) => {
            if let Some(r) = &mut recording {
                // Keep the (empty) session consistent: it ended before it flew.
                let _ = r.finish(Some(Ending::LinkLost));
            }
            return Err(Failure {
                phase: Phase::Connect,
                error: e,
            });
        }
    };
    vehicle.set_keys(keys);
    on_event(Event::Progress(&format!(
        "configured: {}",
        vehicle.drone().config().setup.describe()
    )))
    .map_err(at(Phase::Caller))?;
    on_event(Event::Connected).map_err(at(Phase::Caller))?;
    let mut flown = Flown::default();
    let result = fly(
        &mut vehicle,
        pilot,
        recording.as_mut(),
        opts,
        reads_keys,
        &mut flown,
        on_event,
    );
    // However the flight went, the drone lands before anything else happens.
    let status = vehicle.status();
    let landing = if flown.land_attempted && (status.landed() || result.is_err()) {
        // Landed, or the vehicle already tried to for the whole land timeout.
        Ok(())
    } else {
        let _ = on_event(Event::Progress("landing"));
        vehicle.land().map_err(at(Phase::Landing))
    };
    let _ = on_event(Event::Landed);
    let status = vehicle.status();
    let ending = match &result {
        Ok(e) => *e,
        Err(_) if status.safety_landing.is_some() => Some(Ending::LinkLost),
        Err(_) => Some(Ending::Stopped),
    };
    let saved = recording
        .as_mut()
        .map(|r| r.finish(ending).map_err(at(Phase::SaveSession)));
    let failure = result
        .err()
        .or(landing.err())
        .or(saved.and_then(|s| s.err()));
    Ok(Report {
        frames: flown.frames,
        forward_s: flown.forward_s,
        ending,
        status,
        session: recording.as_ref().map(Recording::report),
        failure,
    })
}

/// What the flight did, filled in as it goes (also when it fails).
#[derive(Default)]
struct Flown {
    frames: usize,
    forward_s: f64,
    land_attempted: bool,
}

/// Take-off, the start key, the forward flight; returns how it ended.
fn fly(
    vehicle: &mut DroneVehicle,
    pilot: &mut dyn DronePilot,
    recording: Option<&mut Recording>,
    opts: &Options,
    reads_keys: bool,
    flown: &mut Flown,
    on_event: &mut dyn FnMut(Event<'_>) -> Result<()>,
) -> std::result::Result<Option<Ending>, Failure> {
    let mut say = |msg: &str| on_event(Event::Progress(msg)).map_err(at(Phase::Caller));
    // After a crash or a motor cut the drone stays in emergency until it is cleared (issue 11).
    let drone = vehicle.drone();
    if let Some(bits) = drone
        .clear_emergency(EMERGENCY_CLEAR_TIMEOUT)
        .map_err(at(Phase::Preflight))?
    {
        say(&format!(
            "the drone was in emergency (state bits set: {}): cleared it on the ground \
             (REF bit 8 toggled until state bit 31 dropped)",
            state::names(bits & REPORTED_FAULTS).join(" ")
        ))?;
    }
    say("pre-flight check: navdata, video, battery, faults")?;
    if !preflight(vehicle.drone()).map_err(at(Phase::Preflight))? {
        // A signal on the ground: nothing to land.
        return Ok(Some(Ending::Stopped));
    }
    say("flat trim and take-off")?;
    if let Some(reason) = vehicle.takeoff().map_err(at(Phase::TakeOff))? {
        // A stop asked for during the take-off or the climb: the shared part lands.
        say(&format!("{} during the take-off: landing", reason.name()))?;
        return Ok(Some(Ending::Stopped));
    }
    let st = vehicle.status();
    let demo = st.navdata.as_ref().and_then(|n| n.demo);
    say(&format!(
        "airborne at {:.2} m, battery {} %",
        demo.map_or(0.0, |d| f64::from(d.altitude_mm) / 1000.0),
        demo.map_or(0, |d| d.battery_percent)
    ))?;
    if !opts.start_now {
        say("hovering: space or Enter starts forward flight, q or Esc lands, ! cuts the motors")?;
        if let Some(ending) = wait_for_start(vehicle, pilot).map_err(at(Phase::Hover))? {
            return Ok(Some(ending));
        }
    }
    say("forward: q or Esc lands, ! cuts the motors")?;
    vehicle.set_read_keys(reads_keys && pilot.vehicle_reads_keys());
    let start = Instant::now();
    let phase = Rc::new(Cell::new(FlightPhase::Hover));
    let mut phased;
    let (recorder, log): (&mut dyn Recorder, _) = match recording {
        Some(r) => {
            phased = PhasedRecorder {
                session: &mut r.session,
                phase: Rc::clone(&phase),
            };
            (&mut phased, Some(&mut r.navlog))
        }
        None => (&mut NoRecorder, None),
    };
    let stop = vehicle.stop_handle();
    let status = vehicle.drone().status_handle();
    let forward = ForwardFlag::new();
    let mut logged = Logged::new(
        vehicle,
        log,
        opts.max.map(|m| start + m),
        forward.clone(),
        phase,
    );
    let result = pilot.fly(Forward {
        vehicle: &mut logged,
        recorder,
        stop,
        forward,
        status,
    });
    flown.land_attempted = logged.land_attempted;
    flown.forward_s = start.elapsed().as_secs_f64();
    flown.frames = logged.frames;
    let (ending, frames) = result.map_err(at(Phase::Forward))?;
    flown.frames = frames;
    // The loop ended after recording its last frame: that frame's navdata row follows.
    logged.flush_pending().map_err(at(Phase::SaveSession))?;
    Ok(Some(ending))
}

/// How long [`fly`] toggles REF bit 8 to clear a latched emergency before giving up.
pub const EMERGENCY_CLEAR_TIMEOUT: Duration = Duration::from_secs(5);

/// The state bits named when an emergency is cleared: emergency and every fault or alarm.
pub const REPORTED_FAULTS: u32 = state::EMERGENCY
    | state::LAND_FAULTS
    | state::USER_EL
    | state::WIND
    | state::VBAT_LOW
    | state::COM_LOST;

/// Windows of [`PREFLIGHT_WINDOW`] the gate waits for before it refuses the take-off (the
/// first frame takes a moment: the video connection, an IDR).
pub const PREFLIGHT_WINDOWS: u32 = 5;

/// One measurement window of the pre-flight gate before take-off.
pub const PREFLIGHT_WINDOW: Duration = Duration::from_secs(1);

/// The pre-flight gate of [`crate::drone::safety::gate`] before take-off: up to
/// [`PREFLIGHT_WINDOWS`] windows, each judged whole; fails naming each rule of the last one.
/// `Ok(false)`: a terminating signal came first (no take-off, and not an error).
fn preflight(drone: &crate::drone::client::Drone) -> Result<bool> {
    let mut failed = Vec::new();
    for _ in 0..PREFLIGHT_WINDOWS {
        if crate::stop::signalled() {
            return Ok(false);
        }
        failed = drone.preflight(PREFLIGHT_WINDOW).1;
        if failed.is_empty() {
            return Ok(true);
        }
    }
    let limits = drone.config().limits;
    let why: Vec<String> = failed.iter().map(|f| f.describe(&limits)).collect();
    Err(Error::Link(format!(
        "refusing take-off: {}",
        why.join("; ")
    )))
}

/// Hovers until the start key; `Some(ending)` when the flight must end instead.
fn wait_for_start(
    vehicle: &mut DroneVehicle,
    pilot: &mut dyn DronePilot,
) -> Result<Option<Ending>> {
    let stop = vehicle.stop_handle();
    loop {
        if stop.reason().is_some() {
            return Ok(Some(Ending::Stopped));
        }
        let st = vehicle.status();
        if st.state() & state::EMERGENCY != 0 {
            return Ok(Some(Ending::Collision));
        }
        if st.safety_landing.is_some() || !st.want_air {
            return Ok(Some(Ending::LinkLost));
        }
        match pilot.poll_start() {
            Some(PilotInput::ToggleFlight) => return Ok(None),
            Some(PilotInput::Quit) => return Ok(Some(Ending::Stopped)),
            _ => {}
        }
        match vehicle.poll_key(Duration::from_millis(50))? {
            Some(KeyAction::Start) => return Ok(None),
            Some(KeyAction::Land) => return Ok(Some(Ending::Stopped)),
            Some(KeyAction::Emergency) => {
                vehicle.drone().emergency();
                return Ok(Some(Ending::Stopped));
            }
            None => {}
        }
    }
}
