//! How a flight policy is composed of kernel ridge models: an avoidance model, an optional gate
//! model with its power, and an optional heading hold.
//!
//! The command flown for a frame `x` at heading `h` is
//! `clamp(avoid_gain * avoid(x) + gate(x) * hold(h), -1, 1)`, with
//! `gate(x) = clamp(g(x), 0, 1)^power` for a gate model `g` (1 without one) and
//! `hold(h) = gain * wrap(goal - h)`, clamped to `+-max` where the hold has one (0 without a
//! hold or a known heading).
//! [`ModelPolicy`](super::ModelPolicy) flies it; [`super::store`] keeps it on disk.

use std::sync::Arc;

use crate::features::FeatureSpec;
use crate::model::{FitReport, JointFit, Model, NormalEquations};
use crate::policy::HeadingHold;
use crate::{Error, Result};

/// A gate model and the power its clamped prediction is raised to.
#[derive(Clone, Debug)]
pub struct Gate {
    /// Predicts how free the goal direction is in the view (fitted beside the avoidance model).
    pub model: Arc<Model>,
    /// The gate is the clamped prediction to this power (1: the clamped prediction itself).
    pub power: f64,
}

impl Gate {
    /// The gate a raw `prediction` of the gate model makes: clamped to `[0, 1]`, then raised to
    /// the power.
    pub fn value(&self, prediction: f32) -> f32 {
        let p = prediction.clamp(0.0, 1.0);
        // A power of 1 leaves the clamped prediction as it is (what models without a recorded
        // power have always flown).
        if self.power == 1.0 {
            p
        } else {
            p.powf(self.power as f32)
        }
    }
}

/// A flight policy: the models it flies and how their predictions make the command.
#[derive(Clone, Debug)]
pub struct ComposedPolicy {
    /// The avoidance model: the command less the gated heading hold.
    pub avoid: Arc<Model>,
    /// The gate scaling the heading hold; `None`: the hold is added whole.
    pub gate: Option<Gate>,
    /// The heading hold added to the avoidance; `None`: the avoidance model's yaw alone.
    pub hold: Option<HeadingHold>,
    /// The sums of a joint fit ([`JointFit`]): the avoidance and gate models were fitted
    /// together to plain labels (a person's), and [`ComposedPolicy::update`] adds frames to both.
    pub joint: Option<Arc<NormalEquations>>,
    /// The avoidance model's prediction is flown times this (1: as fitted). Above 1 it undoes
    /// part of the ridge's shrinkage of the large turns a trunk ahead needs (BENCHMARKS.md,
    /// "The avoidance gain").
    pub avoid_gain: f64,
}

/// The avoidance gain of a policy flown as fitted (and of files and runs saved before the gain).
pub(crate) fn unit_gain() -> f64 {
    1.0
}

impl From<Arc<Model>> for ComposedPolicy {
    fn from(avoid: Arc<Model>) -> Self {
        ComposedPolicy {
            avoid,
            gate: None,
            hold: None,
            joint: None,
            avoid_gain: 1.0,
        }
    }
}

impl From<Model> for ComposedPolicy {
    fn from(avoid: Model) -> Self {
        Arc::new(avoid).into()
    }
}

impl ComposedPolicy {
    /// The feature spec the avoidance model was trained on.
    pub fn spec(&self) -> Option<&FeatureSpec> {
        self.avoid.spec()
    }

    /// Whether a gate model scales the heading hold.
    pub fn is_gated(&self) -> bool {
        self.gate.is_some()
    }

