//! `sudav record --drone IP --pilot keyboard|joystick`: the shared drone flight of
//! [`crate::cli::drone_flight`] with a person steering the yaw through the [`Cockpit`]; the
//! pilot's yaw is flown and written as each frame's label.

use super::{Args, FlightView, PilotKind};
use crate::cli::drone_flight::{self, DronePilot, Forward, Options};
use crate::cli::term::Terminal;
use anyhow::bail;
use crossterm::event::{self, Event, KeyEventKind};
use std::io::IsTerminal;
use std::net::IpAddr;
use std::time::Duration;
use sudav::drone::vehicle::{key_action, KeyAction, StopHandle};
use sudav::flight::{self, Ending};
use sudav::policy::{
    key_input, Cockpit, CockpitOptions, InputSource, Joystick, PilotInput, StopSwitch, YawSource,
};
use sudav::session::Pilot;
use sudav::tui::HalfBlocks;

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
    let mut opts = Options::new(args.ports.config(ip), &args.flight)?;
    opts.json = args.json;
    opts.output = Some(args.output.clone());
    opts.overwrite = args.force;
    let joystick = match kind {
        PilotKind::Joystick => Some(Joystick::open()?),
        _ => None,
    };
    let mut pilot = PersonPilot { kind, joystick };
    drone_flight::run(opts, &mut pilot)
}

/// A person at the keyboard or a gamepad.
struct PersonPilot {
    kind: PilotKind,
    /// The gamepad until the forward flight takes it into the cockpit.
    joystick: Option<Joystick>,
}

impl DronePilot for PersonPilot {
    fn session_pilot(&self) -> Pilot {
        let device = match self.kind {
            PilotKind::Joystick => "joystick",
            _ => "keyboard",
        };
        Pilot::Human {
            device: Some(device.into()),
        }
    }

    fn vehicle_reads_keys(&self) -> bool {
        // The cockpit reads the terminal (arrows steer) and passes q / Esc / Ctrl-C / `!` on.
        false
    }

    fn poll_start(&mut self) -> Option<PilotInput> {
        self.joystick.as_mut().and_then(Joystick::poll)
    }

    fn fly(&mut self, forward: Forward<'_>) -> sudav::Result<(Ending, usize)> {
        let source = match self.joystick.take() {
            Some(j) => YawSource::Joystick(Box::new(j)),
            None => YawSource::Keyboard,
        };
        let term = Terminal::enter()
            .map_err(|e| sudav::Error::Link(format!("cannot take over the terminal: {e}")))?;
        let mut view = FlightView {
            term,
            blocks: HalfBlocks::new(),
            lines: Vec::new(),
            drone: true,
        };
        let opts = CockpitOptions {
            // The video paces the loop: each frame is steered as soon as it arrives.
            real_time: false,
            start_flying: true,
            forward: Some(forward.forward.clone()),
            ..CockpitOptions::default()
        };
        let keys = DroneKeys { stop: forward.stop };
        let mut cockpit = Cockpit::new(source, Some(Box::new(keys)), Some(&mut view), opts);
        // The gamepad's Select quits through the cockpit's flag; the shared part then lands.
        let mut switch = StopSwitch::new(forward.vehicle, cockpit.stop_flag());
        flight::run(&mut switch, &mut cockpit, forward.recorder)
    }
}

/// Terminal keys of a drone pilot: the steering keys of [`key_input`], and the drone's safety
/// keys (q / Esc / Ctrl-C land, `!` cuts the motors) handed to the vehicle's [`StopHandle`],
/// which ends the flight at the next command (landing or cutting the motors itself).
struct DroneKeys {
    stop: StopHandle,
}

impl InputSource for DroneKeys {
    fn next(&mut self, timeout: Duration) -> sudav::Result<Option<PilotInput>> {
        let term = |e: std::io::Error| sudav::Error::Link(format!("terminal input: {e}"));
        let mut timeout = timeout;
        loop {
            if !event::poll(timeout).map_err(term)? {
                return Ok(None);
            }
            if let Event::Key(k) = event::read().map_err(term)? {
                if k.kind != KeyEventKind::Release {
                    match key_action(&k) {
                        Some(KeyAction::Land) => self.stop.land(),
                        Some(KeyAction::Emergency) => self.stop.emergency(),
                        None => {
                            if let Some(input) = key_input(&k) {
                                return Ok(Some(input));
                            }
                        }
                    }
                }
            }
            // Keys that mean nothing to the cockpit: look for the next without waiting again.
            timeout = Duration::ZERO;
        }
    }
}
