//! `sudav record`: a pilot flies the simulator (`--sim`) or an AR.Drone 2.0 (`--drone IP`, in
//! the `drone` submodule) from the terminal; the flight is saved as a session whose labels are
//! the pilot's commands. `--video FILE --labels CSV` (the `video` submodule) imports footage
//! recorded elsewhere instead.

use crate::cli::out::outln;
pub(crate) mod drone;
mod video;

use super::check::PortArgs;
use super::drone_flight::FlightArgs;
use super::keys::TerminalKeys;
use super::term::Terminal;
use anyhow::{bail, Context};
use std::io::IsTerminal;
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use sudav::flight::{self, Observation};
use sudav::policy::{
    Cockpit, CockpitOptions, Joystick, PilotKeys, PilotStatus, PilotView, StopSwitch, YawSource,
};
use sudav::session::{Pilot, SessionWriter};
use sudav::sim::{Forest, OracleExpert, SimSettings, SimVehicle};
use sudav::tui::{clip, fit_size, yaw_bar, HalfBlocks};

/// Who flies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PilotKind {
    /// A person on the keyboard: left/right arrows steer (shift: more), down centres, space
    /// starts and pauses, q ends.
    Keyboard,
    /// A person with a gamepad (gilrs): left stick steers, A/Start starts and pauses, Select ends.
    Joystick,
    /// The simulator's oracle expert, without a person (shown in the terminal when there is one).
    Expert,
}

/// Arguments of `sudav record`: exactly one of --sim, --drone and --video.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("what").args(["sim", "drone", "video"]).required(true)))]
pub struct Args {
    /// Fly the built-in forest simulator.
    #[arg(long, conflicts_with_all = ["at_port", "navdata_port", "video_port"])]
    pub sim: bool,
    /// Fly an AR.Drone 2.0 at this address (192.168.1.1 on its own Wi-Fi, 127.0.0.1 for
    /// `sudav emulate`) as `sudav fly --drone` does, a person steering the yaw: flat trim,
    /// take-off, climb to --altitude, space or Enter starts forward flight at --pitch (space
    /// again hovers / resumes), arrows steer, q / Esc / Ctrl-C land, `!` cuts the motors. The
    /// pilot's yaw is flown and is each frame's label; navdata.csv is saved beside flown.csv.
    #[arg(long, value_name = "IP")]
    pub drone: Option<IpAddr>,
    /// Import footage recorded elsewhere (any file OpenCV's VideoCapture reads) as a session:
    /// every frame becomes a 320 x 240 gray frame, labelled from --labels.
    #[arg(
        long,
        value_name = "FILE",
        requires = "labels",
        conflicts_with_all = [
            "at_port", "navdata_port", "video_port", "pilot", "altitude", "pitch", "start_now",
            "max_seconds", "outdoor", "no_hull"
        ]
    )]
    pub video: Option<PathBuf>,
    /// The labels of --video: a CSV with the header `frame,yaw` (0-based video frame index) or
    /// `t_s,yaw` (seconds from the start of the video; the nearest frame by its timestamp), then
    /// one row per labelled frame with a yaw in [-1, 1] (-1 full left, +1 full right). Blank
    /// lines and lines starting with `#` are skipped. Frames without a row stay unlabelled
    /// (`sudav relabel` can label them later); a frame labelled twice, a frame past the end of
    /// the video or a bad number is an error naming the line.
    #[arg(long, value_name = "CSV", requires = "video")]
    pub labels: Option<PathBuf>,
    /// Forest seed of the simulator (with --sim; default 0).
    #[arg(long, conflicts_with_all = ["drone", "video"])]
    pub seed: Option<u64>,
    /// Who flies: keyboard, joystick (a person) or expert (the oracle, no person needed; --sim
    /// only). Default: keyboard.
    #[arg(long, value_enum)]
    pub pilot: Option<PilotKind>,
    /// The drone's ports (with --drone).
    #[command(flatten)]
    pub ports: PortArgs,
    /// The drone flight's flags.
    #[command(flatten)]
    pub flight: FlightArgs,
    /// Print the flight summary as one JSON object (with --drone).
    #[arg(long, conflicts_with_all = ["sim", "video"])]
    pub json: bool,
    /// Session directory to write (refused if it already holds a session, unless --overwrite).
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Replace the session already in the output directory (its frames, CSV files,
    /// navdata.csv, feature cache and session.json are removed first).
    #[arg(long, alias = "force")]
    pub overwrite: bool,
    /// Randomise textures, light and trunk radii of the forest (from the seed).
    #[arg(long, conflicts_with_all = ["drone", "video"])]
    pub variation: bool,
    /// No terminal view: the expert flies as fast as the simulator runs (expert pilot only;
    /// implied when stdout is not a terminal).
    #[arg(long, conflicts_with_all = ["drone", "video"])]
    pub headless: bool,
}

/// The terminal view of the flight: the camera frame as half-blocks, the yaw bar, the status.
struct FlightView {
    term: Terminal,
    blocks: HalfBlocks,
    lines: Vec<String>,
}

const HELP: &str =
    "\u{2190}/\u{2192} steer (shift: more)  \u{2193} centre  space start/pause  q end";

