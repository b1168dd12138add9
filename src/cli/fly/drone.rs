//! `sudav fly --drone IP --model MODEL`: the shared drone flight of [`crate::cli::drone_flight`]
//! (flat trim, take-off and climb, the start key, forward at a constant pitch, session with
//! navdata.csv, landing however it ends) with the model's yaw at the control rate.

use super::Args;
use crate::cli::drone_flight::{self, DronePilot, Forward, Options};
use anyhow::{bail, Context};
use std::net::IpAddr;
use std::path::PathBuf;
use sudav::flight::{self, Ending};
use sudav::policy::{ComposedPolicy, ModelPolicy};
use sudav::session::Pilot;

/// Runs the drone flight.
pub fn run(ip: IpAddr, args: &Args) -> anyhow::Result<()> {
    check_flags(args)?;
    let Some(model_dir) = &args.policy.model else {
        bail!("--drone flies a trained model: pass --model MODEL");
    };
    let mut opts = Options::new(args.ports.config(ip), &args.flight)?;
    let model = ComposedPolicy::load(model_dir)
        .with_context(|| format!("cannot load the model {}", model_dir.display()))?;
    let policy = ModelPolicy::new(model.clone())
        .with_context(|| format!("model {}", model_dir.display()))?;
    let spec = model
        .spec()
        .cloned()
        .context("the model records no feature spec")?;
    opts.config.frame_size = (spec.width, spec.height);
    opts.json = args.json;
    opts.output = args.output.clone();
    opts.overwrite = args.overwrite;
    let mut pilot = ModelPilot {
        dir: model_dir.clone(),
        policy,
    };
    drone_flight::run(opts, &mut pilot)
}

/// A trained model steering the drone.
struct ModelPilot {
    dir: PathBuf,
    policy: ModelPolicy,
}

impl DronePilot for ModelPilot {
    fn session_pilot(&self) -> Pilot {
        Pilot::Model {
            path: self.dir.display().to_string(),
        }
    }

    fn vehicle_reads_keys(&self) -> bool {
        true
    }

    fn fly(&mut self, forward: Forward<'_>) -> sudav::Result<(Ending, usize)> {
        flight::run(forward.vehicle, &mut self.policy, forward.recorder)
    }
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
