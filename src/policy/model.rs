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
    /// The gate model of a gated model, its prediction workspace, and whether it shares the
    /// model's support (then its prediction reuses the model's kernel distances).
    gate: Option<(Arc<Model>, PredictWorkspace, bool)>,
}

impl ModelPolicy {
    /// A pilot for `model`; fails when the model records no feature spec.
    pub fn new(model: Arc<Model>) -> Result<ModelPolicy> {
        let spec = model.spec().cloned().ok_or_else(|| {
            Error::invalid("model", "it records no feature spec, so it cannot fly")
        })?;
        Self::with_spec(model, &spec)
    }

    /// A pilot for `model` with features made by `spec` (checked against the model's), with
    /// the heading hold the model was trained for (`heading_hold_gain` of its provenance,
    /// towards heading 0), if any.
    pub fn with_spec(model: Arc<Model>, spec: &FeatureSpec) -> Result<ModelPolicy> {
        model.check_spec(spec)?;
        let features = Workspace::new(spec)?;
        let predict = model.workspace();
        let hold = model
            .provenance
            .heading_hold_gain
            .map(|gain_per_rad| HeadingHold {
                gain_per_rad,
                goal_rad: 0.0,
            });
        let gate = model.gate.clone().map(|g| {
            let ws = g.workspace();
            let shared = g.shares_support(&model);
            (g, ws, shared)
        });
        Ok(ModelPolicy {
            gate,
            buffer: vec![0.0; spec.len()],
            model,
            hold,
            features,
            predict,
        })
    }

    /// Sets the heading hold: the command becomes `clamp(model + hold(heading))`, for models
    /// trained on the expert's command minus the same hold (`None`: no hold).
    pub fn with_hold(mut self, hold: Option<HeadingHold>) -> ModelPolicy {
        self.hold = hold;
        self
    }

    /// The yaw the model gives a frame.
    pub fn yaw_of(&mut self, frame: &GrayFrame) -> Result<f32> {
        self.features.extract(frame, &mut self.buffer)?;
        self.model.try_predict_one(&self.buffer, &mut self.predict)
    }

    /// The command flown for `frame` at `heading` (radians; `None` where it is not known, which
    /// leaves the hold out): the model's yaw plus the hold (scaled by the gate model's
    /// gate, [`Model::gate_value`], for a gated model), clamped to `[-1, 1]`.
    pub fn command_of(&mut self, frame: &GrayFrame, heading: Option<f64>) -> Result<f32> {
        let learned = self.yaw_of(frame)?;
        let hold = match (&self.hold, heading) {
            (Some(h), Some(heading)) => h.command(heading),
            _ => 0.0,
        };
        let gate = match &mut self.gate {
            Some((g, _, true)) if hold != 0.0 => g.gate_value(g.predict_again(&self.predict)),
            Some((g, ws, false)) if hold != 0.0 => {
                g.gate_value(g.try_predict_one(&self.buffer, ws)?)
            }
            _ => 1.0,
        };
        Ok((learned + gate * hold).clamp(-1.0, 1.0))
    }

    /// The heading hold flown with, if any.
    pub fn hold(&self) -> Option<HeadingHold> {
        self.hold
    }

    /// The features of the last frame flown (for recording them beside the command).
    pub fn last_features(&self) -> &[f32] {
        &self.buffer
    }
}

impl Policy for ModelPolicy {
    fn yaw(&mut self, obs: &Observation) -> Result<f32> {
        let heading = obs.heading_rad.or(obs.pose.map(|p| p.heading_rad));
        self.command_of(&obs.frame, heading)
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
        let e = crate::geometry::wrap_pi_keep_minus_pi(self.goal_rad - heading);
        (self.gain_per_rad * e) as f32
    }
}
