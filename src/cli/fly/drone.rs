//! `sudav fly --drone IP --model MODEL`: the drone flight of [`sudav::app::drone_flight`] with
//! the model's yaw at the control rate.

use super::Args;
use crate::cli::drone_flight;
use anyhow::{bail, Context};
use std::net::IpAddr;
use sudav::app::drone_flight::ModelPilot;
use sudav::policy::ComposedPolicy;

/// Runs the drone flight.
pub fn run(ip: IpAddr, args: &Args) -> anyhow::Result<()> {
    let Some(model_dir) = &args.policy.model else {
        bail!("--expert needs the simulator's trunks: with --drone IP pass --model MODEL");
    };
    let mut opts = drone_flight::options(args.ports.config(ip), &args.flight)?;
    let model = ComposedPolicy::load(model_dir)
        .with_context(|| format!("cannot load the model {}", model_dir.display()))?;
    let mut pilot = ModelPilot::new(model_dir.clone(), model)
        .with_context(|| format!("model {}", model_dir.display()))?;
    opts.config.frame_size = pilot.frame_size();
    opts.output = args.output.clone();
    opts.overwrite = args.overwrite;
    drone_flight::run(&opts, &mut pilot, args.json)
}
