//! The model directory: `model.json` (format `sudav-model/1`) beside numpy-readable arrays.
//!
//! | file | dtype, shape | content |
//! |---|---|---|
//! | `support.npy` | f32 `(n, d)` | support rows, already standardised with the scaler |
//! | `alpha.npy` | f64 `(n,)` | dual coefficients |
//! | `scaler.npy` | f64 `(2, d)` | row 0 mean, row 1 std (only when standardised) |
//! | `chol.npy` | f64 `(n, n)`, Fortran order | lower Cholesky factor `L` of `K + lambda W^-1` (upper triangle unspecified), exact models only |
//! | `labels.npy`, `weights.npy` | f64 `(n,)` | raw labels and weights of the support rows, exact models only |
//!
//! `f(x) = sum_i alpha_i exp(-gamma ||s(x) - support_i||^2) + label_mean`, clamped to [-1, 1]
//! when `clamp`, where `s` is the scaler. The factor is stored so `train --update` extends it in
//! `O(n^2 m)` instead of refactoring in `O(n^3)`; it costs `8 n^2` bytes on disk. The directory
//! is written as one unit ([`atomic::replace_dir`]): filled beside the old one as
//! `.MODEL.tmp-PID` and swapped in by renames, so a reader sees the old or the new complete
//! model, never a mix; `.MODEL.lock` keeps a second writer out.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{ExactState, FitReport, Model, Provenance, Scaler};
use crate::features::FeatureSpec;
use crate::npy::{self, Order};
use crate::{atomic, Error, Result};

/// The format string of `model.json`.
pub const FORMAT: &str = "sudav-model/1";

/// `model.json`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelJson {
    format: String,
    kind: String,
    feature_spec: Option<FeatureSpec>,
    d: usize,
    n_support: usize,
    gamma: f64,
    lambda: f64,
    standardized: bool,
    centered: bool,
    label_mean: f64,
    clamp: bool,
    loo_rmse: Option<f64>,
    sessions: Vec<String>,
    dagger_iteration: Option<u32>,
    /// The simulator settings of the training flights (absent in older files and where unknown).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sim_settings: Option<serde_json::Value>,
    fit: FitReport,
    files: Files,
    notes: String,
}

/// Names of the arrays.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Files {
    support: String,
    alpha: String,
    scaler: Option<String>,
    chol: Option<String>,
    labels: Option<String>,
    weights: Option<String>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |e| Error::io(path, e)
}

/// The file that says a directory holds a model.
pub const MODEL_FILE: &str = "model.json";

impl Model {
    /// Writes the model directory `dir` as one unit, replacing the model (or policy) there.
    pub fn save(&self, dir: &Path) -> Result<()> {
        atomic::replace_dir(dir, &[MODEL_FILE, "policy.json", "ensemble.json"], |tmp| {
            self.write_files(tmp)
        })
    }

    /// Writes the model's files into the directory `dir` (created if needed) as they are: for a
    /// directory that is itself swapped in whole (a policy's `avoid/` and `gate/`).
    pub fn write_files(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let (n, d) = (self.n_support() as u64, self.d as u64);
        npy::write(&dir.join("support.npy"), &[n, d], &self.support, Order::C)?;
        npy::write(&dir.join("alpha.npy"), &[n], &self.alpha, Order::C)?;
        if let Some(s) = &self.scaler {
            let both: Vec<f64> = s.mean.iter().chain(&s.std).copied().collect();
            npy::write(&dir.join("scaler.npy"), &[2, d], &both, Order::C)?;
        }
        if let Some(e) = &self.exact {
            npy::write(&dir.join("chol.npy"), &[n, n], &e.chol, Order::Fortran)?;
            npy::write(&dir.join("labels.npy"), &[n], &e.labels, Order::C)?;
            npy::write(&dir.join("weights.npy"), &[n], &e.weights, Order::C)?;
        }
        let exact = self.exact.is_some();
        let some = |b: bool, s: &str| b.then(|| s.to_string());
        let json = ModelJson {
            format: FORMAT.into(),
            kind: if exact { "exact".into() } else { "nystroem".into() },
            feature_spec: self.spec.clone(),
            d: self.d,
            n_support: self.n_support(),
            gamma: self.gamma,
            lambda: self.lambda,
            standardized: self.scaler.is_some(),
            centered: self.center,
            label_mean: self.label_mean,
            clamp: self.clamp,
            loo_rmse: self.report.loo_rmse,
            sessions: self.provenance.sessions.clone(),
            dagger_iteration: self.provenance.dagger_iteration,
            sim_settings: self.provenance.sim_settings.clone(),
            fit: self.report.clone(),
            files: Files {
                support: "support.npy".into(),
                alpha: "alpha.npy".into(),
                scaler: some(self.scaler.is_some(), "scaler.npy"),
                chol: some(exact, "chol.npy"),
                labels: some(exact, "labels.npy"),
                weights: some(exact, "weights.npy"),
            },
            notes: "f(x) = sum_i alpha_i exp(-gamma ||(x - mean)/std - support_i||^2) + label_mean, clamped to [-1, 1] if clamp; \
                    support.npy is standardised already; chol.npy (Fortran order) is the lower Cholesky factor of K + lambda W^-1 \
                    (W = weights), stored so that `sudav train --update` adds frames in O(n^2 m)"
                .into(),
        };
        write_json(&dir.join("model.json"), &json)
    }

