//! Comparing trained models (`sudav compare --sim`): each flies the same simulator forests
//! through [`fly_forests`], side by side, and each is checked against the simulator settings it
//! was trained in (a model flown in other settings is measured outside what it learnt).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde_json::Value;

use crate::app::fly_forests;
use crate::flight::Policy;
use crate::policy::{FlightPolicy, ModelPolicy};
use crate::session::{SessionMeta, Source};
use crate::sim::{FlightMetrics, Forest, SimSettings};
use crate::{Error, Result};

/// What to compare.
pub struct Options<'a> {
    /// The model (or policy) directories, in the order of the report.
    pub models: Vec<PathBuf>,
    /// The simulator settings every model flies in.
    pub settings: &'a SimSettings,
    /// The forests' seeds, the same for every model.
    pub seeds: Vec<u64>,
    /// Threads of the flights' pool (`None`: the caller's rayon pool).
    pub threads: Option<usize>,
}

/// What the comparison tells the caller while it runs.
pub enum Event<'a> {
    /// Model `index` (from 0) starts flying its forests.
    Model {
        /// Its place in [`Options::models`].
        index: usize,
        /// Its directory.
        dir: &'a Path,
    },
    /// A forest was flown by the current model.
    Flown(&'a FlightMetrics),
}

/// One simulator setting that differs between training and this flight.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SettingDiff {
    /// Dotted field of [`SimSettings`] (`forest.trunks`).
    pub field: String,
    /// Its value in the training flights (JSON text).
    pub trained: String,
    /// Its value in this flight (JSON text).
    pub flown: String,
}

/// How a model's training settings relate to the flight's.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Training {
    /// Trained in these very settings.
    Matches,
    /// Trained in other settings: the fields that differ (from the training settings nearest
    /// to the flight's).
    Differs(Vec<SettingDiff>),
    /// The model does not tell (why not).
    Unknown(String),
}

/// One model's flights.
pub struct Entry {
    /// Its directory.
    pub dir: PathBuf,
    /// Its flights and their totals, exactly as `fly --sim --model` flies them.
    pub report: fly_forests::Report,
    /// Its training settings against the flight's.
    pub training: Training,
}

/// Every model's flights, in the order of [`Options::models`].
pub struct Report {
    /// One entry per model.
    pub entries: Vec<Entry>,
}

