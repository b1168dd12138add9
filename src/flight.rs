//! The one flight loop: `vehicle.frame() -> policy.yaw(frame) -> vehicle.command(yaw) -> recorder`.
//!
//! Vehicles (simulator, AR.Drone 2.0), policies (pilot, expert, model) and recorders (session
//! writer) plug in through the traits below; `record`, `fly` and `dagger` all use [`run`].

use crate::image::GrayFrame;
use crate::Result;

/// Ground truth a simulator knows about the vehicle at a frame (absent on a real drone).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SimPose {
    /// Position along the forest, metres.
    pub x_m: f64,
    /// Position across the forest, metres.
    pub y_m: f64,
    /// Heading, radians, 0 = +x, positive turns right (clockwise from above).
    pub heading_rad: f64,
}

/// One camera frame with what the vehicle knows at that instant.
#[derive(Clone, Debug)]
pub struct Observation {
    /// Index of the frame in this flight, from 0.
    pub index: usize,
    /// Time since the flight started, seconds.
    pub t_s: f64,
    /// The camera frame (320 x 240 gray for the default feature spec).
    pub frame: GrayFrame,
    /// The simulator's pose, when the vehicle is simulated.
    pub pose: Option<SimPose>,
    /// The heading from the flight's goal direction, radians, positive to the right, where the
    /// vehicle knows it: the simulator's pose heading (from `+x`); on a drone, the navdata psi
    /// less the psi of the flight's first frame.
    pub heading_rad: Option<f64>,
}

/// Why a flight ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ending {
    /// Reached the end of the forest.
    ReachedEnd,
    /// Hit a trunk.
    Collision,
    /// Left the forest sideways.
    LeftForest,
    /// Ran out of time.
    Timeout,
    /// The pilot or the user stopped it.
    Stopped,
    /// The vehicle link failed (drone).
    LinkLost,
}

/// What the vehicle reports after a command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Step {
    /// The flight goes on.
    Continue,
    /// The flight is over.
    Done(Ending),
}

/// Something that flies: yields camera frames and takes yaw commands in `[-1, 1]`.
pub trait Vehicle {
    /// The next camera frame; waits for it at the control rate.
    fn observe(&mut self) -> Result<Observation>;
    /// Applies a yaw command in `[-1, 1]` until the next frame.
    fn command(&mut self, yaw: f32) -> Result<Step>;
}

/// Something that steers: a pilot, the oracle expert, or a trained model.
pub trait Policy {
    /// The yaw command in `[-1, 1]` for this observation.
    fn yaw(&mut self, obs: &Observation) -> Result<f32>;
}

/// Something that keeps the flight: a session writer, or nothing.
pub trait Recorder {
    /// Records a frame and the command flown for it.
    fn record(&mut self, obs: &Observation, yaw: f32) -> Result<()>;
}

/// A recorder that keeps nothing.
pub struct NoRecorder;

impl Recorder for NoRecorder {
    fn record(&mut self, _obs: &Observation, _yaw: f32) -> Result<()> {
        Ok(())
    }
}

/// Flies until the vehicle says the flight is over; returns how it ended and the frame count.
pub fn run(
    vehicle: &mut dyn Vehicle,
    policy: &mut dyn Policy,
    recorder: &mut dyn Recorder,
) -> Result<(Ending, usize)> {
    let mut frames = 0;
    loop {
        let obs = vehicle.observe()?;
        let yaw = policy.yaw(&obs)?.clamp(-1.0, 1.0);
        recorder.record(&obs, yaw)?;
        frames += 1;
        if let Step::Done(ending) = vehicle.command(yaw)? {
            return Ok((ending, frames));
        }
    }
}
