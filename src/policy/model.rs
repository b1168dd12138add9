//! A trained kernel ridge model as a pilot: frame, features, prediction, yaw.

use std::sync::Arc;

use crate::features::{FeatureSpec, Workspace};
use crate::flight::{Observation, Policy};
use crate::image::GrayFrame;
use crate::model::{Model, PredictWorkspace};
use crate::{Error, Result};

/// Flies a model: extracts the frame's features and predicts the yaw, allocating nothing per
/// frame (feature and prediction buffers live here).
pub struct ModelPolicy {
    model: Arc<Model>,
    hold: Option<HeadingHold>,
    features: Workspace,
    buffer: Vec<f32>,
    predict: PredictWorkspace,
}

impl ModelPolicy {
    /// A pilot for `model`; fails when the model records no feature spec.
    pub fn new(model: Arc<Model>) -> Result<ModelPolicy> {
        let spec = model.spec().cloned().ok_or_else(|| {
            Error::invalid("model", "it records no feature spec, so it cannot fly")
        })?;
        Self::with_spec(model, &spec)
    }

    /// A pilot for `model` with features made by `spec` (checked against the model's).
    pub fn with_spec(model: Arc<Model>, spec: &FeatureSpec) -> Result<ModelPolicy> {
        model.check_spec(spec)?;
        let features = Workspace::new(spec)?;
        let predict = model.workspace();
        Ok(ModelPolicy {
            buffer: vec![0.0; spec.len()],
            model,
            hold: None,
            features,
            predict,
        })
    }

    /// Adds a heading hold: the command becomes `clamp(model + hold(heading))`, for models
    /// trained on the expert's command minus the same hold.
    pub fn with_hold(mut self, hold: Option<HeadingHold>) -> ModelPolicy {
        self.hold = hold;
        self
    }

    /// The yaw the model gives a frame.
    pub fn yaw_of(&mut self, frame: &GrayFrame) -> Result<f32> {
        self.features.extract(frame, &mut self.buffer)?;
        self.model.try_predict_one(&self.buffer, &mut self.predict)
    }

    /// The features of the last frame flown (for recording them beside the command).
    pub fn last_features(&self) -> &[f32] {
        &self.buffer
    }
}

impl Policy for ModelPolicy {
    fn yaw(&mut self, obs: &Observation) -> Result<f32> {
        let learned = self.yaw_of(&obs.frame)?;
        let hold = match (&self.hold, obs.pose) {
            (Some(h), Some(p)) => h.command(p.heading_rad),
            _ => 0.0,
        };
        Ok((learned + hold).clamp(-1.0, 1.0))
    }
}

/// A proportional heading hold towards a goal heading: `gain * wrap(goal - heading)`.
///
/// A uniform forest shows no cue of the goal direction, so an image-only model cannot learn
/// the part of the expert's command that turns back towards the goal; with a hold the model
/// learns the residual (the avoidance) and the hold supplies the rest from the vehicle's
/// heading (the simulator's pose, or the AR.Drone's navdata psi).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeadingHold {
    /// Command per radian of heading error.
    pub gain_per_rad: f64,
    /// The goal heading, radians.
    pub goal_rad: f64,
}

impl HeadingHold {
    /// The hold's share of the command at `heading` (radians), unclamped.
    pub fn command(&self, heading: f64) -> f32 {
        let e = (self.goal_rad - heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        (self.gain_per_rad * e) as f32
    }
}
