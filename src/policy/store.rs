//! A [`ComposedPolicy`] on disk, and the reader of the directories older sudav versions wrote.
//!
//! A policy with a gate or a heading hold is a directory holding `policy.json` (format
//! `sudav-policy/1`) beside its model directories:
//!
//! ```text
//! DIR/policy.json   {"format": "sudav-policy/1", "avoid": "avoid",
//!                    "gate": {"model": "gate", "power": 3.0},
//!                    "hold": {"gain_per_rad": 2.0, "goal_rad": 0.0, "max": 0.6},
//!                    "joint": {"dir": "joint", "landmarks": 2000, "frames": 27002},
//!                    "avoid_gain": 1.3,
//!                    "command": "..."}
//! DIR/avoid/        the avoidance model (model.json and its arrays, see crate::model::format)
//! DIR/gate/         the gate model
//! DIR/joint/        a joint fit's sums (gram.npy, rhs.npy), kept for `train --update`
//! ```
//!
//! A policy of the avoidance model alone is that model's directory, as `sudav train` writes it.
//! [`ComposedPolicy::load`] reads both, and the model directories written before policies had
//! their own file: there the avoidance model's `model.json` carried `heading_hold_gain` (the
//! hold's gain, goal heading 0) and `gate` (the gate model's directory, relative), and the gate
//! model's `model.json` carried `gate_power` (absent: 1).

use std::path::Path;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::composed::{ComposedPolicy, Gate};
use super::HeadingHold;
use crate::model::format::{read_json, write_json};
use crate::model::{Model, NormalEquations};
use crate::npy::{self, Order};
use crate::{Error, Result};

/// The file naming a directory's policy.
pub const POLICY_FILE: &str = "policy.json";
/// The format string of `policy.json`.
pub const FORMAT: &str = "sudav-policy/1";
/// Directory of the avoidance model inside a policy directory.
pub const AVOID_DIR: &str = "avoid";
/// Directory of the gate model inside a policy directory (and inside the older gated models).
pub const GATE_DIR: &str = "gate";
/// Directory of a joint fit's sums inside a policy directory.
pub const JOINT_DIR: &str = "joint";

/// The command formula, written into `policy.json` for whoever reads it without sudav.
const COMMAND: &str =
    "clamp(avoid_gain * avoid(x) + g * hold(heading), -1, 1), where avoid is the avoidance \
    model's prediction for the frame's features x, avoid_gain is 1 where absent, \
    g = clamp(gate(x), 0, 1)^power with a gate (1 without), \
    hold(heading) = gain_per_rad * wrap(goal_rad - heading) into [-pi, pi), clamped to +-max where \
    the hold has a max, with a hold (0 without, or where the heading is unknown)";

/// `policy.json`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyJson {
    format: String,
    /// Directory of the avoidance model, relative to the policy's.
    avoid: String,
    #[serde(default)]
    gate: Option<GateJson>,
    #[serde(default)]
    hold: Option<HeadingHold>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    joint: Option<JointJson>,
    /// The avoidance model's prediction is flown times this.
    #[serde(
        default = "super::composed::unit_gain",
        skip_serializing_if = "is_unit_gain"
    )]
    avoid_gain: f64,
    /// The command formula (informative; not read).
    #[serde(default)]
    command: String,
}

/// Whether `g` is the gain written as no gain (the files of policies flown as fitted stay as
/// they were).
fn is_unit_gain(g: &f64) -> bool {
    *g == 1.0
}

/// The gate of `policy.json`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GateJson {
    /// Directory of the gate model, relative to the policy's.
    model: String,
    /// Power of the clamped prediction.
    power: f64,
}

/// The joint fit's sums of `policy.json`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointJson {
    /// Directory of `gram.npy` (the packed lower triangle of `E^T W E`) and `rhs.npy`.
    dir: String,
    /// Landmarks of the fit.
    landmarks: usize,
    /// Frames summed.
    frames: usize,
}

