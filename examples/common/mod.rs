//! What the offline refit studies (`history_r2`, `additive_r2`, `depth_r2`) share: a run's
//! options, its last iteration, the R^2 columns of their rows and a joint fit's command.
// Each study uses part of this module.
#![allow(dead_code)]
use std::path::Path;

use sudav::app::dagger::DaggerOptions;
use sudav::model::JointFit;

/// The error type of the studies.
pub type BoxError = Box<dyn std::error::Error + Send + Sync>;

/// The options a DAgger run in `run` was made with.
pub fn run_options(run: &Path) -> Result<DaggerOptions, BoxError> {
    let path = run.join("options.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        format!(
            "{}: {e} (is {} a dagger run?)",
            path.display(),
            run.display()
        )
    })?;
    Ok(serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?)
}

/// The last iteration directory of `run`, at most `upto + 1` (fits on `0..=upto` are measured
/// on the iteration after).
pub fn last_iteration(run: &Path, upto: usize) -> usize {
    (0..)
        .take_while(|k| run.join(format!("iter-{k}")).exists())
        .last()
        .unwrap_or(0)
        .min(upto.saturating_add(1))
}

/// R^2 of `pred` as a prediction of `truth`.
pub fn r2(pred: &[f64], truth: &[f64]) -> f64 {
    let n = truth.len().max(1) as f64;
    let mean = truth.iter().sum::<f64>() / n;
    let sse: f64 = pred.iter().zip(truth).map(|(p, t)| (p - t).powi(2)).sum();
    let sst: f64 = truth.iter().map(|t| (t - mean).powi(2)).sum();
    1.0 - sse / sst.max(1e-12)
}

/// A fit's R^2 columns: on its own frames against the truth, on the next iteration's frames
/// against the truth and against the labels.
pub fn r2_columns(
    inside: &[f64],
    truth_in: &[f64],
    next: &[f64],
    truth_next: &[f64],
    label_next: &[f64],
) -> String {
    format!(
        "{:.3}\t{:.3}\t{:.3}",
        r2(inside, truth_in),
        r2(next, truth_next),
        r2(next, label_next)
    )
}

/// The command a joint fit flies at rows `x` with heading holds `s`: `clamp(a + clamp(g, 0, 1) s)`.
pub fn joint_command(fit: &JointFit, x: &[f32], s: &[f64]) -> Result<Vec<f64>, BoxError> {
    let a = fit.avoid.predict_batch_f64(x)?;
    let g = fit.gate.predict_batch_f64(x)?;
    Ok(a.iter()
        .zip(&g)
        .zip(s)
        .map(|((a, g), s)| (a + g.clamp(0.0, 1.0) * s).clamp(-1.0, 1.0))
        .collect())
}
