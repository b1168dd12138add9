//! `sudav fly`: flies a vehicle with a policy and reports the flight metrics.
//!
//! The built-in simulator (`--sim`) with the oracle expert (`--expert`) or a trained model
//! (`--model`) over one or many forests, or an AR.Drone 2.0 (`--drone IP`, in the `drone`
//! submodule) with a trained model; vehicles and policies are selected by the two argument
//! groups below.

use crate::cli::out::outln;
pub(crate) mod drone;

use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{bail, Context};
use std::io::IsTerminal;

use super::check::PortArgs;
use super::drone_flight::FlightArgs;

use super::watch::{Screen, SimView, SIM_HELP};
use sudav::app::drone_flight::Watched;
use sudav::app::fly_forests;
use sudav::flight::Policy;
use sudav::policy::{FlightPolicy, ModelPolicy};
use sudav::session::Pilot;
use sudav::sim::metrics::ending_name;
use sudav::sim::{FlightMetrics, Forest, SimSettings, Totals};
use sudav::stop::StopHandle;

/// Arguments of `sudav fly`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub vehicle: VehicleArgs,
    #[command(flatten)]
    pub policy: PolicyArgs,
    /// The drone's ports (with --drone).
    #[command(flatten)]
    pub ports: PortArgs,
    /// The drone flight's flags.
    #[command(flatten)]
    pub flight: FlightArgs,
    /// Seed of the first forest; forest i of --forests uses seed SEED + i.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of forests to fly (seeds SEED, SEED + 1, ...), in parallel.
    #[arg(long, default_value_t = 1, conflicts_with = "drone", value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub forests: u64,
    /// Randomise textures, light and trunk radii per forest (drawn from each forest's seed).
    #[arg(long, conflicts_with = "drone")]
    pub variation: bool,
    /// Simulator settings as JSON (fields of SimSettings; missing fields keep their defaults).
    #[arg(long, value_name = "FILE", conflicts_with = "drone")]
    pub sim_settings: Option<PathBuf>,
    /// Number of trunks per forest (overrides the settings file).
    #[arg(long, value_name = "N", conflicts_with = "drone")]
    pub trunks: Option<usize>,
    /// Forward speed in m/s (overrides the settings file).
    #[arg(long, value_name = "M_PER_S", conflicts_with = "drone")]
    pub speed: Option<f64>,
    /// Do not render camera frames (faster; only for policies that steer from the simulator's
    /// pose, such as --expert; not with -o).
    #[arg(long, conflicts_with_all = ["drone", "output", "model"])]
    pub no_frames: bool,
    /// Directory to save the flights in: each as a session DIR/forest-SEED/ (session.json,
    /// frames/, flown.csv, labels.csv) with the flight's metrics.json and a top-down plot.png
    /// (trunks, flown path, red cross where it failed) and plot.svg (the same with a title, a
    /// legend, a scale bar and, for a model, the expert's path) beside the session files.
    #[arg(short = 'o', long, value_name = "DIR")]
    pub output: Option<PathBuf>,
    /// Replace sessions that already exist in DIR (otherwise an existing session is an error);
    /// each replaced session's old files (frames, CSV files, navdata.csv, feature cache,
    /// metrics.json, plot.png, plot.svg) are removed first.
    #[arg(long, alias = "force", requires = "output")]
    pub overwrite: bool,
    /// Print the totals (and every flight's metrics under "flights") as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Threads for flying forests in parallel (default: all cores).
    #[arg(long, value_name = "N", conflicts_with = "drone")]
    pub threads: Option<usize>,
    /// Watch the flight (with --sim --model, one forest, in a terminal): the camera in
    /// half-blocks, the yaw bar, the position and the frame rate, flown at the simulator's
    /// control rate (real time) instead of as fast as it runs; q, Esc or Ctrl-C end it. With
    /// --drone the view is on whenever there is a terminal.
    #[arg(long, requires = "model", conflicts_with_all = ["drone", "no_frames"])]
    pub view: bool,
}

/// What flies (exactly one).
#[derive(clap::Args)]
#[group(required = true, multiple = false)]
pub struct VehicleArgs {
    /// Fly the built-in forest simulator.
    #[arg(long, conflicts_with_all = ["at_port", "navdata_port", "video_port"])]
    pub sim: bool,
    /// Fly an AR.Drone 2.0 at this address (192.168.1.1 on its own Wi-Fi, 127.0.0.1 for
    /// `sudav emulate`) with --model: flat trim, take-off, climb to --altitude, wait for the start
    /// key, then forward at --pitch with the model's yaw; q, Esc or Ctrl-C land, `!` cuts the
    /// motors. With -o the session is DIR itself, with navdata.csv beside flown.csv.
    #[arg(long, value_name = "IP")]
    pub drone: Option<IpAddr>,
}

/// Who steers (exactly one).
#[derive(clap::Args)]
#[group(required = true, multiple = false)]
pub struct PolicyArgs {
    /// The simulator's oracle expert (knows the trunks; needs --sim).
    #[arg(long, conflicts_with = "drone")]
    pub expert: bool,
    /// A trained model directory (`sudav train` / `sudav dagger`): frame, features, prediction,
    /// command at the control rate; with -o the session is ready for `sudav relabel`.
    #[arg(long, value_name = "MODEL")]
    pub model: Option<PathBuf>,
}

