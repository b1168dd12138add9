//! The DAgger report: one row per iteration, written as `report.json` and printed as a table.

use serde::{Deserialize, Serialize};

/// What one DAgger iteration did and how well its model flew the held-out forests.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct IterationReport {
    /// Iteration number; 0 is behaviour cloning on the expert's own flights.
    pub iteration: usize,
    /// Labelled frames aggregated so far (all iterations up to this one).
    pub frames: usize,
    /// Frames the model was trained on (after subsampling).
    pub train_frames: usize,
    /// Leave-one-out RMSE of the fitted model, in yaw units (`null` where the ridge was given,
    /// so no leave-one-out ran).
    #[serde(default)]
    pub loo_error: Option<f64>,
    /// Kernel width of the fitted model.
    pub gamma: f64,
    /// Ridge of the fitted model.
    pub lambda: f64,
    /// Fraction of held-out forests flown to the end without a collision.
    pub success_rate: f64,
    /// Mean distance flown along x over the held-out forests, metres.
    pub mean_distance_m: f64,
    /// Total distance flown over the held-out forests divided by the collisions (or the total
    /// distance when there were none), metres.
    pub mean_distance_between_collisions_m: f64,
    /// Held-out flights that ended in a collision.
    pub collisions: usize,
    /// Success rate of the training-forest flights of this iteration (the expert's at iteration 0).
    pub train_success_rate: f64,
    /// Wall time of the iteration, seconds.
    pub seconds: f64,
}

/// The whole run: settings and one row per iteration.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DaggerReport {
    /// Format tag, `sudav-dagger-report/1`.
    pub format: String,
    /// The first seed; training forests use `seed ..`, held-out forests `seed + 1_000_000 ..`.
    pub seed: u64,
    /// Training forests flown per iteration.
    pub train_forests: usize,
    /// Held-out forests flown per evaluation.
    pub eval_forests: usize,
    /// Whether textures, light and trunk radii vary per forest.
    pub variation: bool,
    /// One entry per finished iteration.
    pub iterations: Vec<IterationReport>,
    /// Wall time of the whole run so far, seconds.
    pub total_seconds: f64,
}

/// The header of the per-iteration table.
pub fn table_header() -> String {
    format!(
        "{:>4} {:>7} {:>7} {:>7} {:>9} {:>8} {:>10} {:>9} {:>7}",
        "iter", "frames", "trained", "LOO", "success", "dist m", "m/collis.", "train ok", "time s"
    )
}

/// One row of the per-iteration table.
pub fn table_row(r: &IterationReport) -> String {
    format!(
        "{:>4} {:>7} {:>7} {:>7} {:>8.0}% {:>8.1} {:>10.1} {:>8.0}% {:>7.1}",
        r.iteration,
        r.frames,
        r.train_frames,
        r.loo_error.map_or("-".to_string(), |e| format!("{e:.3}")),
        100.0 * r.success_rate,
        r.mean_distance_m,
        r.mean_distance_between_collisions_m,
        100.0 * r.train_success_rate,
        r.seconds
    )
}
