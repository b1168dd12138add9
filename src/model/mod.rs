//! RBF kernel ridge regression from frame features to yaw, all dense linear algebra in faer.
//!
//! `f(x) = sum_i alpha_i k(x_i, x) + label_mean`, `k(x, x') = exp(-gamma ||x - x'||^2)`, clamped
//! to `[-1, 1]`. With per-frame weights `w_i` the fit is the weighted ridge
//! `min_f sum_i w_i (y_i - f(x_i))^2 + lambda ||f||^2`, whose solution is
//! `alpha = (K + lambda W^-1)^-1 y` (all weights 1: the usual `(K + lambda I)^-1 y`).
//!
//! - [`KernelRidge::fit`]: exact fit (Cholesky of `K + lambda W^-1`, kept for updates), or a
//!   Nystroem fit with `landmarks`; gamma by the median heuristic and lambda by exact
//!   leave-one-out unless given.
//! - [`Model::predict_one`] (no allocation, for the flight loop), [`Model::predict_batch`].
//! - [`Model::update`]: adds frames by extending the Cholesky factor in `O(n^2 m)`.
//! - [`Model::save`] / [`Model::load`]: the `MODEL/` directory of `docs/architecture.md`.

pub mod bench;
pub mod fit;
pub mod format;
pub mod half_rows;
pub mod joint;
pub mod kernel;
pub mod loo;
pub mod nystroem;
pub mod predict;
pub mod scaler;
pub mod simd_state;
pub mod update;

use std::time::Instant;

use faer::Par;
use serde::{Deserialize, Serialize};

use crate::features::FeatureSpec;
use crate::{Error, Result};
pub use joint::{JointFit, NormalEquations};
pub use loo::LooPoint;
pub use predict::PredictWorkspace;
pub use scaler::Scaler;

/// How to fit. `Default` is the tuned-for-you setting: standardise, centre, median-heuristic
/// gamma, lambda by exact LOO, clamp predictions.
#[derive(Clone, Debug)]
pub struct FitOptions {
    /// The feature spec the rows were made with (recorded in the model; `None` for raw matrices).
    pub spec: Option<FeatureSpec>,
    /// Fixed kernel width; `None`: median heuristic on the (standardised) features.
    pub gamma: Option<f64>,
    /// Fixed ridge; `None`: exact leave-one-out over [`FitOptions::lambda_grid`].
    pub lambda: Option<f64>,
    /// Standardise features with the training mean and standard deviation.
    pub standardize: bool,
    /// Use this scaler instead of learning one (refits that must match an earlier model).
    pub scaler: Option<Scaler>,
    /// Subtract the (weighted) label mean before fitting, add it back when predicting.
    pub center: bool,
    /// Clamp predictions to `[-1, 1]`.
    pub clamp: bool,
    /// Nystroem approximation with this many landmark frames (`O(n M^2)`, never `n x n`).
    pub landmarks: Option<usize>,
    /// Multiples of the median-heuristic gamma tried by the LOO selection (when gamma is `None`).
    pub gamma_multiples: Vec<f64>,
    /// Lambdas tried by the LOO selection.
    pub lambda_grid: Vec<f64>,
    /// Threads for faer and rayon: 0 all cores, 1 sequential.
    pub threads: usize,
    /// Seed of the pair sample (median heuristic) and the landmark choice.
    pub seed: u64,
    /// Memory budget in bytes (`None`: `MemAvailable` from `/proc/meminfo`).
    pub memory_available: Option<u64>,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            spec: None,
            gamma: None,
            lambda: None,
            standardize: true,
            scaler: None,
            center: true,
            clamp: true,
            landmarks: None,
            gamma_multiples: vec![1.0],
            lambda_grid: loo::default_lambda_grid(),
            threads: 0,
            seed: 0x5ada_0001,
            memory_available: None,
        }
    }
}

impl FitOptions {
    /// Exactly scikit-learn's `KernelRidge(kernel="rbf", gamma, alpha=lambda)`: no scaling, no
    /// centring, no clamping.
    pub fn exact(gamma: f64, lambda: f64) -> Self {
        FitOptions {
            gamma: Some(gamma),
            lambda: Some(lambda),
            standardize: false,
            center: false,
            clamp: false,
            ..FitOptions::default()
        }
    }

