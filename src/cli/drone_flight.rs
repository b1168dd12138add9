//! The one AR.Drone 2.0 flight of `sudav fly --drone` and `sudav record --drone`: flat trim,
//! take-off and climb, the start key, then forward at a constant pitch through
//! [`sudav::flight::run`] with a pluggable pilot (a model, or a person in the cockpit), the
//! session (frames, flown.csv, labels.csv for a person, navdata.csv) saved as it flies, and a
//! landing however the flight ends.

use anyhow::{bail, Context};
use crossterm::event::{self, Event, KeyCode, KeyEventKind};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use sudav::drone::client::{install_safety_hooks, interrupt_requested, DroneConfig, Status};
use sudav::drone::navdata::state;
use sudav::drone::navlog::{NavRow, NavdataLog};
use sudav::drone::safety::LandReason;
use sudav::drone::vehicle::{key_action, DroneSettings, DroneVehicle, KeyAction, StopHandle};
use sudav::flight::{Ending, NoRecorder, Observation, Recorder, Step, Vehicle};
use sudav::policy::{ForwardFlag, PilotInput};
use sudav::session::{Camera, Pilot, SessionMeta, SessionWriter, Source};
use sudav::sim::metrics::ending_name;

/// Horizontal field of view of the AR.Drone 2.0 front camera, degrees (as the simulator's).
pub const HFOV_DEG: f64 = 92.0;

/// The flight flags shared by `fly --drone` and `record --drone`.
#[derive(clap::Args, Clone, Debug)]
pub struct FlightArgs {
    /// Altitude to climb to after take-off, metres (with --drone; default 1.0; 0 = stay at the
    /// take-off height).
    #[arg(long, value_name = "M")]
    pub altitude: Option<f32>,
    /// Forward pitch in (0, 1], a fraction of the drone's maximum tilt (with --drone; default
    /// 0.1, a slow walk).
    #[arg(long, value_name = "P")]
    pub pitch: Option<f32>,
    /// Start forward flight right after the climb instead of waiting for space or Enter (with
    /// --drone; for tests and scripted runs; needed when stdin is not a terminal).
    #[arg(long)]
    pub start_now: bool,
    /// End the forward flight after this many seconds and land (with --drone; default: fly
    /// until q, Esc, Ctrl-C or a safety rule ends it).
    #[arg(long, value_name = "S")]
    pub max_seconds: Option<f64>,
}

