//! `sudav record`: a pilot flies the simulator from the terminal; the flight is saved as a
//! session whose labels are the pilot's commands.

use super::term::Terminal;
use anyhow::{bail, Context};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;
use sudav::flight::{self, Observation};
use sudav::policy::{
    Cockpit, CockpitOptions, Joystick, PilotStatus, PilotView, StopSwitch, TerminalKeys, YawSource,
};
use sudav::session::{Camera, Pilot, SessionMeta, SessionWriter, Source};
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

/// Arguments of `sudav record`.
#[derive(clap::Args)]
pub struct Args {
    /// Fly the built-in forest simulator.
    #[arg(long)]
    pub sim: bool,
    /// Forest seed of the simulator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Who flies: keyboard, joystick (a person) or expert (the oracle, no person needed).
    #[arg(long, value_enum, default_value_t = PilotKind::Keyboard)]
    pub pilot: PilotKind,
    /// Session directory to write (refused if it already holds a session, unless --force).
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Overwrite an existing session in the output directory.
    #[arg(long)]
    pub force: bool,
    /// Randomise textures, light and trunk radii of the forest (from the seed).
    #[arg(long)]
    pub variation: bool,
    /// No terminal view: the expert flies as fast as the simulator runs (expert pilot only;
    /// implied when stdout is not a terminal).
    #[arg(long)]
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
            .map_err(|e| sudav::Error::Link(format!("terminal output: {e}")))
    }
}

/// Records a flight.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !args.sim {
        bail!("choose the vehicle to fly: --sim (the forest simulator)");
    }
    let interactive =
        !args.headless && std::io::stdout().is_terminal() && std::io::stdin().is_terminal();
    if args.pilot != PilotKind::Expert && !interactive {
        bail!(
            "the {:?} pilot needs a terminal (use --pilot expert to record without a person)",
            args.pilot
        );
    }
    let settings = SimSettings {
        variation: args.variation,
        ..SimSettings::default()
    };
    let forest = Arc::new(Forest::generate(args.seed, &settings)?);
    let mut vehicle = SimVehicle::new(forest.clone(), &settings)?;

    let (source, pilot) = match args.pilot {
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
    let cam = &settings.camera;
    let mut meta = SessionMeta::new(
        Source::Sim,
        Camera {
            width: cam.width,
            height: cam.height,
            hfov_deg: cam.hfov_deg,
        },
        pilot,
    );
    meta.seed = Some(args.seed);
    meta.vehicle = serde_json::to_value(&settings)?;
    let mut writer = SessionWriter::create(&args.output, meta, args.force)
        .with_context(|| format!("cannot record to {}", args.output.display()))?;

    let opts = CockpitOptions {
        dt: Duration::from_secs_f64(settings.vehicle.dt_s),
        real_time: interactive,
        start_flying: args.pilot == PilotKind::Expert,
        ..CockpitOptions::default()
    };
    let result = if interactive {
        let mut view = FlightView {
            term: Terminal::enter()?,
            blocks: HalfBlocks::new(),
            lines: Vec::new(),
        };
        let mut cockpit = Cockpit::new(source, Some(Box::new(TerminalKeys)), Some(&mut view), opts);
        let mut switch = StopSwitch::new(&mut vehicle, cockpit.stop_flag());
        flight::run(&mut switch, &mut cockpit, &mut writer)
    } else {
        let mut cockpit = Cockpit::new(source, None, None, opts);
        let mut switch = StopSwitch::new(&mut vehicle, cockpit.stop_flag());
        flight::run(&mut switch, &mut cockpit, &mut writer)
    };
    let (ending, frames) = result?;
    writer.finish(Some(ending))?;
    let m = vehicle.metrics();
    println!(
        "recorded {frames} frames to {}: {} after {:.1} m along the forest (min clearance {:.2} m)",
        args.output.display(),
        sudav::sim::metrics::ending_name(Some(ending)),
        m.distance_x_m,
        m.min_clearance_m
    );
    Ok(())
}
