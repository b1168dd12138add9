//! The simulated vehicle: a kinematic unicycle at constant speed and altitude in a forest, with
//! collision, bounds and timeout rules, a camera, and the flight's metrics.

use std::sync::Arc;
use std::time::Instant;

use super::forest::Forest;
use super::metrics::FlightMetrics;
use super::render::Renderer;
use super::settings::SimSettings;
use crate::flight::{Ending, Observation, SimPose, Step, Vehicle};
use crate::image::{FeatureInput, GrayFrame, INPUT_HEIGHT, INPUT_WIDTH};
use crate::{Error, Result};

/// The simulated drone in a forest; implements [`Vehicle`].
pub struct SimVehicle {
    settings: SimSettings,
    forest: Arc<Forest>,
    renderer: Renderer,
    /// The camera's frame before it becomes the features' input.
    camera_frame: GrayFrame,
    to_input: FeatureInput,
    render_frames: bool,
    pose: SimPose,
    steps: usize,
    abs_yaw_sum: f64,
    metrics: FlightMetrics,
    path: Vec<(f64, f64)>,
    started: Option<Instant>,
}

impl SimVehicle {
    /// A vehicle at the settings' start pose in `forest`.
    pub fn new(forest: Arc<Forest>, settings: &SimSettings) -> Result<SimVehicle> {
        settings.validate()?;
        let renderer = Renderer::new(
            &settings.camera,
            settings.vehicle.altitude_m,
            &forest.appearance,
        )?;
        let f = &settings.forest;
        let pose = SimPose {
            x_m: f.start_x_m,
            y_m: f.start_y_m,
            heading_rad: f.start_heading_deg.to_radians(),
        };
        let mut vehicle = SimVehicle {
            settings: settings.clone(),
            camera_frame: GrayFrame::new(settings.camera.width, settings.camera.height),
            to_input: FeatureInput::default(),
            renderer,
            render_frames: true,
            pose,
            steps: 0,
            abs_yaw_sum: 0.0,
            metrics: FlightMetrics {
                seed: forest.seed,
                success: false,
                ending: None,
                distance_x_m: 0.0,
                path_m: 0.0,
                collisions: 0,
                min_clearance_m: f64::INFINITY,
                mean_abs_yaw: 0.0,
                frames: 0,
                sim_time_s: 0.0,
                wall_time_s: 0.0,
                end_x_m: pose.x_m,
                end_y_m: pose.y_m,
            },
            path: vec![(pose.x_m, pose.y_m)],
            started: None,
            forest,
        };
        vehicle.check_clearance();
        Ok(vehicle)
    }

    /// Turns rendering off (observations then carry an empty 0 x 0 frame): for policies that
    /// need only the pose, such as the oracle expert, when no frames are kept.
    pub fn set_render_frames(&mut self, on: bool) {
        self.render_frames = on;
    }

    /// The current pose.
    pub fn pose(&self) -> SimPose {
        self.pose
    }

    /// The forest flown.
    pub fn forest(&self) -> &Arc<Forest> {
        &self.forest
    }

    /// The metrics so far (final once the flight is over).
    pub fn metrics(&self) -> &FlightMetrics {
        &self.metrics
    }

    /// The positions flown, one per step, starting at the start position.
    pub fn path(&self) -> &[(f64, f64)] {
        &self.path
    }

    /// How the flight ended, if it has.
    pub fn ending(&self) -> Option<Ending> {
        self.metrics.ending
    }

    /// Renders the camera's view from the current pose into `out` (the camera's size; no
    /// allocation once `out` has it).
    pub fn render_into(&mut self, out: &mut GrayFrame) {
        self.renderer.render(&self.forest, &self.pose, out);
    }

    /// The clearance at the current pose; updates the minimum; true when in collision.
    fn check_clearance(&mut self) -> bool {
        let r = self.settings.vehicle.radius_m;
        let reach = r + 5.0;
        if let Some((surface, _)) = self
            .forest
            .nearest_surface(self.pose.x_m, self.pose.y_m, reach)
        {
            let clearance = surface - r;
            self.metrics.min_clearance_m = self.metrics.min_clearance_m.min(clearance);
            return clearance < 0.0;
        }
        false
    }

    fn finish(&mut self, ending: Ending) -> Step {
        self.metrics.ending = Some(ending);
        self.metrics.success = ending == Ending::ReachedEnd;
        if ending == Ending::Collision {
            self.metrics.collisions += 1;
        }
        Step::Done(ending)
    }
}

impl Vehicle for SimVehicle {
    fn observe(&mut self) -> Result<Observation> {
        if self.started.is_none() {
            self.started = Some(Instant::now());
        }
        let frame = if self.render_frames {
            self.renderer
                .render(&self.forest, &self.pose, &mut self.camera_frame);
            let mut frame = GrayFrame::new(INPUT_WIDTH, INPUT_HEIGHT);
            self.to_input.convert(&self.camera_frame, &mut frame);
            frame
        } else {
            GrayFrame::new(0, 0)
        };
        self.metrics.frames += 1;
        Ok(Observation {
            index: self.steps,
            t_s: self.steps as f64 * self.settings.vehicle.dt_s,
            frame,
            pose: Some(self.pose),
            heading_rad: Some(self.pose.heading_rad),
        })
    }

    fn command(&mut self, yaw: f32) -> Result<Step> {
        if let Some(ending) = self.metrics.ending {
            return Ok(Step::Done(ending));
        }
        if !yaw.is_finite() {
            return Err(Error::invalid("yaw command", format!("{yaw}")));
        }
        let u = yaw.clamp(-1.0, 1.0) as f64;
        let v = &self.settings.vehicle;
        let f = &self.settings.forest;
        self.pose.heading_rad += u * v.yaw_rate_max_radps * v.dt_s;
        let step = v.speed_mps * v.dt_s;
        self.pose.x_m += step * self.pose.heading_rad.cos();
        self.pose.y_m += step * self.pose.heading_rad.sin();
        self.steps += 1;
        self.abs_yaw_sum += u.abs();
        let (timeout, length, width, start_x) = (v.timeout_s, f.length_m, f.width_m, f.start_x_m);
        let sim_time = self.steps as f64 * v.dt_s;
        self.path.push((self.pose.x_m, self.pose.y_m));
        self.metrics.path_m += step;
        self.metrics.sim_time_s = sim_time;
        self.metrics.distance_x_m = self.pose.x_m - start_x;
        self.metrics.end_x_m = self.pose.x_m;
        self.metrics.end_y_m = self.pose.y_m;
        self.metrics.mean_abs_yaw = self.abs_yaw_sum / self.steps as f64;
        if let Some(t0) = self.started {
            self.metrics.wall_time_s = t0.elapsed().as_secs_f64();
        }
        let (x, y) = (self.pose.x_m, self.pose.y_m);
        if self.check_clearance() {
            return Ok(self.finish(Ending::Collision));
        }
        if x >= length {
            return Ok(self.finish(Ending::ReachedEnd));
        }
        if !(0.0..=width).contains(&y) || x < 0.0 {
            return Ok(self.finish(Ending::LeftForest));
        }
        if sim_time >= timeout - 1e-9 {
            return Ok(self.finish(Ending::Timeout));
        }
        Ok(Step::Continue)
    }
}
