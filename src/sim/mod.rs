//! The built-in forest simulator: a seeded forest ([`forest`]), a ray-casting camera
//! ([`render`]), a kinematic vehicle with collision rules ([`vehicle`]), the oracle expert
//! ([`expert`]), flight metrics ([`metrics`]) and a top-down plot ([`plot`]).
//!
//! Conventions: `x` along the forest, `y` across; headings from `+x`, positive towards `+y`, which
//! is a clockwise (right) turn seen from above with `y` drawn downwards. A positive yaw command
//! turns right; at heading 0 the camera's right-hand image side looks towards `+y`.

pub mod expert;
pub mod fan;
pub mod forest;
pub mod lens;
pub mod metrics;
pub mod planner;
pub mod plot;
pub mod render;
pub mod settings;
mod texture;
pub mod vehicle;

use std::sync::Arc;
use std::time::Instant;

pub use expert::OracleExpert;
pub use forest::{Appearance, Forest, Trunk};
pub use lens::{Calibration, Lens, ARDRONE_FRONT};
pub use metrics::{FlightMetrics, Totals};
pub use render::Renderer;
pub use settings::SimSettings;
pub use vehicle::SimVehicle;

use crate::flight::{self, Ending, Policy, Recorder, SimPose};
use crate::image::GrayFrame;
use crate::policy::StopSwitch;
use crate::stop::StopHandle;
use crate::Result;

/// A finished simulated flight: its metrics and the positions flown.
#[derive(Clone, Debug)]
pub struct Flight {
    /// The flight's metrics.
    pub metrics: FlightMetrics,
    /// Positions, one per step, from the start.
    pub path: Vec<(f64, f64)>,
}

impl Flight {
    /// Where the flight failed (its last position), or `None` when it reached the end.
    pub fn failure_point(&self) -> Option<(f64, f64)> {
        match self.metrics.ending {
            Some(Ending::ReachedEnd) | None => None,
            Some(_) => self.path.last().copied(),
        }
    }
}

/// Flies `policy` through `forest` with the one flight loop, recording through `recorder`.
/// With `render_frames` false the observations carry empty frames (for pose-only policies).
pub fn fly(
    forest: Arc<Forest>,
    settings: &SimSettings,
    policy: &mut dyn Policy,
    recorder: &mut dyn Recorder,
    render_frames: bool,
) -> Result<Flight> {
    fly_until(forest, settings, policy, recorder, render_frames, None)
}

/// [`fly`] that a stop requested of `stop` ends after the current frame (the metrics' ending is
/// then [`Ending::Stopped`]).
pub fn fly_until(
    forest: Arc<Forest>,
    settings: &SimSettings,
    policy: &mut dyn Policy,
    recorder: &mut dyn Recorder,
    render_frames: bool,
    stop: Option<&StopHandle>,
) -> Result<Flight> {
    let mut vehicle = SimVehicle::new(forest, settings)?;
    vehicle.set_render_frames(render_frames);
    let ending = match stop {
        Some(stop) => {
            let mut switch = StopSwitch::new(&mut vehicle, stop.clone());
            flight::run(&mut switch, policy, recorder)?.0
        }
        None => flight::run(&mut vehicle, policy, recorder)?.0,
    };
    let mut metrics = vehicle.metrics().clone();
    if metrics.ending.is_none() {
        // Ended from outside the simulator (a stop).
        metrics.ending = Some(ending);
    }
    Ok(Flight {
        metrics,
        path: vehicle.path().to_vec(),
    })
}

/// Flies the oracle expert through the forest of `seed`.
pub fn fly_expert(
    seed: u64,
    settings: &SimSettings,
    recorder: &mut dyn Recorder,
    render_frames: bool,
) -> Result<(Arc<Forest>, Flight)> {
    let forest = Arc::new(Forest::generate(seed, settings)?);
    let mut expert = OracleExpert::new(forest.clone(), settings)?;
    let flight = fly(
        forest.clone(),
        settings,
        &mut expert,
        recorder,
        render_frames,
    )?;
    Ok((forest, flight))
}

/// The path the oracle expert flies through `forest` from the start of `settings` (pose only,
/// no frames rendered; deterministic): what a plot shows beside a model's flight.
pub fn expert_path(forest: &Arc<Forest>, settings: &SimSettings) -> Result<Vec<(f64, f64)>> {
    let mut expert = OracleExpert::new(forest.clone(), settings)?;
    let flight = fly(
        forest.clone(),
        settings,
        &mut expert,
        &mut flight::NoRecorder,
        false,
    )?;
    Ok(flight.path)
}

/// The title of a flight's top-down plot: the forest's seed, who flew, how it ended, how far.
pub fn plot_title(flight: &Flight, who: &str) -> String {
    format!(
        "forest seed {}, flown by {who}: {}, {:.1} m along x",
        flight.metrics.seed,
        metrics::ending_name(flight.metrics.ending),
        flight.metrics.distance_x_m
    )
}

/// Single-threaded speed of a simulator frame as a flight makes it, frames per second: renders
/// `frames` frames of `camera` (the default: the drone's 640 x 360) along a straight line
/// through the forest of seed 0 and turns each into the features' 320 x 240 input.
pub fn bench_render_fps(frames: usize, camera: &settings::CameraSettings) -> Result<f64> {
    let settings = SimSettings {
        camera: camera.clone(),
        ..SimSettings::default()
    };
    let forest = Forest::generate(0, &settings)?;
    let mut renderer = Renderer::new(
        &settings.camera,
        settings.vehicle.altitude_m,
        &forest.appearance,
    )?;
    let mut frame = GrayFrame::new(settings.camera.width, settings.camera.height);
    let (mut to_input, mut input) = (crate::image::FeatureInput::default(), GrayFrame::new(0, 0));
    let frames = frames.max(1);
    let start = Instant::now();
    for i in 0..frames {
        let pose = SimPose {
            x_m: settings.forest.start_x_m + 0.1 * (i % 1500) as f64,
            y_m: settings.forest.start_y_m + (i as f64 * 0.05).sin(),
            heading_rad: (i as f64 * 0.03).sin() * 0.5,
        };
        renderer.render(&forest, &pose, &mut frame);
        to_input.convert(&frame, &mut input);
        std::hint::black_box(&input);
    }
    Ok(frames as f64 / start.elapsed().as_secs_f64())
}