    /// Reads a model directory, checking the format version and every array's shape (all of
    /// one version of the directory, [`atomic::read_dir_whole`]).
    pub fn load(dir: &Path) -> Result<Model> {
        atomic::read_dir_whole(dir, |dir| {
            Model::load_json(dir, read_json(&dir.join(MODEL_FILE))?)
        })
    }

    /// Reads the model directory `dir` whose `model.json` the caller has parsed into `value`
    /// already (a reader of older directories takes out the fields it owns first).
    pub fn load_json(dir: &Path, value: serde_json::Value) -> Result<Model> {
        let path = dir.join("model.json");
        let format = value.get("format").and_then(|f| f.as_str()).unwrap_or("");
        if format != FORMAT {
            return Err(Error::parse(
                &path,
                0,
                format!("format {format:?}, this sudav reads {FORMAT:?}"),
            ));
        }
        let j: ModelJson =
            serde_json::from_value(value).map_err(|e| Error::parse(&path, 0, e.to_string()))?;
        if let Some(s) = &j.feature_spec {
            if s.len() != j.d {
                return Err(Error::parse(
                    &path,
                    0,
                    format!("d = {} but the feature spec makes {}", j.d, s.len()),
                ));
            }
        }
        if !(j.gamma.is_finite()
            && j.gamma > 0.0
            && j.lambda.is_finite()
            && j.lambda >= 0.0
            && j.label_mean.is_finite())
        {
            return Err(Error::parse(
                &path,
                0,
                format!(
                    "gamma {}, lambda {}, label_mean {}",
                    j.gamma, j.lambda, j.label_mean
                ),
            ));
        }
        let (n, d) = (j.n_support as u64, j.d as u64);
        let file = |name: &str| dir.join(name);
        let (support, _) = npy::read::<f32>(&file(&j.files.support), &[n, d])?;
        let (alpha, _) = npy::read::<f64>(&file(&j.files.alpha), &[n])?;
        if support.iter().any(|v| !v.is_finite()) || alpha.iter().any(|v| !v.is_finite()) {
            return Err(Error::parse(
                file(&j.files.support),
                0,
                "non-finite values in support or alpha",
            ));
        }
        let scaler = match (&j.files.scaler, j.standardized) {
            (Some(name), true) => {
                let (v, _) = npy::read::<f64>(&file(name), &[2, d])?;
                let (mean, std) = v.split_at(j.d);
                if std.iter().any(|s| !(s.is_finite() && *s > 0.0))
                    || mean.iter().any(|m| !m.is_finite())
                {
                    return Err(Error::parse(
                        file(name),
                        0,
                        "scaler std must be finite and > 0",
                    ));
                }
                Some(Scaler {
                    mean: mean.to_vec(),
                    std: std.to_vec(),
                })
            }
            (None, false) => None,
            _ => {
                return Err(Error::parse(
                    &path,
                    0,
                    "standardized and files.scaler disagree",
                ))
            }
        };
        let exact =
            match (&j.files.chol, &j.files.labels, &j.files.weights) {
                (Some(c), Some(l), Some(w)) => {
                    let (chol, order) = npy::read::<f64>(&file(c), &[n, n])?;
                    if order != Order::Fortran {
                        return Err(Error::parse(
                            file(c),
                            0,
                            "expected a Fortran-order (column-major) factor",
                        ));
                    }
                    let (labels, _) = npy::read::<f64>(&file(l), &[n])?;
                    let (weights, _) = npy::read::<f64>(&file(w), &[n])?;
                    Some(ExactState {
                        chol,
                        labels,
                        weights,
                    })
                }
                (None, None, None) => None,
                _ => return Err(Error::parse(
                    &path,
                    0,
                    "files.chol, files.labels and files.weights must be all present or all absent",
                )),
            };
        let norms = support
            .chunks_exact(j.d.max(1))
            .map(|r| r.iter().map(|&v| f64::from(v) * f64::from(v)).sum())
            .collect();
        Ok(Model {
            d: j.d,
            spec: j.feature_spec,
            gamma: j.gamma,
            lambda: j.lambda,
            scaler,
            label_mean: j.label_mean,
            center: j.centered,
            clamp: j.clamp,
            support,
            norms,
            alpha,
            exact,
            half: Default::default(),
            provenance: Provenance {
                sessions: j.sessions,
                dagger_iteration: j.dagger_iteration,
                sim_settings: j.sim_settings,
            },
            report: j.fit,
        })
    }
}

/// Reads a JSON file into a value, naming the file (and the line) when it cannot.
pub fn read_json(path: &Path) -> Result<serde_json::Value> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    serde_json::from_str(&text).map_err(|e| Error::parse(path, e.line(), e.to_string()))
}

/// Writes `value` as pretty JSON to `path` atomically and fsynced ([`atomic`]).
pub(crate) fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let name = path
        .file_name()
        .map_or_else(|| "json".into(), |s| s.to_string_lossy().into_owned());
    let text =
        serde_json::to_string_pretty(value).map_err(|e| Error::invalid(name, e.to_string()))?;
    atomic::write_opts(path, (text + "\n").as_bytes(), atomic::Options::DURABLE)
}