impl FlightArgs {
    /// The flags given, by name, for refusing them where they do not apply.
    pub fn given(&self) -> [(&'static str, bool); 4] {
        [
            ("--altitude", self.altitude.is_some()),
            ("--pitch", self.pitch.is_some()),
            ("--start-now", self.start_now),
            ("--max-seconds", self.max_seconds.is_some()),
        ]
    }
}

/// The flight settings shared by `fly --drone` and `record --drone` (checked by [`Options::new`]).
pub struct Options {
    /// The connection (address, ports, frame size).
    pub config: DroneConfig,
    /// Forward pitch in (0, 1].
    pub pitch: f32,
    /// Altitude to climb to, metres.
    pub altitude: f32,
    /// End the forward flight after this long.
    pub max: Option<Duration>,
    /// The --max-seconds flag as given (for session.json).
    pub max_seconds: Option<f64>,
    /// Fly forward right after the climb.
    pub start_now: bool,
    /// Print the summary as JSON.
    pub json: bool,
    /// The session directory, if the flight is saved.
    pub output: Option<PathBuf>,
    /// Replace a session already in the output directory.
    pub overwrite: bool,
}

impl Options {
    /// Checks the flags (defaults: pitch 0.1, altitude 1.0 m) and that the start key can be read.
    pub fn new(config: DroneConfig, flight: &FlightArgs) -> anyhow::Result<Options> {
        let FlightArgs {
            altitude,
            pitch,
            start_now,
            max_seconds,
        } = *flight;
        let pitch = pitch.unwrap_or(0.1);
        if !(pitch.is_finite() && pitch > 0.0 && pitch <= 1.0) {
            bail!("invalid --pitch: {pitch} (0 < P <= 1)");
        }
        let altitude = altitude.unwrap_or(1.0);
        if !(altitude.is_finite() && (0.0..=5.0).contains(&altitude)) {
            bail!("invalid --altitude: {altitude} m (0 <= M <= 5)");
        }
        let max = match max_seconds {
            Some(s) if !(s.is_finite() && s > 0.0) => bail!("invalid --max-seconds: {s} (S > 0)"),
            Some(s) => Some(Duration::from_secs_f64(s)),
            None => None,
        };
        if !std::io::stdin().is_terminal() && !start_now {
            bail!(
                "stdin is not a terminal, so the start key cannot be read: pass --start-now to \
                 fly forward right after the climb"
            );
        }
        Ok(Options {
            config,
            pitch,
            altitude,
            max,
            max_seconds,
            start_now,
            json: false,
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
}

/// Who steers the drone's yaw in forward flight.
pub trait DronePilot {
    /// Who flew, for session.json (a model, or a person with a device).
    fn session_pilot(&self) -> Pilot;

    /// Whether the shared part reads q / Esc / Ctrl-C / `!` from the terminal during the forward
    /// flight (false when the pilot reads the terminal itself and applies them to
    /// [`Forward::stop`]).
    fn vehicle_reads_keys(&self) -> bool;

    /// A start or quit from a device other than the terminal (a gamepad) while hovering.
    fn poll_start(&mut self) -> Option<PilotInput> {
        None
    }

    /// Flies forward until the vehicle, the pilot or an error ends the flight.
    fn fly(&mut self, forward: Forward<'_>) -> sudav::Result<(Ending, usize)>;
}

/// Runs the drone flight with `pilot` (the whole of `fly --drone` / `record --drone`).
pub fn run(opts: Options, pilot: &mut dyn DronePilot) -> anyhow::Result<()> {
    install_safety_hooks();
    let tty = std::io::stdin().is_terminal();
    let ip = opts.config.address;
    let settings = DroneSettings {
        config: opts.config.clone(),
        forward_pitch: opts.pitch,
        altitude_m: opts.altitude,
        read_keys: tty,
        ..DroneSettings::default()
    };
    let mut recording = match &opts.output {
        Some(dir) => Some(Recording::create(
            dir,
            &opts,
            pilot.session_pilot(),
            &settings,
        )?),
        None => None,
    };
    let c = &settings.config;
    say(
        false,
        &format!(
            "drone {ip}: AT udp/{}, navdata udp/{}, video tcp/{}: connecting",
            c.at_port, c.navdata_port, c.video_port
        ),
    );
    let mut vehicle = match DroneVehicle::connect(settings) {
        Ok(v) => v,
        Err(e) => {
            if let Some(r) = &mut recording {
                // Keep the (empty) session consistent: it ended before it flew.
                let _ = r.finish(Some(Ending::LinkLost));
            }
            return Err(e).with_context(|| format!("cannot connect to the drone at {ip}"));
        }
    };
    let raw = RawMode::enter(tty)?;
    let mut flown = Flown::default();
    let result = fly(
        &mut vehicle,
        pilot,
        recording.as_mut(),
        &opts,
        raw.on,
        tty,
        &mut flown,
    );
    // However the flight went, the drone lands before anything else happens.
    let status = vehicle.status();
    let landing = if flown.land_attempted && status.landed() {
        Ok(())
    } else if flown.land_attempted && result.is_err() {
        // The vehicle already landed (or tried to for the whole land timeout).
        Ok(())
    } else {
        say(raw.on, "landing");
        vehicle.land()
    };
    drop(raw);
    let status = vehicle.status();
    let ending = match &result {
        Ok(e) => *e,
        Err(_) if status.safety_landing.is_some() => Some(Ending::LinkLost),
        Err(_) => Some(Ending::Stopped),
    };
    let saved = recording.as_mut().map(|r| r.finish(ending));
    print_summary(&flown, ending, &status, recording.as_ref(), opts.json)?;
    result?;
    landing.context("landing")?;
    if let Some(saved) = saved {
        saved?;
    }
    if ending == Some(Ending::LinkLost) {
        bail!(
            "the flight ended because the link to the drone failed ({}); the drone landed",
            status.safety_landing.map_or("no video", land_reason)
        );
    }
    Ok(())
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
    raw: bool,
    tty: bool,
    flown: &mut Flown,
) -> anyhow::Result<Option<Ending>> {
    say(raw, "flat trim and take-off");
    vehicle.takeoff().context("take-off")?;
    let st = vehicle.status();
    let demo = st.navdata.as_ref().and_then(|n| n.demo);
    say(
        raw,
        &format!(
            "airborne at {:.2} m, battery {} %",
            demo.map_or(0.0, |d| f64::from(d.altitude_mm) / 1000.0),
            demo.map_or(0, |d| d.battery_percent)
        ),
    );
    if !opts.start_now {
        say(
            raw,
            "hovering: space or Enter starts forward flight, q or Esc lands, ! cuts the motors",
        );
        if let Some(ending) = wait_for_start(vehicle, pilot)? {
            return Ok(Some(ending));
        }
    }
    say(raw, "forward: q or Esc lands, ! cuts the motors");
    vehicle.set_read_keys(tty && pilot.vehicle_reads_keys());
    let start = Instant::now();
    let (recorder, log): (&mut dyn Recorder, Option<&mut NavdataLog>) = match recording {
        Some(r) => (&mut r.session, Some(&mut r.navlog)),
        None => (&mut NoRecorder, None),
    };
    let stop = vehicle.stop_handle();
    let forward = ForwardFlag::new();
    let mut logged = Logged {
        vehicle,
        log,
        pending: None,
        deadline: opts.max.map(|m| start + m),
        forward: forward.clone(),
        land_attempted: false,
        frames: 0,
    };
    let result = pilot.fly(Forward {
        vehicle: &mut logged,
        recorder,
        stop,
        forward,
    });
    flown.land_attempted = logged.land_attempted;
    flown.forward_s = start.elapsed().as_secs_f64();
    flown.frames = logged.frames;
    match result {
        Ok((ending, frames)) => {
            flown.frames = frames;
            // The loop ended after recording its last frame: that frame's navdata row follows.
            logged.flush_pending()?;
            Ok(Some(ending))
        }
        Err(e) => Err(e).context("forward flight"),
    }
}

/// Hovers until the start key; `Some(ending)` when the flight must end instead.
fn wait_for_start(
    vehicle: &DroneVehicle,
    pilot: &mut dyn DronePilot,
) -> anyhow::Result<Option<Ending>> {
    loop {
        if interrupt_requested() {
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
        if !event::poll(Duration::from_millis(50)).context("cannot read the terminal")? {
            continue;
        }
        let Event::Key(key) = event::read().context("cannot read the terminal")? else {
            continue;
        };
        if key.kind != KeyEventKind::Press {
            continue;
        }
        match key.code {
            KeyCode::Char(' ') | KeyCode::Enter => return Ok(None),
            _ => match key_action(&key) {
                Some(KeyAction::Land) => return Ok(Some(Ending::Stopped)),
                Some(KeyAction::Emergency) => {
                    vehicle.drone().emergency();
                    return Ok(Some(Ending::Stopped));
                }
                None => {}
            },
        }
    }
}

/// The drone vehicle with a navdata row logged per recorded frame, the pilot's forward switch
/// and an optional time limit.
struct Logged<'a> {
    vehicle: &'a mut DroneVehicle,
    log: Option<&'a mut NavdataLog>,
    pending: Option<(usize, f64, NavRow)>,
    deadline: Option<Instant>,
    forward: ForwardFlag,
    land_attempted: bool,
    /// Frames commanded (the loop records each frame before commanding it).
    frames: usize,
}

impl Logged<'_> {
    /// Appends the navdata row of the last observed frame, if it is still pending.
    fn flush_pending(&mut self) -> sudav::Result<()> {
        if let (Some(log), Some((i, t, row))) = (&mut self.log, self.pending.take()) {
            log.append(i, t, &row)?;
        }
        Ok(())
    }
}

impl Vehicle for Logged<'_> {
    fn observe(&mut self) -> sudav::Result<Observation> {
        let obs = self.vehicle.observe()?;
        if self.log.is_some() {
            self.pending = Some((obs.index, obs.t_s, NavRow::of(&self.vehicle.status())));
        }
        Ok(obs)
    }

    fn command(&mut self, yaw: f32) -> sudav::Result<Step> {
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

/// The session being written: frames and flown.csv (labels.csv for a person), and navdata.csv.
struct Recording {
    session: SessionWriter,
    navlog: NavdataLog,
}

impl Recording {
    fn create(
        dir: &Path,
        opts: &Options,
        pilot: Pilot,
        settings: &DroneSettings,
    ) -> anyhow::Result<Recording> {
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
        let session = SessionWriter::create(dir, meta, opts.overwrite)
            .with_context(|| format!("cannot create the session {}", dir.display()))?;
        let navlog = NavdataLog::create(dir)?;
        Ok(Recording { session, navlog })
    }

    fn finish(&mut self, ending: Option<Ending>) -> anyhow::Result<()> {
        self.navlog.sync()?;
        self.session.finish(ending)?;
        Ok(())
    }
}

fn land_reason(r: LandReason) -> &'static str {
    match r {
        LandReason::Interrupted => "interrupted",
        LandReason::NavdataLost => "navdata lost",
        LandReason::LowBattery => "low battery",
        LandReason::Fault(_) => "fault bit",
    }
}

fn print_summary(
    flown: &Flown,
    ending: Option<Ending>,
    st: &Status,
    recording: Option<&Recording>,
    json: bool,
) -> anyhow::Result<()> {
    let lat = st.frame_to_pcmd;
    let battery = st
        .navdata
        .as_ref()
        .and_then(|n| n.demo)
        .map(|d| d.battery_percent);
    if json {
        let value = serde_json::json!({
            "frames": flown.frames,
            "forward_s": flown.forward_s,
            "ending": ending,
            "landed": st.landed(),
            "frame_to_pcmd_mean_ms": (lat.count > 0).then(|| lat.mean_s() * 1e3),
            "frame_to_pcmd_max_ms": (lat.count > 0).then_some(lat.max_s * 1e3),
            "frame_to_pcmd_count": lat.count,
            "battery_pct": battery,
            "safety_landing": st.safety_landing.map(land_reason),
            "session": recording.map(|r| r.session.dir().display().to_string()),
        });
        println!("{}", serde_json::to_string(&value)?);
        return Ok(());
    }
    let fps = if flown.forward_s > 0.0 {
        flown.frames as f64 / flown.forward_s
    } else {
        0.0
    };
    println!(
        "flight: {} frames in {:.1} s forward ({fps:.1} fps), ending: {}, {}",
        flown.frames,
        flown.forward_s,
        ending_name(ending),
        if st.landed() {
            "landed"
        } else {
            "NOT confirmed landed"
        }
    );
    if lat.count > 0 {
        println!(
            "frame -> PCMD latency: mean {:.1} ms, max {:.1} ms over {} commands \
             (frame on the socket -> the PCMD it caused leaving the AT socket)",
            lat.mean_s() * 1e3,
            lat.max_s * 1e3,
            lat.count
        );
    } else {
        println!("frame -> PCMD latency: not measured (no command was sent for a frame)");
    }
    if let Some(b) = battery {
        println!("battery: {b} %");
    }
    if let Some(r) = st.safety_landing {
        println!("safety landing: {}", land_reason(r));
    }
    if let Some(r) = recording {
        println!(
            "session: {} ({} frames, {} navdata rows)",
            r.session.dir().display(),
            r.session.frames_written(),
            r.navlog.rows()
        );
    }
    Ok(())
}

/// Prints a progress line to stderr (with `\r\n` in raw mode, where `\n` does not return).
pub fn say(raw: bool, msg: &str) {
    if raw {
        eprint!("{msg}\r\n");
    } else {
        eprintln!("{msg}");
    }
}

/// The terminal in raw mode (keys arrive one by one) while it lives, restored on drop, also
/// when the flight fails or panics (unwinding). Does nothing when stdin is not a terminal.
struct RawMode {
    on: bool,
}

impl RawMode {
    fn enter(tty: bool) -> anyhow::Result<RawMode> {
        if tty {
            crossterm::terminal::enable_raw_mode()
                .context("cannot set the terminal to raw mode")?;
        }
        Ok(RawMode { on: tty })
    }
}

impl Drop for RawMode {
    fn drop(&mut self) {
        if self.on {
            let _ = crossterm::terminal::disable_raw_mode();
        }
    }
}