impl PilotView for FlightView {
    fn show(&mut self, obs: &Observation, s: &PilotStatus) -> sudav::Result<()> {
        let (cols, rows) = Terminal::size();
        let (fc, fr) = fit_size(
            obs.frame.width,
            obs.frame.height,
            cols,
            rows.saturating_sub(4),
        );
        self.lines.clear();
        self.lines
            .extend(self.blocks.render(&obs.frame, fc, fr).iter().cloned());
        let bar = fc.max(21).min(cols.saturating_sub(14)).max(3);
        self.lines
            .push(clip(&yaw_bar("yaw", Some(s.yaw), bar), cols));
        let state = if s.flying {
            "FLYING"
        } else {
            "PAUSED (space to fly)"
        };
        let pos = obs.pose.map_or(String::new(), |p| {
            format!("  x {:.1} m  y {:.1} m", p.x_m, p.y_m)
        });
        let status = format!(
            "{state}  frame {}  t {:.1} s{pos}  pilot {}",
            s.frames, obs.t_s, s.pilot
        );
        self.lines.push(clip(&status, cols));
        self.lines.push(clip(HELP, cols));
        self.term
            .draw(&self.lines)
            .map_err(|e| sudav::Error::Terminal(format!("terminal output: {e}")))
    }
}

/// Records a flight, or imports one from a video.
pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(ip) = args.drone {
        return drone::run(ip, &args);
    }
    if let (Some(file), Some(labels)) = (&args.video, &args.labels) {
        return video::run(file, labels, &args.output, args.overwrite);
    }
    let pilot_kind = args.pilot.unwrap_or(PilotKind::Keyboard);
    let seed = args.seed.unwrap_or(0);
    let interactive =
        !args.headless && std::io::stdout().is_terminal() && std::io::stdin().is_terminal();
    if pilot_kind != PilotKind::Expert && !interactive {
        bail!(
            "the {pilot_kind:?} pilot needs a terminal (use --pilot expert to record without a \
             person)"
        );
    }
    let settings = SimSettings {
        variation: args.variation,
        ..SimSettings::default()
    };
    let forest = Arc::new(Forest::generate(seed, &settings)?);
    let mut vehicle = SimVehicle::new(forest.clone(), &settings)?;

    let (source, pilot) = match pilot_kind {
        PilotKind::Keyboard => (
            YawSource::Keyboard,
            Pilot::Human {
                device: Some("keyboard".into()),
            },
        ),
        PilotKind::Joystick => {
            let j = Joystick::open()?;
            (
                YawSource::Joystick(Box::new(j)),
                Pilot::Human {
                    device: Some("joystick".into()),
                },
            )
        }
        PilotKind::Expert => (
            YawSource::Auto(Box::new(OracleExpert::new(forest.clone(), &settings)?)),
            Pilot::Expert,
        ),
    };
    let meta = sudav::app::fly_forests::sim_session_meta(&settings, seed, pilot)?;
    let mut writer = SessionWriter::create(&args.output, meta, args.overwrite)
        .with_context(|| format!("cannot record to {}", args.output.display()))?;

    let opts = CockpitOptions {
        dt: Duration::from_secs_f64(settings.vehicle.dt_s),
        real_time: interactive,
        start_flying: pilot_kind == PilotKind::Expert,
        ..CockpitOptions::default()
    };
    let result = if interactive {
        let mut view = FlightView {
            term: Terminal::enter()?,
            blocks: HalfBlocks::new(),
            lines: Vec::new(),
        };
        let mut cockpit = Cockpit::new(
            source,
            Some(Box::new(PilotKeys(TerminalKeys))),
            Some(&mut view),
            opts,
        );
        let mut switch = StopSwitch::new(&mut vehicle, cockpit.stop_handle());
        flight::run(&mut switch, &mut cockpit, &mut writer)
    } else {
        let mut cockpit = Cockpit::new(source, None, None, opts);
        let mut switch = StopSwitch::new(&mut vehicle, cockpit.stop_handle());
        flight::run(&mut switch, &mut cockpit, &mut writer)
    };
    let (ending, frames) = result?;
    writer.finish(Some(ending))?;
    let m = vehicle.metrics();
    outln!(
        "recorded {frames} frames to {}: {} after {:.1} m along the forest (min clearance {:.2} m)",
        args.output.display(),
        sudav::sim::metrics::ending_name(Some(ending)),
        m.distance_x_m,
        m.min_clearance_m
    );
    Ok(())
}

/// A person flies `vehicle` (the simulator) in the terminal as `record --sim` does, each frame
/// and command going to `recorder`: paused until space, arrows steer, q ends.
pub(crate) fn fly_person(
    vehicle: &mut dyn flight::Vehicle,
    recorder: &mut dyn flight::Recorder,
    kind: PilotKind,
    dt: Duration,
) -> anyhow::Result<(flight::Ending, usize)> {
    let source = match kind {
        PilotKind::Keyboard => YawSource::Keyboard,
        PilotKind::Joystick => YawSource::Joystick(Box::new(Joystick::open()?)),
        PilotKind::Expert => bail!("the guided loop needs a person (keyboard or joystick)"),
    };
    let mut view = FlightView {
        term: Terminal::enter()?,
        blocks: HalfBlocks::new(),
        lines: Vec::new(),
    };
    let opts = CockpitOptions {
        dt,
        real_time: true,
        start_flying: false,
        ..CockpitOptions::default()
    };
    let mut cockpit = Cockpit::new(
        source,
        Some(Box::new(PilotKeys(TerminalKeys))),
        Some(&mut view),
        opts,
    );
    let mut switch = StopSwitch::new(vehicle, cockpit.stop_handle());
    Ok(flight::run(&mut switch, &mut cockpit, recorder)?)
}
