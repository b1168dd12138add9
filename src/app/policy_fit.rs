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

/// Fits the policy of `design` to `labels` of the frames `x` (row-major, `d` per frame) at
/// `headings` (radians, `None` where unknown: such a frame is refused by a design with a hold,
/// which would otherwise learn the hold's part from the image).
pub fn fit(
    design: Design,
    x: &[f32],
    d: usize,
    labels: &[f64],
    headings: &[Option<f64>],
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
            let (model, report) = KernelRidge::fit(x, d, labels, None, opts)?;
            Ok((model.into(), report))
        }
        Design::HoldResidual(hold) => {
            hold_values(hold)?;
            let y: Vec<f64> = labels
                .iter()
                .zip(headings)
                .map(|(&l, h)| training_target(l, h.unwrap_or(0.0), Some(hold)))
                .collect();
            let (model, report) = KernelRidge::fit(x, d, &y, None, opts)?;
            let mut policy: ComposedPolicy = model.into();
            policy.hold = Some(hold);
            Ok((policy, report))
        }
        Design::Joint(hold) => {
            let s = hold_values(hold)?;
            let fit = JointFit::fit(x, d, &s, labels, None, opts)?;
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