    /// The faer parallelism these options ask for.
    pub fn par(&self) -> Par {
        par_for(self.threads)
    }
}

/// faer parallelism for a thread count (0: all cores, 1: sequential).
pub fn par_for(threads: usize) -> Par {
    match threads {
        1 => Par::Seq,
        t => Par::rayon(t),
    }
}

/// What a fit did: sizes, chosen values, errors and time.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct FitReport {
    /// Training frames.
    pub n: usize,
    /// Features per frame.
    pub d: usize,
    /// Kernel width used.
    pub gamma: f64,
    /// Ridge used (may exceed the requested one if the system was singular).
    pub lambda: f64,
    /// Where gamma came from: `given`, `median` or `loo` (median times a multiple).
    pub gamma_source: String,
    /// Where lambda came from: `given` or `loo`.
    pub lambda_source: String,
    /// The lambda asked for (given or LOO-chosen) before any raise for singularity.
    pub lambda_requested: f64,
    /// Weighted leave-one-out RMSE at the chosen values (LOO selection only).
    pub loo_rmse: Option<f64>,
    /// Every (gamma, lambda, LOO RMSE) evaluated.
    pub loo_table: Vec<LooPoint>,
    /// Weighted RMSE on the training frames (unclamped; exact fits only).
    pub train_rmse: Option<f64>,
    /// Landmarks of a Nystroem fit.
    pub landmarks: Option<usize>,
    /// Wall time of the fit, seconds.
    pub seconds: f64,
}

/// Where a model came from (written to `model.json`).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Provenance {
    /// Session directories the training frames came from.
    pub sessions: Vec<String>,
    /// DAgger iteration that produced the model, if any.
    pub dagger_iteration: Option<u32>,
    /// The simulator settings the training flights were flown in, as JSON (opaque here: the
    /// model knows nothing of flying), when the trainer knew them.
    #[serde(default)]
    pub sim_settings: Option<serde_json::Value>,
}

/// State kept by exact models so frames can be added later.
#[derive(Clone, Debug)]
pub(crate) struct ExactState {
    /// Column-major `n x n` lower Cholesky factor of `K + lambda W^-1`.
    pub chol: Vec<f64>,
    /// Raw training labels.
    pub labels: Vec<f64>,
    /// Training weights.
    pub weights: Vec<f64>,
}

/// A fitted kernel ridge model.
#[derive(Clone, Debug)]
pub struct Model {
    pub(crate) d: usize,
    pub(crate) spec: Option<FeatureSpec>,
    pub(crate) gamma: f64,
    pub(crate) lambda: f64,
    pub(crate) scaler: Option<Scaler>,
    pub(crate) label_mean: f64,
    pub(crate) center: bool,
    pub(crate) clamp: bool,
    /// Support rows, standardised, row-major `n x d`.
    pub(crate) support: Vec<f32>,
    /// `||support_i||^2`.
    pub(crate) norms: Vec<f64>,
    pub(crate) alpha: Vec<f64>,
    pub(crate) exact: Option<ExactState>,
    /// The support in half precision for [`Model::predict_one`], made on first use.
    pub(crate) half: std::sync::OnceLock<half_rows::HalfRows>,
    /// Sessions and DAgger iteration.
    pub provenance: Provenance,
    /// The report of the fit (or last update).
    pub report: FitReport,
}

/// The fitting entry point.
pub struct KernelRidge;