/// Runs `sudav fly`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(ip) = args.vehicle.drone {
        return drone::run(ip, &args);
    }
    let model = match &args.policy.model {
        Some(dir) => Some(
            FlightPolicy::load(dir)
                .with_context(|| format!("cannot load the model {}", dir.display()))?,
        ),
        None => None,
    };
    let pilot = match &args.policy.model {
        Some(dir) => Pilot::Model {
            path: dir.display().to_string(),
        },
        None => Pilot::Expert,
    };
    let settings = load_settings(&args)?;
    if args.view {
        if args.forests != 1 {
            bail!("--view shows one flight: pass --forests 1 (the default)");
        }
        if !(std::io::stdout().is_terminal() && std::io::stdin().is_terminal()) {
            bail!("--view needs a terminal (stdin and stdout)");
        }
    }
    let stop = args.view.then(StopHandle::new);
    let seeds: Vec<u64> = (0..args.forests)
        .map(|i| args.seed.wrapping_add(i))
        .collect();
    let progress = if args.view {
        // The view owns the screen.
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(seeds.len() as u64)
    };
    progress.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} forests {elapsed} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let opts = fly_forests::Options {
        settings: &settings,
        seeds,
        render_frames: !args.no_frames,
        sessions: args.output.as_ref().map(|dir| fly_forests::Sessions {
            dir: dir.clone(),
            overwrite: args.overwrite,
            pilot,
        }),
        threads: args.threads.map(|n| n.max(1)),
        keep_paths: false,
        stop: stop.clone(),
    };
    let dt = std::time::Duration::from_secs_f64(settings.vehicle.dt_s);
    let model_policy = model.as_ref().map(|m| {
        let stop = stop.clone();
        move |_: &Arc<Forest>| -> sudav::Result<Box<dyn Policy>> {
            let policy = Box::new(ModelPolicy::new(m.clone())?);
            match &stop {
                Some(stop) => {
                    let view = SimView {
                        screen: Screen::terminal(SIM_HELP)?,
                        stop: stop.clone(),
                    };
                    Ok(Box::new(Watched::new(policy, Box::new(view)).paced(dt)))
                }
                None => Ok(policy),
            }
        }
    });
    let policy: fly_forests::PolicyFor<'_> = match &model_policy {
        Some(f) => Some(f),
        None => None,
    };
    let report = fly_forests::run(&opts, policy, &|_| progress.inc(1))?;
    progress.finish_and_clear();
    let (flights, totals) = (&report.flights, &report.totals);
    if args.json {
        let mut value = serde_json::to_value(totals)?;
        if let serde_json::Value::Object(map) = &mut value {
            map.insert("first_seed".into(), args.seed.into());
            map.insert("variation".into(), settings.variation.into());
            map.insert("flights".into(), serde_json::to_value(flights)?);
        }
        outln!("{}", serde_json::to_string(&value)?);
    } else {
        print_table(flights, totals)?;
    }
    Ok(())
}

/// The settings from the file (if any) and the flags.
fn load_settings(args: &Args) -> anyhow::Result<SimSettings> {
    sim_settings(
        args.sim_settings.as_deref(),
        args.variation,
        args.trunks,
        args.speed,
    )
}

/// The simulator settings from `file` (if any) with `--variation`, `--trunks` and `--speed`
/// over them (`fly --sim`, `compare --sim`).
pub(crate) fn sim_settings(
    file: Option<&std::path::Path>,
    variation: bool,
    trunks: Option<usize>,
    speed: Option<f64>,
) -> anyhow::Result<SimSettings> {
    let mut settings = match file {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            serde_json::from_str::<SimSettings>(&text).map_err(|e| {
                anyhow::anyhow!(
                    "{}:{}: invalid simulator settings: {e}",
                    path.display(),
                    e.line()
                )
            })?
        }
        None => SimSettings::default(),
    };
    if variation {
        settings.variation = true;
    }
    if let Some(n) = trunks {
        settings.forest.trunks = n;
    }
    if let Some(v) = speed {
        settings.vehicle.speed_mps = v;
    }
    settings.validate()?;
    Ok(settings)
}

fn print_table(flights: &[FlightMetrics], totals: &Totals) -> anyhow::Result<()> {
    outln!(
        "{:>8}  {:>7}  {:>12}  {:<12}  {:>13}  {:>8}  {:>8}  {:>8}",
        "seed",
        "success",
        "distance_x_m",
        "ending",
        "min_clear_m",
        "mean_yaw",
        "frames",
        "wall_s"
    );
    for m in flights {
        outln!(
            "{:>8}  {:>7}  {:>12.1}  {:<12}  {:>13.3}  {:>8.3}  {:>8}  {:>8.2}",
            m.seed,
            if m.success { "yes" } else { "no" },
            m.distance_x_m,
            ending_name(m.ending),
            m.min_clearance_m,
            m.mean_abs_yaw,
            m.frames,
            m.wall_time_s
        );
    }
    outln!(
        "total: {} forests, {} reached the end ({:.1} %), mean distance {:.1} m, {} collisions, \
         {} left the forest, {} timeouts, min clearance {:.3} m, {} frames, {:.1} s",
        totals.forests,
        totals.successes,
        100.0 * totals.success_rate,
        totals.mean_distance_m,
        totals.collisions,
        totals.left_forest,
        totals.timeouts,
        totals.min_clearance_m,
        totals.frames,
        totals.wall_time_s
    );
    if !totals.failed_seeds.is_empty() {
        let seeds: Vec<String> = totals.failed_seeds.iter().map(|s| s.to_string()).collect();
        outln!("failed seeds: {}", seeds.join(" "));
    }
    Ok(())
}
