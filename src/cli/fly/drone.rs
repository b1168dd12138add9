//! `sudav fly --drone IP --model MODEL`: flat trim, take-off and climb, the start key, then
//! forward at a constant pitch with the model's yaw through [`sudav::flight::run`], the session
//! (frames, flown.csv, navdata.csv) saved as it flies, and a landing however the flight ends.

use super::Args;
use anyhow::{bail, Context};
use crossterm::event::{self, Event, KeyCode, KeyEventKind};
use std::io::IsTerminal;
use std::net::IpAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};
use sudav::drone::client::{install_safety_hooks, interrupt_requested, Status};
use sudav::drone::navdata::state;
use sudav::drone::navlog::{NavRow, NavdataLog};
use sudav::drone::safety::LandReason;
use sudav::drone::vehicle::{key_action, DroneSettings, DroneVehicle, KeyAction};
use sudav::flight::{self, Ending, NoRecorder, Observation, Recorder, Step, Vehicle};
use sudav::model::Model;
use sudav::policy::ModelPolicy;
use sudav::session::{Camera, Pilot, SessionMeta, SessionWriter, Source};
use sudav::sim::metrics::ending_name;

/// Horizontal field of view of the AR.Drone 2.0 front camera, degrees (as the simulator's).
const HFOV_DEG: f64 = 92.0;