impl KernelRidge {
    /// Fits `n = y.len()` frames: `x` is row-major `n x d` features, `weights` (default all 1)
    /// per frame. Returns the model and what the fit did.
    pub fn fit(
        x: &[f32],
        d: usize,
        y: &[f64],
        weights: Option<&[f64]>,
        opts: &FitOptions,
    ) -> Result<(Model, FitReport)> {
        let t0 = Instant::now();
        let w = validate(x, d, y, weights, opts.spec.as_ref(), 2)?;
        let n = y.len();
        if let Some(m) = opts.landmarks {
            if m < n {
                return nystroem::fit(x, d, y, &w, opts, m, t0);
            }
        }
        let selecting =
            opts.lambda.is_none() || (opts.gamma.is_none() && opts.gamma_multiples.len() > 1);
        let n2 = (n as u64) * (n as u64) * 8;
        let need = n2 * if selecting { 3 } else { 1 } + (n as u64) * (d as u64) * 12;
        fit::check_memory(need, opts.memory_available, n, "the exact fit")?;
        let par = opts.par();
        let scaler = scaler_for(x, d, opts);
        let support = match &scaler {
            Some(s) => s.transform_rows(x),
            None => x.to_vec(),
        };
        let rows = kernel::Rows::from_f32(&support, d);
        let label_mean = if opts.center {
            weighted_mean(y, &w)
        } else {
            0.0
        };
        let yc: Vec<f64> = y.iter().map(|v| v - label_mean).collect();
        let (gammas, gamma_source) = gamma_candidates(&support, d, opts)?;
        let mut report = FitReport {
            n,
            d,
            ..FitReport::default()
        };
        let (gamma, lambda_req) = loo::choose(
            &rows,
            &gammas,
            &gamma_source,
            opts,
            &w,
            &yc,
            "",
            &mut report,
        )?;
        let (factor, alpha) = fit::factor_and_solve(&rows, gamma, lambda_req, &w, &yc, par, None)?;
        let norms = rows.norms().to_vec();
        drop(rows);
        report.gamma = gamma;
        report.lambda = factor.lambda;
        report.lambda_requested = lambda_req;
        let model = Model {
            d,
            spec: opts.spec.clone(),
            gamma,
            lambda: factor.lambda,
            scaler,
            label_mean,
            center: opts.center,
            clamp: opts.clamp,
            support,
            norms,
            alpha,
            exact: Some(ExactState {
                chol: factor.l,
                labels: y.to_vec(),
                weights: w,
            }),
            half: Default::default(),
            provenance: Provenance::default(),
            report: FitReport::default(),
        };
        report.train_rmse = Some(model.train_rmse());
        report.seconds = t0.elapsed().as_secs_f64();
        let mut model = model;
        model.report = report.clone();
        Ok((model, report))
    }

    /// Fits one model per target in `ys` on the same frames `x` (as [`KernelRidge::fit`] would
    /// one by one, with the same landmarks, scaler, gamma and lambda). A Nystroem fit with a
    /// given lambda shares the kernel blocks and the factorisation, so each further target costs
    /// one more right-hand side; otherwise the targets are fitted in turn.
    pub fn fit_targets(
        x: &[f32],
        d: usize,
        ys: &[&[f64]],
        weights: Option<&[f64]>,
        opts: &FitOptions,
    ) -> Result<Vec<(Model, FitReport)>> {
        let t0 = Instant::now();
        let Some(first) = ys.first() else {
            return Err(Error::invalid("labels", "no target to fit"));
        };
        let shared = match opts.landmarks {
            Some(m) if m < first.len() && opts.lambda.is_some() => m,
            _ => {
                return ys
                    .iter()
                    .map(|y| KernelRidge::fit(x, d, y, weights, opts))
                    .collect()
            }
        };
        // The frames are checked once; the other targets need only finite labels (their
        // lengths are checked by the fit).
        let w = validate(x, d, first, weights, opts.spec.as_ref(), 2)?;
        for (t, y) in ys.iter().enumerate().skip(1) {
            if let Some(p) = y.iter().position(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    "labels",
                    format!("target {t}: label of frame {p} is {}", y[p]),
                ));
            }
        }
        nystroem::fit_targets(x, d, ys, &w, opts, shared, t0)
    }
}

/// The scaler a fit uses: the given one, a learnt one, or none.
fn scaler_for(x: &[f32], d: usize, opts: &FitOptions) -> Option<Scaler> {
    if let Some(s) = &opts.scaler {
        return Some(s.clone());
    }
    opts.standardize.then(|| Scaler::fit(x, d))
}

/// Gammas the fit tries, and where they came from.
fn gamma_candidates(support: &[f32], d: usize, opts: &FitOptions) -> Result<(Vec<f64>, String)> {
    if let Some(g) = opts.gamma {
        return Ok((vec![g], "given".into()));
    }
    let g = kernel::median_gamma(support, d, opts.seed).ok_or_else(|| {
        Error::invalid(
            "features",
            "all training frames have identical features; nothing to learn",
        )
    })?;
    let mults = if opts.gamma_multiples.is_empty() {
        vec![1.0]
    } else {
        opts.gamma_multiples.clone()
    };
    Ok((mults.iter().map(|m| m * g).collect(), "median".into()))
}

