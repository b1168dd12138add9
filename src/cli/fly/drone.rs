//! `sudav fly --drone IP --model MODEL`: the drone flight of [`sudav::app::drone_flight`] with
//! the model's yaw at the control rate, shown as it flies forward (the camera, the yaw, the
//! drone's state: [`crate::cli::watch`]) on the terminal or in a window.

use super::Args;
use crate::cli::drone_flight;
use crate::cli::watch::{ModelView, Screen, DRONE_HELP};
use anyhow::{bail, Context};
use std::io::IsTerminal;
use std::net::IpAddr;
use sudav::app::drone_flight::{ModelPilot, Watcher, WatcherFactory};
use sudav::policy::FlightPolicy;

/// Runs the drone flight.
pub fn run(ip: IpAddr, args: &Args) -> anyhow::Result<()> {
    let Some(model_dir) = &args.policy.model else {
        bail!("--expert needs the simulator's trunks: with --drone IP pass --model MODEL");
    };
    let mut opts = drone_flight::options(args.ports.config(ip), &args.flight)?;
    let model = FlightPolicy::load(model_dir)
        .with_context(|| format!("cannot load the model {}", model_dir.display()))?;
    let mut pilot = ModelPilot::new(model_dir.clone(), model)
        .with_context(|| format!("model {}", model_dir.display()))?;
    // The view of the forward flight: in a window, or on the terminal when there is one (not
    // when the output goes to a file or a pipe: the progress lines stay as they are).
    let tty = std::io::stdout().is_terminal() && std::io::stdin().is_terminal();
    if args.flight.window || tty {
        pilot = pilot.with_view(view_factory(args.flight.window)?);
    }
    opts.config.frame_size = pilot.frame_size();
    opts.output = args.output.clone();
    opts.overwrite = args.overwrite;
    drone_flight::run(&opts, &mut pilot, args.json)
}

/// The model's view of the forward flight: on the terminal, or with `window` in an OpenCV
/// window opened now (so that a missing display fails before the take-off, not in the air).
pub fn view_factory(window: bool) -> anyhow::Result<WatcherFactory> {
    let mut screen = Screen::opener(window, DRONE_HELP)?;
    Ok(Box::new(move || -> sudav::Result<Box<dyn Watcher>> {
        Ok(Box::new(ModelView { screen: screen()? }))
    }))
}
