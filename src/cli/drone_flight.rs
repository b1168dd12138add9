//! The printing side of the drone flight of `sudav fly --drone` and `sudav record --drone`
//! ([`sudav::app::drone_flight`]): the shared flags, the terminal in raw mode while the drone is
//! connected, the progress lines and the summary.

use crate::cli::keys::TerminalKeys;
use crate::cli::out::outln;
use anyhow::bail;
use std::io::IsTerminal;
use std::time::Duration;
use sudav::app::drone_flight::{
    self as flight, land_reason_name, DronePilot, Event, Failure, Options, Phase, Report,
};
use sudav::drone::client::DroneConfig;
use sudav::drone::vehicle::DroneKeys;
use sudav::flight::Ending;
use sudav::policy::DroneSafetyKeys;
use sudav::sim::metrics::ending_name;

/// The flight flags shared by `fly --drone` and `record --drone`.
#[derive(clap::Args, Clone, Debug)]
pub struct FlightArgs {
    /// Altitude to climb to after take-off, metres (with --drone; default 1.0; 0 = stay at the
    /// take-off height).
    #[arg(long, value_name = "M", conflicts_with = "sim")]
    pub altitude: Option<f32>,
    /// Forward pitch in (0, 1], a fraction of the drone's maximum tilt (with --drone; default
    /// 0.1, a slow walk).
    #[arg(long, value_name = "P", conflicts_with = "sim")]
    pub pitch: Option<f32>,
    /// Start forward flight right after the climb instead of waiting for space or Enter (with
    /// --drone; for tests and scripted runs; needed when stdin is not a terminal).
    #[arg(long, conflicts_with = "sim")]
    pub start_now: bool,
    /// End the forward flight after this many seconds and land (with --drone; default: fly
    /// until q, Esc, Ctrl-C or a safety rule ends it).
    #[arg(long, value_name = "S", conflicts_with = "sim")]
    pub max_seconds: Option<f64>,
    /// Flying outside (with --drone): sets the drone's `control:outdoor` (its wind
    /// compensation); the tilt, climb and yaw limits stay the SDK's defaults either way.
    #[arg(long, conflicts_with = "sim")]
    pub outdoor: bool,
    /// Flying without the indoor hull (with --drone; the outdoor hull or none): sets the drone's
    /// `control:flight_without_shell`.
    #[arg(long, conflicts_with = "sim")]
    pub no_hull: bool,
    /// Hover when no navdata has arrived for this many seconds (with --drone; a Wi-Fi stall).
    #[arg(
        long = "hover-after",
        value_name = "S",
        default_value_t = 0.5,
        conflicts_with = "sim"
    )]
    pub hover_after_s: f64,
    /// Land when no navdata has arrived for this many seconds (with --drone; above --hover-after).
    #[arg(
        long = "land-after",
        value_name = "S",
        default_value_t = 2.0,
        conflicts_with = "sim"
    )]
    pub land_after_s: f64,
    /// Show the flight in an OpenCV window (the camera, the yaw command, the drone's state)
    /// instead of in the terminal (with --drone; q, Esc and ! work in the window as in the
    /// terminal, which must still be there for the start key).
    #[arg(long, conflicts_with = "sim")]
    pub window: bool,
}

/// Checks the flags (defaults: pitch 0.1, altitude 1.0 m) and that the start key can be read.
pub fn options(mut config: DroneConfig, flight: &FlightArgs) -> anyhow::Result<Options> {
    config.setup.outdoor = flight.outdoor;
    config.setup.without_shell = flight.no_hull;
    let (hover, land) = (flight.hover_after_s, flight.land_after_s);
    if !(hover.is_finite() && hover > 0.0 && land.is_finite() && land > hover && land <= 60.0) {
        bail!(
            "invalid --hover-after {hover} / --land-after {land} (seconds, 0 < hover < land <= 60)"
        );
    }
    config.limits.navdata_hover_after = Duration::from_secs_f64(hover);
    config.limits.navdata_land_after = Duration::from_secs_f64(land);
    let opts = Options::new(
        config,
        flight.altitude,
        flight.pitch,
        flight.start_now,
        flight.max_seconds,
    )?;
    if !std::io::stdin().is_terminal() && !opts.start_now {
        bail!(
            "stdin is not a terminal, so the start key cannot be read: pass --start-now to \
             fly forward right after the climb"
        );
    }
    Ok(opts)
}

/// Runs the drone flight with `pilot`, prints the summary (as JSON with `json`), and fails when
/// the flight failed or the link was lost.
pub fn run(opts: &Options, pilot: &mut dyn DronePilot, json: bool) -> anyhow::Result<()> {
    let report = fly(opts, pilot)?;
    print_summary(&report, json)?;
    if let Some(f) = report.failure {
        return Err(failure(opts, f));
    }
    if report.ending == Some(Ending::LinkLost) {
        bail!(
            "the flight ended because the link to the drone failed ({}); the drone landed",
            report
                .status
                .safety_landing
                .map_or("no video", land_reason_name)
        );
    }
    Ok(())
}