/// Weighted mean of `y`.
pub(crate) fn weighted_mean(y: &[f64], w: &[f64]) -> f64 {
    let ws: f64 = w.iter().sum();
    y.iter().zip(w).map(|(a, b)| a * b).sum::<f64>() / ws
}

/// Checks shapes and values; returns the weights (all 1 by default).
pub(crate) fn validate(
    x: &[f32],
    d: usize,
    y: &[f64],
    weights: Option<&[f64]>,
    spec: Option<&FeatureSpec>,
    min_n: usize,
) -> Result<Vec<f64>> {
    let n = y.len();
    if d == 0 {
        return Err(Error::invalid("features", "0 features per frame"));
    }
    if let Some(s) = spec {
        if s.len() != d {
            return Err(Error::invalid(
                "features",
                format!(
                    "{d} features per frame, but the feature spec makes {}",
                    s.len()
                ),
            ));
        }
    }
    if x.len() != n * d {
        return Err(Error::invalid(
            "features",
            format!("{} values for {n} labels of {d} features", x.len()),
        ));
    }
    if n < min_n {
        return Err(Error::invalid(
            "training set",
            format!("{n} labelled frame(s); need at least {min_n}"),
        ));
    }
    if let Some(p) = x.iter().position(|v| !v.is_finite()) {
        return Err(Error::invalid(
            "features",
            format!("frame {} feature {} is {}", p / d, p % d, x[p]),
        ));
    }
    if let Some(p) = y.iter().position(|v| !v.is_finite()) {
        return Err(Error::invalid(
            "labels",
            format!("label of frame {p} is {}", y[p]),
        ));
    }
    match weights {
        None => Ok(vec![1.0; n]),
        Some(w) => {
            if w.len() != n {
                return Err(Error::invalid(
                    "weights",
                    format!("{} weights for {n} frames", w.len()),
                ));
            }
            if let Some(p) = w.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(Error::invalid(
                    "weights",
                    format!("weight of frame {p} is {} (must be finite and > 0)", w[p]),
                ));
            }
            Ok(w.to_vec())
        }
    }
}

impl Model {
    /// Features per frame.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// Support rows (training frames, or landmarks of a Nystroem model).
    pub fn n_support(&self) -> usize {
        self.alpha.len()
    }

    /// Kernel width.
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// Ridge.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// Label mean added to every prediction.
    pub fn label_mean(&self) -> f64 {
        self.label_mean
    }

    /// Dual coefficients.
    pub fn alpha(&self) -> &[f64] {
        &self.alpha
    }

    /// The scaler, if features are standardised.
    pub fn scaler(&self) -> Option<&Scaler> {
        self.scaler.as_ref()
    }

    /// The feature spec the model was trained on.
    pub fn spec(&self) -> Option<&FeatureSpec> {
        self.spec.as_ref()
    }

    /// Whether this model keeps its Cholesky factor (exact fit) and can be updated.
    pub fn is_exact(&self) -> bool {
        self.exact.is_some()
    }

    /// Refuses features made with a spec other than the model's.
    pub fn check_spec(&self, spec: &FeatureSpec) -> Result<()> {
        match &self.spec {
            Some(s) if s == spec => Ok(()),
            Some(s) => Err(Error::invalid(
                "features",
                format!("made with feature spec {spec:?}, but the model was trained on {s:?}"),
            )),
            None if spec.len() == self.d => Ok(()),
            None => Err(Error::invalid(
                "features",
                format!("{} features per frame, model has {}", spec.len(), self.d),
            )),
        }
    }

    /// Weighted training RMSE of an exact model: since `(K + lambda W^-1) alpha = y - mean`,
    /// the residual `y_i - f(x_i)` is `lambda alpha_i / w_i`, no kernel needed.
    fn train_rmse(&self) -> f64 {
        let Some(e) = &self.exact else {
            return f64::NAN;
        };
        let (mut se, mut ws) = (0.0, 0.0);
        for (a, w) in self.alpha.iter().zip(&e.weights) {
            let r = self.lambda * a / w;
            se += w * r * r;
            ws += w;
        }
        (se / ws).sqrt()
    }
}
