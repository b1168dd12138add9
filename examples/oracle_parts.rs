//! Which learned part limits a gated policy: flies a model through forests with one of its two
//! learned parts (the avoidance, the gate) replaced by the visible expert's exact value at the
//! pose, and counts the forests flown through.
//!
//! `cargo run --release --example oracle_parts -- MODEL_DIR MODE FIRST_SEED COUNT`, with MODE
//! `model` (both parts learned: the policy's own command), `gate` (the expert's gate, the
//! learned avoidance), `avoid` (the expert's avoidance, the learned gate) or `power:P` (both
//! learned, the gained avoidance `a` flown as `sign(a) |a|^P`, which lifts weak turns when P is
//! below 1). `SETTINGS=FILE` flies other simulator settings. Prints one line per forest, then
//! the count.
use std::path::PathBuf;
use std::sync::Arc;

use rayon::prelude::*;
use sudav::flight::{Ending, NoRecorder, Observation, Policy};
use sudav::policy::{ComposedPolicy, ModelPolicy};
use sudav::sim::expert::VisibleParts;
use sudav::sim::{self, Forest, OracleExpert};

mod settings_env;

type BoxError = Box<dyn std::error::Error + Send + Sync>;

#[derive(Clone, Copy, PartialEq)]
enum Mode {
    Model,
    Gate,
    Avoid,
    Power(f32),
}

/// The policy with one part swapped for the expert's.
struct Swapped {
    inner: ModelPolicy,
    expert: OracleExpert,
    policy: ComposedPolicy,
    gate_ws: sudav::model::PredictWorkspace,
    mode: Mode,
}

impl Swapped {
    /// The visible expert's parts at `pose`.
    fn expert_parts(&mut self, pose: &sudav::flight::SimPose) -> sudav::Result<VisibleParts> {
        self.expert.visible_parts(pose).ok_or_else(|| {
            sudav::Error::invalid("SETTINGS", "the expert is not the visible-only expert")
        })
    }

    /// The policy's learned gate for the frame just predicted (`None`: the policy has none).
    fn learned_gate(&mut self) -> sudav::Result<Option<f32>> {
        let Some(g) = self.policy.gate.as_ref() else {
            return Ok(None);
        };
        let p = g
            .model
            .try_predict_one(self.inner.last_features(), &mut self.gate_ws)?;
        Ok(Some(g.value(p)))
    }
}

impl Policy for Swapped {
    fn yaw(&mut self, obs: &Observation) -> sudav::Result<f32> {
        let pose = obs.pose.ok_or_else(|| {
            sudav::Error::invalid(format!("frame {}", obs.index), "a frame without its pose")
        })?;
        let heading = obs.heading_rad.or(Some(pose.heading_rad));
        if self.mode == Mode::Model {
            return self.inner.command_of(&obs.frame, heading);
        }
        let learned = self.inner.yaw_of(&obs.frame)?;
        let hold = self
            .inner
            .hold()
            .map_or(0.0, |h| h.command(pose.heading_rad));
        let gain = self.policy.avoid_gain as f32;
        let (avoid, gate) = match self.mode {
            Mode::Gate => (gain * learned, self.expert_parts(&pose)?.gate as f32),
            Mode::Power(p) => {
                let a = gain * learned;
                (
                    a.signum() * a.abs().powf(p),
                    self.learned_gate()?.unwrap_or(1.0),
                )
            }
            _ => {
                let gate = self.learned_gate()?.ok_or_else(|| {
                    sudav::Error::invalid("MODEL_DIR", "the policy has no gate model")
                })?;
                (self.expert_parts(&pose)?.avoid as f32, gate)
            }
        };
        Ok((avoid + gate * hold).clamp(-1.0, 1.0))
    }
}

fn main() -> Result<(), BoxError> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dir, mode, first, count] = args.as_slice() else {
        return Err(
            "usage: oracle_parts MODEL_DIR model|gate|avoid|power:P FIRST_SEED COUNT".into(),
        );
    };
    let mode = match mode.as_str() {
        "model" => Mode::Model,
        "gate" => Mode::Gate,
        "avoid" => Mode::Avoid,
        m => match m.strip_prefix("power:").map(str::parse::<f32>) {
            Some(Ok(p)) if p > 0.0 => Mode::Power(p),
            _ => return Err(format!("MODE is model, gate, avoid or power:P, not {m:?}").into()),
        },
    };
    let first: u64 = first
        .parse()
        .map_err(|e| format!("FIRST_SEED {first:?}: {e}"))?;
    let count: u64 = count.parse().map_err(|e| format!("COUNT {count:?}: {e}"))?;
    let policy =
        ComposedPolicy::load(&PathBuf::from(dir)).map_err(|e| format!("MODEL_DIR: {e}"))?;
    let settings = settings_env::settings_from_env()?;
    let rows: Vec<(u64, Option<Ending>, f64)> = (first..first + count)
        .into_par_iter()
        .map(|seed| -> Result<_, BoxError> {
            let forest = Arc::new(Forest::generate(seed, &settings)?);
            let gate_ws = policy
                .gate
                .as_ref()
                .map_or(&policy.avoid, |g| &g.model)
                .workspace();
            let mut pilot = Swapped {
                inner: ModelPolicy::new(policy.clone())?,
                expert: OracleExpert::new(forest.clone(), &settings)?,
                policy: policy.clone(),
                gate_ws,
                mode,
            };
            let flight = sim::fly(forest, &settings, &mut pilot, &mut NoRecorder, true)?;
            let x = flight.path.last().map_or(0.0, |p| p.0);
            Ok((seed, flight.metrics.ending, x))
        })
        .collect::<Result<_, _>>()?;
    let mut ok = 0;
    for (seed, ending, x) in &rows {
        println!("seed {seed} {ending:?} x={x:.6}");
        ok += usize::from(*ending == Some(Ending::ReachedEnd));
    }
    println!("{ok} of {}", rows.len());
    Ok(())
}