impl ComposedPolicy {
    /// Writes the policy to `dir` as one unit ([`crate::atomic::replace_dir`]: a reader sees
    /// the old or the new complete policy): the avoidance model's directory alone for a policy
    /// of that model alone (flown as fitted), else `policy.json` beside `avoid/` and `gate/`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        if self.gate.is_none() && self.hold.is_none() && self.avoid_gain == 1.0 {
            // The whole directory is replaced: no policy file of an earlier save stays.
            return self.avoid.save(dir);
        }
        self.check()?;
        crate::atomic::replace_dir(dir, &super::ensemble::policy_markers(), |tmp| {
            self.write_files(tmp)
        })
    }

    /// Writes `policy.json`, `avoid/` and `gate/` into `dir`.
    pub(crate) fn write_files(&self, dir: &Path) -> Result<()> {
        let policy_file = dir.join(POLICY_FILE);
        self.avoid.write_files(&dir.join(AVOID_DIR))?;
        if let Some(g) = &self.gate {
            g.model.write_files(&dir.join(GATE_DIR))?;
        }
        if let Some(n) = &self.joint {
            let jd = dir.join(JOINT_DIR);
            std::fs::create_dir_all(&jd).map_err(|e| Error::io(&jd, e))?;
            let packed = n.packed_lower();
            npy::write(
                &jd.join("gram.npy"),
                &[packed.len() as u64],
                &packed,
                Order::C,
            )?;
            npy::write(&jd.join("rhs.npy"), &[n.rhs.len() as u64], &n.rhs, Order::C)?;
        }
        let json = PolicyJson {
            format: FORMAT.into(),
            avoid: AVOID_DIR.into(),
            gate: self.gate.as_ref().map(|g| GateJson {
                model: GATE_DIR.into(),
                power: g.power,
            }),
            hold: self.hold,
            joint: self.joint.as_ref().map(|n| JointJson {
                dir: JOINT_DIR.into(),
                landmarks: n.landmarks,
                frames: n.frames,
            }),
            avoid_gain: self.avoid_gain,
            command: COMMAND.into(),
        };
        write_json(&policy_file, &json)
    }

    /// Reads the policy in `dir`: a policy directory (`policy.json`), a model directory (the
    /// model alone), or a model directory of an older sudav with its hold and gate in
    /// `model.json`. An ensemble ([`super::FlightPolicy`]) is refused: it flies, but is not
    /// one policy to update or refit.
    pub fn load(dir: &Path) -> Result<ComposedPolicy> {
        crate::atomic::read_dir_whole(dir, |d| {
            if super::ensemble::is_ensemble(d) {
                return Err(Error::invalid(
                    format!("policy {}", d.display()),
                    format!(
                        "it is an ensemble ({}): it flies, but cannot be updated or refitted; \
                         use one of its member-K directories",
                        super::ensemble::ENSEMBLE_FILE
                    ),
                ));
            }
            load_dir(d)
        })
    }
}

/// [`ComposedPolicy::load`] of one version of the directory (an ensemble's member too).
pub(crate) fn load_dir(dir: &Path) -> Result<ComposedPolicy> {
    let path = dir.join(POLICY_FILE);
    if !path.exists() {
        return load_model_dir(dir);
    }
    let j: PolicyJson = read_format_json(&path, FORMAT)?;
    let avoid = Arc::new(Model::load(&dir.join(&j.avoid))?);
    let gate = match j.gate {
        None => None,
        Some(g) => Some(Gate {
            model: Arc::new(Model::load(&dir.join(&g.model))?),
            power: g.power,
        }),
    };
    let joint = match &j.joint {
        None => None,
        Some(jj) => {
            let jd = dir.join(&jj.dir);
            let gram = npy::read_vector_f64(&jd.join("gram.npy"))?;
            let rhs = npy::read_vector_f64(&jd.join("rhs.npy"))?;
            let n = NormalEquations::from_packed(jj.landmarks, &gram, rhs, jj.frames)
                .map_err(|e| Error::parse(jd.join("gram.npy"), 0, e.to_string()))?;
            if avoid.n_support() != jj.landmarks {
                return Err(Error::parse(
                    &path,
                    0,
                    format!(
                        "joint sums of {} landmarks, but the avoidance model has {}",
                        jj.landmarks,
                        avoid.n_support()
                    ),
                ));
            }
            Some(Arc::new(n))
        }
    };
    let policy = ComposedPolicy {
        avoid,
        gate,
        hold: j.hold,
        joint,
        avoid_gain: j.avoid_gain,
    };
    policy
        .check()
        .map_err(|e| Error::parse(&path, 0, e.to_string()))?;
    Ok(policy)
}

