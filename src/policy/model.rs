//! A flight policy as a pilot: frame, features, predictions, yaw.

use std::sync::Arc;

use super::composed::{ComposedPolicy, Gate};
use super::ensemble::FlightPolicy;
use crate::features::{FeatureSpec, Workspace};
use crate::flight::{Observation, Policy};
use crate::image::GrayFrame;
use crate::model::{Model, PredictWorkspace};
use crate::{Error, Result};

/// One member of a [`ModelPolicy`]: its models and their prediction workspaces.
struct Member {
    model: Arc<Model>,
    avoid_gain: f32,
    hold: Option<HeadingHold>,
    predict: PredictWorkspace,
    /// The gate, its model's prediction workspace, and whether its model shares the avoidance
    /// model's support (then its prediction reuses the avoidance model's kernel distances).
    gate: Option<(Gate, PredictWorkspace, bool)>,
}

impl Member {
    /// The member for `policy`, whose avoidance model must take features of `spec`.
    fn new(policy: ComposedPolicy, spec: &FeatureSpec) -> Result<Member> {
        let ComposedPolicy {
            avoid: model,
            gate,
            hold,
            avoid_gain,
            ..
        } = policy;
        model.check_spec(spec)?;
        let predict = model.workspace();
        let gate = gate.map(|g| {
            let ws = g.model.workspace();
            let shared = g.model.shares_support(&model);
            (g, ws, shared)
        });
        Ok(Member {
            model,
            avoid_gain: avoid_gain as f32,
            hold,
            predict,
            gate,
        })
    }

    /// This member's command for the features `x` at `heading`.
    fn command(&mut self, x: &[f32], heading: Option<f64>) -> Result<f32> {
        let learned = self.model.try_predict_one(x, &mut self.predict)?;
        let hold = match (&self.hold, heading) {
            (Some(h), Some(heading)) => h.command(heading),
            _ => 0.0,
        };
        let gate = match &mut self.gate {
            Some((g, _, true)) if hold != 0.0 => g.value(g.model.predict_again(&self.predict)),
            Some((g, ws, false)) if hold != 0.0 => g.value(g.model.try_predict_one(x, ws)?),
            _ => 1.0,
        };
        Ok((self.avoid_gain * learned + gate * hold).clamp(-1.0, 1.0))
    }
}

/// Flies a [`FlightPolicy`] (one [`ComposedPolicy`], or the mean of several): extracts the
/// frame's features once and predicts the yaw, allocating nothing per frame (feature and
/// prediction buffers live here).
pub struct ModelPolicy {
    members: Vec<Member>,
    features: Workspace,
    buffer: Vec<f32>,
}

impl ModelPolicy {
    /// A pilot for `policy` (a [`FlightPolicy`], a [`ComposedPolicy`], or a bare model flown
    /// alone); fails when its avoidance model records no feature spec.
    pub fn new(policy: impl Into<FlightPolicy>) -> Result<ModelPolicy> {
        let policy = policy.into();
        let spec = policy.spec().cloned().ok_or_else(|| {
            Error::invalid("model", "it records no feature spec, so it cannot fly")
        })?;
        Self::with_spec(policy, &spec)
    }

    /// A pilot for `policy` with features made by `spec` (checked against every member's
    /// avoidance model), with each member's gate and heading hold.
    pub fn with_spec(policy: impl Into<FlightPolicy>, spec: &FeatureSpec) -> Result<ModelPolicy> {
        let members = policy
            .into()
            .into_members()
            .into_iter()
            .map(|m| Member::new(m, spec))
            .collect::<Result<Vec<_>>>()?;
        Ok(ModelPolicy {
            members,
            buffer: vec![0.0; spec.len()],
            features: Workspace::new(spec)?,
        })
    }

    /// Sets every member's heading hold: the command becomes `clamp(model + hold(heading))`,
    /// for models trained on the expert's command minus the same hold (`None`: no hold).
    pub fn with_hold(mut self, hold: Option<HeadingHold>) -> ModelPolicy {
        for m in &mut self.members {
            m.hold = hold;
        }
        self
    }

    /// The yaw the avoidance models give a frame (their mean prediction, before the avoidance
    /// gain).
    pub fn yaw_of(&mut self, frame: &GrayFrame) -> Result<f32> {
        self.features.extract(frame, &mut self.buffer)?;
        let mut sum = 0.0;
        for m in &mut self.members {
            sum += m.model.try_predict_one(&self.buffer, &mut m.predict)?;
        }
        Ok(sum / self.members.len() as f32)
    }

    /// The command flown for `frame` at `heading` (radians; `None` where it is not known, which
    /// leaves the hold out): for each member, its avoidance model's yaw times its avoidance
    /// gain plus its hold (scaled by its gate, [`Gate::value`], for a gated policy), clamped to
    /// `[-1, 1]`; the mean of the members' commands.
    pub fn command_of(&mut self, frame: &GrayFrame, heading: Option<f64>) -> Result<f32> {
        self.features.extract(frame, &mut self.buffer)?;
        self.command_of_buffer(heading)
    }

    /// [`ModelPolicy::command_of`] for a frame whose features are already known (a session's
    /// stored features): the same command as from the frame that made them.
    pub fn command_of_features(&mut self, features: &[f32], heading: Option<f64>) -> Result<f32> {
        if features.len() != self.buffer.len() {
            return Err(Error::invalid(
                "features",
                format!(
                    "{} features, the policy's spec makes {}",
                    features.len(),
                    self.buffer.len()
                ),
            ));
        }
        self.buffer.copy_from_slice(features);
        self.command_of_buffer(heading)
    }

    /// The command for the features in `self.buffer`.
    fn command_of_buffer(&mut self, heading: Option<f64>) -> Result<f32> {
        if let [one] = self.members.as_mut_slice() {
            // One member flies its own command, as before ensembles.
            return one.command(&self.buffer, heading);
        }
        let mut sum = 0.0;
        for m in &mut self.members {
            sum += m.command(&self.buffer, heading)?;
        }
        Ok(sum / self.members.len() as f32)
    }

    /// The heading hold flown with (the first member's; a DAgger run's members share it), if
    /// any.
    pub fn hold(&self) -> Option<HeadingHold> {
        self.members.first().and_then(|m| m.hold)
    }

    /// Members whose commands are averaged (1: a single policy).
    pub fn members(&self) -> usize {
        self.members.len()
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

/// A proportional heading hold towards a goal heading: `gain * wrap(goal - heading)`, clamped
/// to `+-max` where a maximum is given.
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
    /// The hold is clamped to `+-max` (command units); `None`: unclamped (the command's own
    /// clamp to `[-1, 1]` still applies).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
}

impl HeadingHold {
    /// The hold's share of the command at `heading` (radians), clamped to `+-max` only.
    pub fn command(&self, heading: f64) -> f32 {
        let e = crate::geometry::wrap_pi_keep_minus_pi(self.goal_rad - heading);
        let hold = self.gain_per_rad * e;
        match self.max {
            Some(m) => hold.clamp(-m, m) as f32,
            None => hold as f32,
        }
    }

    /// A hold of `gain_per_rad` towards heading 0, unclamped.
    pub fn towards_zero(gain_per_rad: f64) -> HeadingHold {
        HeadingHold {
            gain_per_rad,
            goal_rad: 0.0,
            max: None,
        }
    }
}