    /// Refuses parts that cannot fly together: a gate model of another feature width, a gate
    /// power or an avoidance gain that is not a positive number, a hold with a non-finite gain
    /// or goal or a maximum that is not a positive number.
    pub fn check(&self) -> Result<()> {
        if !(self.avoid_gain.is_finite() && self.avoid_gain > 0.0) {
            return Err(Error::invalid(
                "policy",
                format!(
                    "avoidance gain must be a positive number, not {}",
                    self.avoid_gain
                ),
            ));
        }
        if let Some(g) = &self.gate {
            if g.model.dim() != self.avoid.dim() {
                return Err(Error::invalid(
                    "policy",
                    format!(
                        "the gate model has d = {}, the avoidance model {}",
                        g.model.dim(),
                        self.avoid.dim()
                    ),
                ));
            }
            if !(g.power.is_finite() && g.power > 0.0) {
                return Err(Error::invalid(
                    "policy",
                    format!("gate power must be a positive number, not {}", g.power),
                ));
            }
        }
        if let Some(h) = &self.hold {
            if !(h.gain_per_rad.is_finite() && h.goal_rad.is_finite()) {
                return Err(Error::invalid(
                    "policy",
                    format!(
                        "heading hold gain {} and goal {} must be finite",
                        h.gain_per_rad, h.goal_rad
                    ),
                ));
            }
            if let Some(m) = h.max.filter(|m| !(m.is_finite() && *m > 0.0)) {
                return Err(Error::invalid(
                    "policy",
                    format!("heading hold max must be a positive number, not {m}"),
                ));
            }
        }
        Ok(())
    }

    /// A policy of a joint fit flown with `hold`: `clamp(a(x) + clamp(g(x), 0, 1) * hold)`
    /// (avoidance gain 1).
    pub fn from_joint(fit: &JointFit, hold: HeadingHold) -> ComposedPolicy {
        ComposedPolicy {
            avoid: Arc::new(fit.avoid.clone()),
            gate: Some(Gate {
                model: Arc::new(fit.gate.clone()),
                power: 1.0,
            }),
            hold: Some(hold),
            joint: Some(Arc::new(fit.normal.clone())),
            avoid_gain: 1.0,
        }
    }

    /// The joint fit this policy was made of, if it was ([`ComposedPolicy::from_joint`]).
    pub fn joint_fit(&self) -> Option<JointFit> {
        let normal = self.joint.as_ref()?;
        let gate = self.gate.as_ref()?;
        Some(JointFit {
            avoid: (*self.avoid).clone(),
            gate: (*gate.model).clone(),
            normal: (**normal).clone(),
            report: self.avoid.report.clone(),
        })
    }

    /// Adds labelled frames to a joint policy: `labels` at the frames' `headings` (radians;
    /// `None` where unknown, which leaves the hold out of that frame, as when flying).
    pub fn update_joint(
        &mut self,
        x_new: &[f32],
        labels: &[f64],
        headings: &[Option<f64>],
        weights: Option<&[f64]>,
        par: faer::Par,
    ) -> Result<FitReport> {
        let (Some(mut fit), Some(hold)) = (self.joint_fit(), self.hold) else {
            return Err(Error::invalid(
                "update",
                "not a policy of a joint fit (no joint/ sums beside its models)",
            ));
        };
        if headings.len() != labels.len() {
            return Err(Error::invalid(
                "update",
                format!("{} headings for {} labels", headings.len(), labels.len()),
            ));
        }
        let s: Vec<f64> = headings
            .iter()
            .map(|h| h.map_or(0.0, |h| f64::from(hold.command(h))))
            .collect();
        let mut report = fit.update(x_new, &s, labels, weights, par)?;
        let provenance = self.avoid.provenance.clone();
        let avoid_gain = self.avoid_gain;
        *self = ComposedPolicy::from_joint(&fit, hold);
        self.avoid_gain = avoid_gain;
        Arc::make_mut(&mut self.avoid).provenance = provenance;
        report.n = fit.normal.frames;
        Ok(report)
    }

    /// Adds frames to the avoidance model ([`Model::update`], with `weights` per frame or none);
    /// `y_new` are its targets (the labels less the hold for a policy with one). A gated policy
    /// is refused: its gate model has no targets in plain labels.
    pub fn update(
        &mut self,
        x_new: &[f32],
        y_new: &[f64],
        weights: Option<&[f64]>,
    ) -> Result<FitReport> {
        if self.is_gated() {
            return Err(Error::invalid(
                "update",
                "this is a gated flight policy (its gate model scales the heading hold), which \
                 plain labels cannot update; rerun `sudav dagger --resume` or refit",
            ));
        }
        Arc::make_mut(&mut self.avoid).update(x_new, y_new, weights)
    }
}
