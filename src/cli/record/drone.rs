//! `sudav record --drone IP --pilot keyboard|joystick`: the drone flight of
//! [`sudav::app::drone_flight`] with a person steering the yaw through the cockpit, seeing the
//! camera in the terminal; the pilot's yaw is flown and written as each frame's label.

use super::{Args, PilotKind};
use crate::cli::drone_flight;
use crate::cli::keys::TerminalKeys;
use crate::cli::watch::{Panel, Screen};
use anyhow::bail;
use std::io::IsTerminal;
use std::net::IpAddr;
use std::time::Instant;
use sudav::app::drone_flight::{FrameRate, PersonPilot, ViewThrottle, WatchStatus};
use sudav::drone::client::StatusHandle;
use sudav::flight::Observation;
use sudav::policy::{Joystick, PilotStatus, PilotView};

/// Runs the recorded drone flight.
pub fn run(ip: IpAddr, args: &Args) -> anyhow::Result<()> {
    let kind = args.pilot.unwrap_or(PilotKind::Keyboard);
    if kind == PilotKind::Expert {
        bail!(
            "--pilot expert needs the simulator's oracle (it knows the trunks): a real drone has \
             none; with --drone use --pilot keyboard or --pilot joystick"
        );
    }
    // The person steers from the camera view: a terminal is needed to see it and to steer.
    if !(std::io::stdout().is_terminal() && std::io::stdin().is_terminal()) {
        bail!("the {kind:?} pilot needs a terminal (stdin and stdout) to see the camera and steer");
    }
    let mut opts = drone_flight::options(args.ports.config(ip), &args.flight)?;
    opts.output = Some(args.output.clone());
    opts.overwrite = args.overwrite;
    let mut pilot = person_pilot(kind, args.flight.window)?;
    drone_flight::run(&opts, &mut pilot, args.json)
}

/// The help line of the person flying the drone.
const DRONE_HELP: &str =
    "\u{2190}/\u{2192} steer (shift: more)  \u{2193} centre  space forward/hover  \
     q/Esc land  ! cut motors";

/// The person flying the drone from the terminal (the cockpit view of the camera and the
/// drone's state, in the terminal or with `window` in an OpenCV window) with the keyboard or
/// a gamepad.
pub fn person_pilot(kind: PilotKind, window: bool) -> anyhow::Result<PersonPilot<'static>> {
    let joystick = match kind {
        PilotKind::Joystick => Some(Joystick::open()?),
        _ => None,
    };
    let mut screen = Screen::opener(window, DRONE_HELP)?;
    let view = Box::new(
        move |drone: StatusHandle| -> sudav::Result<Box<dyn PilotView>> {
            Ok(Box::new(CockpitView {
                screen: screen()?,
                drone,
                rate: FrameRate::new(),
                last_index: None,
                throttle: ViewThrottle::default(),
            }))
        },
    );
    Ok(PersonPilot::new(joystick, Box::new(TerminalKeys), view))
}

/// The cockpit's view of the drone flight: each frame's status (at most every
/// [`sudav::app::drone_flight::VIEW_PERIOD`]) with the drone's, drawn by a [`Screen`] on its own thread.
struct CockpitView {
    screen: Screen,
    drone: StatusHandle,
    rate: FrameRate,
    last_index: Option<usize>,
    throttle: ViewThrottle,
}

impl PilotView for CockpitView {
    fn show(&mut self, obs: &Observation, s: &PilotStatus) -> sudav::Result<()> {
        let now = Instant::now();
        // The cockpit also redraws a frame while it waits for keys: count each frame once.
        if self.last_index != Some(obs.index) {
            self.last_index = Some(obs.index);
            self.rate.frame(now);
        }
        if !self.throttle.due(now) {
            return Ok(());
        }
        let panel = Panel {
            mode: if s.flying {
                "FORWARD"
            } else {
                "HOVERING (space: forward)"
            },
            pilot: s.pilot,
            t_s: obs.t_s,
            pose: obs.pose,
            status: WatchStatus {
                yaw: s.yaw,
                forward: s.flying,
                frames: s.frames,
                fps: self.rate.fps(),
                drone: Some(self.drone.glance()),
            },
        };
        self.screen.post(obs, &panel)
    }
}