/// Flies the drone with `pilot` (the terminal in raw mode while it is connected, progress on
/// stderr) and returns the report; an error when nothing flew.
pub fn fly(opts: &Options, pilot: &mut dyn DronePilot) -> anyhow::Result<Report> {
    let tty = std::io::stdin().is_terminal();
    let keys: Option<Box<dyn DroneKeys>> = if tty {
        Some(Box::new(DroneSafetyKeys(TerminalKeys)))
    } else {
        None
    };
    let mut raw: Option<RawMode> = None;
    let mut on_event = |event: Event<'_>| -> sudav::Result<()> {
        match event {
            Event::Progress(msg) => say(raw.is_some(), msg)?,
            Event::Connected if tty => raw = Some(RawMode::enter()?),
            Event::Connected => {}
            Event::Landed => raw = None,
        }
        Ok(())
    };
    flight::run(opts, pilot, keys, &mut on_event).map_err(|f| failure(opts, f))
}

/// The failure as a message naming what failed.
pub fn failure(opts: &Options, f: Failure) -> anyhow::Error {
    let context = match f.phase {
        Phase::CreateSession => match &opts.output {
            Some(dir) => format!("cannot create the session {}", dir.display()),
            None => "cannot create the session".into(),
        },
        Phase::Connect if f.error.to_string().starts_with("no navdata") => {
            crate::cli::check::no_answer_hint(opts.config.address)
        }
        Phase::Connect => format!("cannot connect to the drone at {}", opts.config.address),
        Phase::Preflight => "pre-flight check".into(),
        Phase::TakeOff => "take-off".into(),
        Phase::Forward => "forward flight".into(),
        Phase::Landing => "landing".into(),
        Phase::Caller | Phase::Hover | Phase::SaveSession => return f.error.into(),
    };
    anyhow::Error::new(f.error).context(context)
}

/// Prints the flight's summary (one JSON object with `json`).
pub fn print_summary(r: &Report, json: bool) -> anyhow::Result<()> {
    let st = &r.status;
    let lat = st.frame_to_pcmd;
    let battery = st
        .navdata
        .as_ref()
        .and_then(|n| n.demo)
        .map(|d| d.battery_percent);
    if json {
        let value = serde_json::json!({
            "frames": r.frames,
            "forward_s": r.forward_s,
            "ending": r.ending,
            "landed": st.landed(),
            "frame_to_pcmd_mean_ms": (lat.count > 0).then(|| lat.mean_s() * 1e3),
            "frame_to_pcmd_max_ms": (lat.count > 0).then_some(lat.max_s * 1e3),
            "frame_to_pcmd_count": lat.count,
            "battery_pct": battery,
            "safety_landing": st.safety_landing.map(land_reason_name),
            "session": r.session.as_ref().map(|s| s.dir.display().to_string()),
        });
        outln!("{}", serde_json::to_string(&value)?);
        return Ok(());
    }
    outln!(
        "flight: {} frames in {:.1} s forward ({:.1} fps), ending: {}, {}",
        r.frames,
        r.forward_s,
        r.fps(),
        ending_name(r.ending),
        if st.landed() {
            "landed"
        } else {
            "NOT confirmed landed"
        }
    );
    if lat.count > 0 {
        outln!(
            "frame -> PCMD latency: mean {:.1} ms, max {:.1} ms over {} commands \
             (frame on the socket -> the PCMD it caused leaving the AT socket)",
            lat.mean_s() * 1e3,
            lat.max_s * 1e3,
            lat.count
        );
    } else {
        outln!("frame -> PCMD latency: not measured (no command was sent for a frame)");
    }
    if let Some(b) = battery {
        outln!("battery: {b} %");
    }
    if let Some(reason) = st.safety_landing {
        outln!("safety landing: {}", land_reason_name(reason));
    }
    if let Some(s) = &r.session {
        outln!(
            "session: {} ({} frames, {} navdata rows)",
            s.dir.display(),
            s.frames,
            s.navdata_rows
        );
    }
    Ok(())
}

/// Prints a progress line to stderr (with `\r\n` in raw mode, where `\n` does not return); an
/// error when stderr is closed, which ends the flight with a landing (nobody sees it any more).
pub fn say(raw: bool, msg: &str) -> sudav::Result<()> {
    use std::io::Write;
    let end = if raw { "\r\n" } else { "\n" };
    let mut err = std::io::stderr().lock();
    write!(err, "{msg}{end}")
        .and_then(|()| err.flush())
        .map_err(|e| sudav::Error::io("standard error", e))
}

/// The terminal in raw mode (keys arrive one by one) while it lives, restored on drop, also
/// when the flight fails or panics (unwinding).
struct RawMode;

impl RawMode {
    fn enter() -> sudav::Result<RawMode> {
        crossterm::terminal::enable_raw_mode().map_err(|e| {
            sudav::Error::Terminal(format!("cannot set the terminal to raw mode: {e}"))
        })?;
        Ok(RawMode)
    }
}

impl Drop for RawMode {
    fn drop(&mut self) {
        let _ = crossterm::terminal::disable_raw_mode();
    }
}