/// Loads every model first (a bad directory is named before anything flies), then flies each
/// through the forests of `opts`.
pub fn run(opts: &Options<'_>, on_event: &(dyn Fn(Event<'_>) + Sync)) -> Result<Report> {
    if opts.models.is_empty() {
        return Err(Error::invalid("models", "none given"));
    }
    let loaded = opts
        .models
        .iter()
        .map(|dir| {
            let policy = load(dir)?;
            let training = training_of(&policy, opts.settings);
            Ok((dir, policy, training))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut entries = Vec::with_capacity(loaded.len());
    for (index, (dir, policy, training)) in loaded.into_iter().enumerate() {
        on_event(Event::Model { index, dir });
        let flights = fly_forests::Options {
            settings: opts.settings,
            seeds: opts.seeds.clone(),
            render_frames: true,
            sessions: None,
            threads: opts.threads,
            keep_paths: false,
            stop: None,
        };
        let make = |_: &Arc<Forest>| -> Result<Box<dyn Policy>> {
            Ok(Box::new(ModelPolicy::new(policy.clone())?))
        };
        let report = fly_forests::run(&flights, Some(&make), &|e| match e {
            fly_forests::Event::Flown(m) => on_event(Event::Flown(m)),
        })?;
        entries.push(Entry {
            dir: dir.clone(),
            report,
            training,
        });
    }
    Ok(Report { entries })
}

/// The policy in `dir`, or an error naming `dir`.
fn load(dir: &Path) -> Result<FlightPolicy> {
    if !dir.is_dir() {
        return Err(Error::invalid(
            format!("model {}", dir.display()),
            "no such directory",
        ));
    }
    FlightPolicy::load(dir)
        .map_err(|e| Error::invalid(format!("model {}", dir.display()), e.to_string()))
}

/// The training settings of `policy` against `flown`: those recorded in its `model.json`, else
/// those of the simulator sessions it lists (`sudav train` from simulator flights).
pub fn training_of(policy: &FlightPolicy, flown: &SimSettings) -> Training {
    let candidates = match training_settings(policy) {
        Ok(c) => c,
        Err(why) => return Training::Unknown(why),
    };
    let flown = match normalised(&serde_json::to_value(flown).unwrap_or(Value::Null)) {
        Ok(v) => v,
        Err(why) => return Training::Unknown(why),
    };
    let diffs: Vec<Vec<SettingDiff>> = candidates.iter().map(|t| diff(t, &flown)).collect();
    match diffs.into_iter().min_by_key(|d| d.len()) {
        Some(d) if d.is_empty() => Training::Matches,
        Some(d) => Training::Differs(d),
        None => Training::Unknown("no training settings".into()),
    }
}

/// Every distinct simulator settings the policy's training flights were flown in, normalised.
fn training_settings(policy: &FlightPolicy) -> std::result::Result<Vec<Value>, String> {
    // An ensemble's members are one run's iterations, flown in the same settings.
    let provenance = &policy.members()[0].avoid.provenance;
    if let Some(v) = &provenance.sim_settings {
        return Ok(vec![normalised(v)?]);
    }
    let mut found: Vec<Value> = Vec::new();
    for session in &provenance.sessions {
        let path = Path::new(session).join("session.json");
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        let Ok(meta) = serde_json::from_str::<SessionMeta>(&text) else {
            continue;
        };
        if meta.source != Source::Sim || meta.vehicle.is_null() {
            continue;
        }
        let v = normalised(&meta.vehicle)?;
        if !found.contains(&v) {
            found.push(v);
        }
    }
    if found.is_empty() {
        return Err(if provenance.sessions.is_empty() {
            "its model.json records neither simulator settings nor training sessions".into()
        } else {
            "none of the training sessions in its model.json is a readable simulator session".into()
        });
    }
    Ok(found)
}

/// `value` read as [`SimSettings`] (missing fields take their defaults) and written back, so
/// that settings written by older versions compare field by field; without the expert's
/// settings, which label the training frames but play no part in a model's flight.
fn normalised(value: &Value) -> std::result::Result<Value, String> {
    let settings: SimSettings = serde_json::from_value(value.clone())
        .map_err(|e| format!("its training settings are not simulator settings: {e}"))?;
    let mut v = serde_json::to_value(&settings).map_err(|e| e.to_string())?;
    if let Value::Object(map) = &mut v {
        map.remove("expert");
    }
    Ok(v)
}

/// The leaves of `trained` and `flown` that differ, by dotted field name, in field order.
pub fn diff(trained: &Value, flown: &Value) -> Vec<SettingDiff> {
    let mut out = Vec::new();
    diff_at("", trained, flown, &mut out);
    out
}

fn diff_at(prefix: &str, a: &Value, b: &Value, out: &mut Vec<SettingDiff>) {
    match (a, b) {
        (Value::Object(ma), Value::Object(mb)) => {
            let mut keys: Vec<&String> = ma.keys().chain(mb.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let field = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                let (va, vb) = (
                    ma.get(k).unwrap_or(&Value::Null),
                    mb.get(k).unwrap_or(&Value::Null),
                );
                diff_at(&field, va, vb, out);
            }
        }
        _ if a == b => {}
        _ => out.push(SettingDiff {
            field: prefix.to_string(),
            trained: a.to_string(),
            flown: b.to_string(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn diff_names_each_differing_leaf_by_its_dotted_field() {
        let a = json!({"forest": {"trunks": 300, "length_m": 200.0}, "variation": false});
        let b = json!({"forest": {"trunks": 500, "length_m": 200.0}, "variation": true});
        let d = diff(&a, &b);
        assert_eq!(
            d,
            vec![
                SettingDiff {
                    field: "forest.trunks".into(),
                    trained: "300".into(),
                    flown: "500".into()
                },
                SettingDiff {
                    field: "variation".into(),
                    trained: "false".into(),
                    flown: "true".into()
                },
            ]
        );
        assert!(diff(&a, &a).is_empty());
    }

    #[test]
    fn a_field_on_one_side_only_differs_from_null() {
        let d = diff(&json!({"a": {"b": 1}}), &json!({"a": {}}));
        assert_eq!(d.len(), 1);
        assert_eq!((d[0].field.as_str(), d[0].flown.as_str()), ("a.b", "null"));
    }

    #[test]
    fn settings_written_without_some_fields_match_the_defaults() {
        let defaults = normalised(&serde_json::to_value(SimSettings::default()).unwrap()).unwrap();
        assert_eq!(normalised(&json!({})).unwrap(), defaults);
        assert!(defaults.get("forest").is_some() && defaults.get("expert").is_none());
        let mut few = SimSettings::default();
        few.forest.trunks += 1;
        let v = normalised(&json!({"forest": {"trunks": few.forest.trunks}})).unwrap();
        let d = diff(&v, &defaults);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].field, "forest.trunks");
    }
}