/// The JSON file `path` of the format `format` (its `format` field), read into `T`; a file of
/// another format is refused by name before its fields are read.
pub(crate) fn read_format_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    format: &str,
) -> Result<T> {
    let value = read_json(path)?;
    let found = value.get("format").and_then(|f| f.as_str()).unwrap_or("");
    if found != format {
        return Err(Error::parse(
            path,
            0,
            format!("format {found:?}, this sudav reads {format:?}"),
        ));
    }
    serde_json::from_value(value).map_err(|e| Error::parse(path, 0, e.to_string()))
}

/// The fields an older `model.json` held about flying, taken out of it.
struct Legacy {
    heading_hold_gain: Option<f64>,
    gate_power: Option<f64>,
    gate: Option<String>,
}

/// Reads the model in `dir`, taking the older flight fields out of its `model.json` first.
fn load_legacy_model(dir: &Path) -> Result<(Model, Legacy)> {
    let path = dir.join("model.json");
    let mut value = read_json(&path)?;
    let mut take = |key: &str| value.as_object_mut().and_then(|o| o.remove(key));
    let number = |key: &str, v: Option<serde_json::Value>| match v {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(v) => v
            .as_f64()
            .map(Some)
            .ok_or_else(|| Error::parse(&path, 0, format!("{key} must be a number, not {v}"))),
    };
    let heading_hold_gain = number("heading_hold_gain", take("heading_hold_gain"))?;
    let gate_power = number("gate_power", take("gate_power"))?;
    let gate = match take("gate") {
        None | Some(serde_json::Value::Null) => None,
        Some(serde_json::Value::String(s)) => Some(s),
        Some(v) => {
            return Err(Error::parse(
                &path,
                0,
                format!("gate must name the gate model's directory, not {v}"),
            ))
        }
    };
    if let Some(k) = gate_power {
        if !(k.is_finite() && k > 0.0) {
            return Err(Error::parse(
                &path,
                0,
                format!("gate_power must be a positive number, not {k}"),
            ));
        }
    }
    let model = Model::load_json(dir, value)?;
    Ok((
        model,
        Legacy {
            heading_hold_gain,
            gate_power,
            gate,
        },
    ))
}

/// A model directory as a policy: the model alone, or with the hold and the gate its older
/// `model.json` names.
fn load_model_dir(dir: &Path) -> Result<ComposedPolicy> {
    let (avoid, legacy) = load_legacy_model(dir)?;
    let gate = match &legacy.gate {
        None => None,
        Some(name) => {
            // The gate model's own gate, if any, was never flown.
            let (model, gate_legacy) = load_legacy_model(&dir.join(name))?;
            Some(Gate {
                model: Arc::new(model),
                power: gate_legacy.gate_power.unwrap_or(1.0),
            })
        }
    };
    let policy = ComposedPolicy {
        avoid: Arc::new(avoid),
        gate,
        hold: legacy.heading_hold_gain.map(HeadingHold::towards_zero),
        joint: None,
        avoid_gain: 1.0,
    };
    policy
        .check()
        .map_err(|e| Error::parse(dir.join("model.json"), 0, e.to_string()))?;
    Ok(policy)
}
