//! The one place a flight policy is fitted to labels, so that `sudav train` and `sudav dagger`
//! build the same policy from the same labelled frames.
//!
//! - [`Design::Plain`]: one model of the label from the image alone.
//! - [`Design::HoldResidual`]: one model of the label less a heading hold, flown with the hold
//!   added back ([`training_target`]).
//! - [`Design::Joint`]: the label as `a(x) + g(x) * hold(heading)`, both functions of the view
//!   fitted together ([`JointFit`]), flown as a gated policy (gate power 1). This learns what a
//!   person's labels hold: the command, whose turn back towards the goal depends on a heading
//!   the image does not show.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::app::training_set::training_target;
use crate::model::{FitOptions, FitReport, JointFit, KernelRidge};
use crate::policy::{ComposedPolicy, HeadingHold};
use crate::{Error, Result};

/// How a policy is made of labels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Design {
    /// The label from the image alone.
    Plain,
    /// The label less the hold, flown with the hold.
    HoldResidual(HeadingHold),
    /// The label as `a(x) + g(x) * hold(heading)`.
    Joint(HeadingHold),
}

impl Design {
    /// The heading hold the policy flies with, if any.
    pub fn hold(&self) -> Option<HeadingHold> {
        match *self {
            Design::Plain => None,
            Design::HoldResidual(h) | Design::Joint(h) => Some(h),
        }
    }
}

/// The frames' weights when a turn weight `w` is asked for: `1 + w |label|`, scaled to mean 1
/// so that the ridge keeps its meaning; `None` (every frame alike) for `w = 0`.
///
/// A model that turns too little near a trunk collides, while one that turns too much in the
/// open only wanders and is brought back by the heading hold, so the large turns' frames count
/// more.
///
/// ```
/// let w = sudav::app::policy_fit::turn_weights(&[0.0, 1.0, -1.0, 0.0], 2.0).unwrap();
/// assert_eq!(w, vec![0.5, 1.5, 1.5, 0.5]);
/// assert!(sudav::app::policy_fit::turn_weights(&[0.3], 0.0).is_none());
/// ```
pub fn turn_weights(labels: &[f64], w: f64) -> Option<Vec<f64>> {
    if w == 0.0 || labels.is_empty() {
        return None;
    }
    let raw = |l: &f64| 1.0 + w * l.abs();
    let mean = labels.iter().map(raw).sum::<f64>() / labels.len() as f64;
    Some(labels.iter().map(|l| raw(l) / mean).collect())
}

/// Fits the policy of `design` to `labels` of the frames `x` (row-major, `d` per frame) at
/// `headings` (radians, `None` where unknown: such a frame is refused by a design with a hold,
/// which would otherwise learn the hold's part from the image), each frame weighted by
/// `weights` (all alike when `None`; see [`turn_weights`]).
pub fn fit(
    design: Design,
    x: &[f32],
    d: usize,
    labels: &[f64],
    headings: &[Option<f64>],
    weights: Option<&[f64]>,
    opts: &FitOptions,
) -> Result<(ComposedPolicy, FitReport)> {
    if headings.len() != labels.len() {
        return Err(Error::invalid(
            "training frames",
            format!("{} headings for {} labels", headings.len(), labels.len()),
        ));
    }
    let hold_values = |hold: HeadingHold| -> Result<Vec<f64>> {
        headings
            .iter()
            .enumerate()
            .map(|(i, h)| match h {
                Some(h) => Ok(f64::from(hold.command(*h))),
                None => Err(Error::invalid(
                    "training frames",
                    format!(
                        "frame {i} has no heading, which a policy with a heading hold needs \
                         (simulator sessions record it in flown.csv)"
                    ),
                )),
            })
            .collect()
    };
    match design {
        Design::Plain => {
            let (model, report) = KernelRidge::fit(x, d, labels, weights, opts)?;
            Ok((model.into(), report))
        }
        Design::HoldResidual(hold) => {
            hold_values(hold)?;
            let y: Vec<f64> = labels
                .iter()
                .zip(headings)
                .map(|(&l, h)| training_target(l, h.unwrap_or(0.0), Some(hold)))
                .collect();
            let (model, report) = KernelRidge::fit(x, d, &y, weights, opts)?;
            let mut policy: ComposedPolicy = model.into();
            policy.hold = Some(hold);
            Ok((policy, report))
        }
        Design::Joint(hold) => {
            let s = hold_values(hold)?;
            let fit = JointFit::fit(x, d, &s, labels, weights, opts)?;
            Ok((ComposedPolicy::from_joint(&fit, hold), fit.report))
        }
    }
}

