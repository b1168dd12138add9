//! `sudav record --drone IP --pilot keyboard|joystick`: the drone flight of
//! [`sudav::app::drone_flight`] with a person steering the yaw through the cockpit, seeing the
//! camera in the terminal; the pilot's yaw is flown and written as each frame's label.

use super::{Args, FlightView, PilotKind};
use crate::cli::drone_flight;
use crate::cli::keys::TerminalKeys;
use crate::cli::term::Terminal;
use anyhow::bail;
use std::io::IsTerminal;
use std::net::IpAddr;
use sudav::app::drone_flight::PersonPilot;
use sudav::policy::{Joystick, PilotView};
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
    let mut opts = drone_flight::options(args.ports.config(ip), &args.flight)?;
    opts.output = Some(args.output.clone());
    opts.overwrite = args.overwrite;
    let mut pilot = person_pilot(kind)?;
    drone_flight::run(&opts, &mut pilot, args.json)
}

/// The person flying the drone from the terminal (the cockpit view of the camera) with the
/// keyboard or a gamepad.
pub fn person_pilot(kind: PilotKind) -> anyhow::Result<PersonPilot<'static>> {
    let joystick = match kind {
        PilotKind::Joystick => Some(Joystick::open()?),
        _ => None,
    };
    let view = Box::new(|| -> sudav::Result<Box<dyn PilotView>> {
        let term = Terminal::enter()
            .map_err(|e| sudav::Error::Terminal(format!("cannot take over the terminal: {e}")))?;
        Ok(Box::new(FlightView {
            term,
            blocks: HalfBlocks::new(),
            lines: Vec::new(),
            drone: true,
        }))
    });
    Ok(PersonPilot::new(joystick, Box::new(TerminalKeys), view))
}
