//! A flight policy as flown: one [`ComposedPolicy`], or the mean command of several (an
//! ensemble, such as a DAgger run's tied iterations), and its directory on disk.
//!
//! An ensemble is a directory holding `ensemble.json` (format `sudav-ensemble/1`) beside one
//! policy directory per member:
//!
//! ```text
//! DIR/ensemble.json  {"format": "sudav-ensemble/1", "members": ["member-0", "member-1"],
//!                     "command": "..."}
//! DIR/member-0/      a policy directory (policy.json, avoid/, gate/), see super::store
//! DIR/member-1/
//! ```
//!
//! The members are saved without a joint fit's sums: an ensemble flies, it is not updated.
//! A policy of one member is saved as that member's own directory.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::composed::ComposedPolicy;
use crate::features::FeatureSpec;
use crate::model::format::{write_json, MODEL_FILE};
use crate::model::Model;
use crate::{Error, Result};

/// The file naming an ensemble's directory.
pub const ENSEMBLE_FILE: &str = "ensemble.json";
/// The format string of `ensemble.json`.
pub const FORMAT: &str = "sudav-ensemble/1";

/// The command formula, written into `ensemble.json` for whoever reads it without sudav.
const COMMAND: &str = "the mean of the members' commands, each member's command as its own \
    policy.json gives it, with the frame's one set of features and the one heading";

/// `ensemble.json`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct EnsembleJson {
    format: String,
    /// The members' policy directories, relative to the ensemble's.
    members: Vec<String>,
    /// The command formula (informative; not read).
    #[serde(default)]
    command: String,
}

/// A flight policy: the mean command of its members (one member: that member's command).
#[derive(Clone, Debug)]
pub struct FlightPolicy {
    members: Vec<ComposedPolicy>,
}

impl From<ComposedPolicy> for FlightPolicy {
    fn from(policy: ComposedPolicy) -> Self {
        FlightPolicy {
            members: vec![policy],
        }
    }
}

impl From<std::sync::Arc<Model>> for FlightPolicy {
    fn from(model: std::sync::Arc<Model>) -> Self {
        ComposedPolicy::from(model).into()
    }
}

impl From<Model> for FlightPolicy {
    fn from(model: Model) -> Self {
        ComposedPolicy::from(model).into()
    }
}

impl FlightPolicy {
    /// The mean of `members`; fails for none, or for members whose models were trained on
    /// different feature specs or widths (one frame's features must serve them all).
    pub fn mean(members: Vec<ComposedPolicy>) -> Result<FlightPolicy> {
        let Some(first) = members.first() else {
            return Err(Error::invalid("ensemble", "it has no members"));
        };
        for (k, m) in members.iter().enumerate() {
            m.check()
                .map_err(|e| Error::invalid(format!("ensemble member {k}"), e.to_string()))?;
            if m.avoid.dim() != first.avoid.dim() || m.spec() != first.spec() {
                return Err(Error::invalid(
                    format!("ensemble member {k}"),
                    format!(
                        "its model takes {} features of another spec than member 0's {}",
                        m.avoid.dim(),
                        first.avoid.dim()
                    ),
                ));
            }
        }
        Ok(FlightPolicy { members })
    }

    /// The members, at least one.
    pub fn members(&self) -> &[ComposedPolicy] {
        &self.members
    }

    /// The members, taken.
    pub fn into_members(self) -> Vec<ComposedPolicy> {
        self.members
    }

    /// The one member of a policy that is not an ensemble.
    pub fn single(&self) -> Option<&ComposedPolicy> {
        match self.members.as_slice() {
            [one] => Some(one),
            _ => None,
        }
    }

    /// The feature spec every member was trained on.
    pub fn spec(&self) -> Option<&FeatureSpec> {
        self.members.first().and_then(|m| m.spec())
    }

    /// Writes the policy to `dir` as one unit: a single member as its own policy directory
    /// ([`ComposedPolicy::save`]), several as `ensemble.json` beside `member-K/` directories.
    pub fn save(&self, dir: &Path) -> Result<()> {
        if let Some(one) = self.single() {
            return one.save(dir);
        }
        crate::atomic::replace_dir(dir, &policy_markers(), |tmp| {
            let mut names = Vec::with_capacity(self.members.len());
            for (k, m) in self.members.iter().enumerate() {
                let name = format!("member-{k}");
                let mut m = m.clone();
                m.joint = None;
                m.write_files(&tmp.join(&name))?;
                names.push(name);
            }
            write_json(
                &tmp.join(ENSEMBLE_FILE),
                &EnsembleJson {
                    format: FORMAT.into(),
                    members: names,
                    command: COMMAND.into(),
                },
            )
        })
    }

    /// Reads the policy in `dir`: an ensemble (`ensemble.json`), or any directory
    /// [`ComposedPolicy::load`] reads.
    pub fn load(dir: &Path) -> Result<FlightPolicy> {
        crate::atomic::read_dir_whole(dir, |d| {
            if !d.join(ENSEMBLE_FILE).exists() {
                return super::store::load_dir(d).map(FlightPolicy::from);
            }
            load_ensemble(d)
        })
    }
}

/// Whether `dir` holds an ensemble.
pub fn is_ensemble(dir: &Path) -> bool {
    dir.join(ENSEMBLE_FILE).exists()
}

/// The files whose presence lets a policy save replace a directory: it holds a model, a
/// policy or an ensemble.
pub(crate) fn policy_markers() -> [&'static str; 3] {
    [MODEL_FILE, super::store::POLICY_FILE, ENSEMBLE_FILE]
}

/// [`FlightPolicy::load`] of an ensemble directory.
fn load_ensemble(dir: &Path) -> Result<FlightPolicy> {
    let path = dir.join(ENSEMBLE_FILE);
    let j: EnsembleJson = super::store::read_format_json(&path, FORMAT)?;
    let mut members = Vec::with_capacity(j.members.len());
    for name in &j.members {
        let sub = dir.join(name);
        if name.is_empty() || Path::new(name).is_absolute() || name.contains("..") {
            return Err(Error::parse(
                &path,
                0,
                format!("member {name:?} must name a directory inside the ensemble's"),
            ));
        }
        if !sub.is_dir() {
            return Err(Error::parse(
                &path,
                0,
                format!("member {name}: no such directory in {}", dir.display()),
            ));
        }
        if is_ensemble(&sub) {
            return Err(Error::parse(
                &path,
                0,
                format!("member {name} is itself an ensemble"),
            ));
        }
        members.push(super::store::load_dir(&sub)?);
    }
    FlightPolicy::mean(members).map_err(|e| Error::parse(&path, 0, e.to_string()))
}