/// Records the simulator settings the training flights were flown in, in every model of
/// `policy` (what `sudav compare` checks a flight's settings against).
pub fn set_sim_settings(
    policy: &mut ComposedPolicy,
    settings: &crate::sim::SimSettings,
) -> Result<()> {
    let value =
        serde_json::to_value(settings).map_err(|e| Error::invalid("settings", e.to_string()))?;
    record_sim_settings(policy, Some(value));
    Ok(())
}

/// Records the simulator settings (as `session.json` holds them; `None`: unknown, or the
/// training frames came from more than one) in every model of `policy`.
pub fn record_sim_settings(policy: &mut ComposedPolicy, settings: Option<serde_json::Value>) {
    Arc::make_mut(&mut policy.avoid).provenance.sim_settings = settings.clone();
    if let Some(g) = &mut policy.gate {
        Arc::make_mut(&mut g.model).provenance.sim_settings = settings;
    }
}

/// Records the DAgger iteration and the sessions in every model of `policy`.
pub fn set_provenance(policy: &mut ComposedPolicy, iteration: Option<u32>, sessions: &[String]) {
    let avoid = Arc::make_mut(&mut policy.avoid);
    avoid.provenance.dagger_iteration = iteration;
    avoid.provenance.sessions = sessions.to_vec();
    if let Some(g) = &mut policy.gate {
        let gate = Arc::make_mut(&mut g.model);
        gate.provenance.dagger_iteration = iteration;
        gate.provenance.sessions = sessions.to_vec();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames at two views: at x = 0 half the labels are 0 and half 1, at x = 10 (far off in
    /// kernel distance) all are 0.
    fn two_views() -> (Vec<f32>, Vec<f64>, Vec<Option<f64>>) {
        let mut x = Vec::new();
        let mut y = Vec::new();
        for i in 0..20 {
            x.push(0.0);
            y.push(f64::from(i % 2));
            x.push(10.0);
            y.push(0.0);
        }
        let h = vec![None; y.len()];
        (x, y, h)
    }

    fn exact() -> FitOptions {
        FitOptions {
            gamma: Some(1.0),
            lambda: Some(1e-6),
            standardize: false,
            clamp: false,
            landmarks: None,
            threads: 1,
            ..FitOptions::default()
        }
    }

    #[test]
    fn a_turn_weight_moves_the_fit_to_the_weighted_mean_of_the_labels() {
        let (x, y, h) = two_views();
        let predict = |weights: Option<Vec<f64>>| {
            let (policy, _) =
                fit(Design::Plain, &x, 1, &y, &h, weights.as_deref(), &exact()).expect("fit");
            policy.avoid.predict_batch_f64(&[0.0]).expect("predict")[0]
        };
        // Every frame alike: the mean of 0 and 1.
        assert!((predict(None) - 0.5).abs() < 1e-3);
        // Weight 2: a label of 1 weighs 3 against 1 for a label of 0, so 3 / 4.
        assert!((predict(turn_weights(&y, 2.0)) - 0.75).abs() < 1e-3);
    }

    #[test]
    fn turn_weights_have_mean_one_and_grow_with_the_turn() {
        let labels = [0.0, -0.5, 0.25, 1.0, -1.0];
        let w = turn_weights(&labels, 3.0).expect("weights");
        let mean = w.iter().sum::<f64>() / w.len() as f64;
        assert!((mean - 1.0).abs() < 1e-12);
        for (i, j) in [(0, 2), (2, 1), (1, 3)] {
            assert!(w[i] < w[j], "{labels:?} -> {w:?}");
        }
        assert_eq!(w[3], w[4]);
    }
}