/// Runs the drone flight.
pub fn run(ip: IpAddr, args: &Args) -> anyhow::Result<()> {
    check_flags(args)?;
    let Some(model_dir) = &args.policy.model else {
        bail!("--drone flies a trained model: pass --model MODEL");
    };
    let pitch = args.pitch.unwrap_or(0.1);
    if !(pitch.is_finite() && pitch > 0.0 && pitch <= 1.0) {
        bail!("invalid --pitch: {pitch} (0 < P <= 1)");
    }
    let altitude = args.altitude.unwrap_or(1.0);
    if !(altitude.is_finite() && (0.0..=5.0).contains(&altitude)) {
        bail!("invalid --altitude: {altitude} m (0 <= M <= 5)");
    }
    let max_seconds = match args.max_seconds {
        Some(s) if !(s.is_finite() && s > 0.0) => bail!("invalid --max-seconds: {s} (S > 0)"),
        Some(s) => Some(Duration::from_secs_f64(s)),
        None => None,
    };
    let tty = std::io::stdin().is_terminal();
    if !tty && !args.start_now {
        bail!(
            "stdin is not a terminal, so the start key cannot be read: pass --start-now to fly \
             forward right after the climb"
        );
    }
    let model = Arc::new(
        Model::load(model_dir)
            .with_context(|| format!("cannot load the model {}", model_dir.display()))?,
    );
    let mut policy = ModelPolicy::new(model.clone())
        .with_context(|| format!("model {}", model_dir.display()))?;
    let spec = model
        .spec()
        .cloned()
        .context("the model records no feature spec")?;
    install_safety_hooks();

    let mut config = args.ports.config(ip);
    config.frame_size = (spec.width, spec.height);
    let settings = DroneSettings {
        config,
        forward_pitch: pitch,
        altitude_m: altitude,
        read_keys: tty,
        ..DroneSettings::default()
    };
    let mut recording = match &args.output {
        Some(dir) => Some(Recording::create(dir, args, model_dir, &settings)?),
        None => None,
    };
    let p = &args.ports;
    say(
        false,
        &format!(
            "drone {ip}: AT udp/{}, navdata udp/{}, video tcp/{}: connecting",
            p.at_port, p.navdata_port, p.video_port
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
        &mut policy,
        recording.as_mut(),
        max_seconds,
        args.start_now,
        raw.on,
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
    print_summary(&flown, ending, &status, recording.as_ref(), args.json)?;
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

/// Refuses the simulator-only flags (they would be silently ignored).
fn check_flags(args: &Args) -> anyhow::Result<()> {
    if args.policy.expert {
        bail!("--expert needs the simulator's trunks: with --drone IP pass --model MODEL");
    }
    let sim_only = [
        ("--forests", args.forests != 1),
        ("--variation", args.variation),
        ("--sim-settings", args.sim_settings.is_some()),
        ("--trunks", args.trunks.is_some()),
        ("--speed", args.speed.is_some()),
        ("--no-frames", args.no_frames),
        ("--threads", args.threads.is_some()),
    ];
    if let Some((flag, _)) = sim_only.iter().find(|(_, used)| *used) {
        bail!("{flag} only applies with --sim");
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
    policy: &mut ModelPolicy,
    recording: Option<&mut Recording>,
    max: Option<Duration>,
    start_now: bool,
    raw: bool,
    flown: &mut Flown,
) -> anyhow::Result<Option<Ending>> {
    say(raw, "flat trim and take-off");
    vehicle.takeoff().context("take-off")?;
    let st = vehicle.status();
    say(
        raw,
        &format!(
            "airborne at {:.2} m, battery {} %",
            st.navdata
                .as_ref()
                .and_then(|n| n.demo)
                .map_or(0.0, |d| f64::from(d.altitude_mm) / 1000.0),
            st.navdata
                .as_ref()
                .and_then(|n| n.demo)
                .map_or(0, |d| d.battery_percent)
        ),
    );
    if !start_now {
        say(
            raw,
            "hovering: space or Enter starts forward flight, q or Esc lands, ! cuts the motors",
        );
        if let Some(ending) = wait_for_start(vehicle)? {
            return Ok(Some(ending));
        }
    }
    say(raw, "forward: q or Esc lands, ! cuts the motors");
    let start = Instant::now();
    let (recorder, log): (&mut dyn Recorder, Option<&mut NavdataLog>) = match recording {
        Some(r) => (&mut r.session, Some(&mut r.navlog)),
        None => (&mut NoRecorder, None),
    };
    let mut logged = Logged {
        vehicle,
        log,
        pending: None,
        deadline: max.map(|m| start + m),
        land_attempted: false,
        frames: 0,
    };
    let result = flight::run(&mut logged, policy, recorder);
    flown.land_attempted = logged.land_attempted;
    flown.forward_s = start.elapsed().as_secs_f64();
    flown.frames = logged.frames;
    match result {
        Ok((ending, _)) => Ok(Some(ending)),
        Err(e) => Err(e).context("forward flight"),
    }
}

/// Hovers until the start key; `Some(ending)` when the flight must end instead.
fn wait_for_start(vehicle: &DroneVehicle) -> anyhow::Result<Option<Ending>> {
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

/// The drone vehicle with a navdata row logged per recorded frame and an optional time limit.
struct Logged<'a> {
    vehicle: &'a mut DroneVehicle,
    log: Option<&'a mut NavdataLog>,
    pending: Option<(usize, f64, NavRow)>,
    deadline: Option<Instant>,
    land_attempted: bool,
    /// Frames flown (recorded: the loop records each frame before commanding it).
    frames: usize,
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
        if let (Some(log), Some((i, t, row))) = (&mut self.log, self.pending.take()) {
            log.append(i, t, &row)?;
        }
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

/// The session being written: frames and flown.csv, and navdata.csv beside them.
struct Recording {
    session: SessionWriter,
    navlog: NavdataLog,
}

impl Recording {
    fn create(
        dir: &Path,
        args: &Args,
        model_dir: &Path,
        settings: &DroneSettings,
    ) -> anyhow::Result<Recording> {
        let (width, height) = settings.config.frame_size;
        let camera = Camera {
            width,
            height,
            hfov_deg: HFOV_DEG,
        };
        let pilot = Pilot::Model {
            path: model_dir.display().to_string(),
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
            "max_seconds": args.max_seconds,
        });
        let session = SessionWriter::create(dir, meta, args.overwrite)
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
fn say(raw: bool, msg: &str) {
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
