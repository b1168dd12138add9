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
    /// Fraction of the validation forests flown to the end without a collision (`null`: the run
    /// has none).
    #[serde(default)]
    pub validation_success_rate: Option<f64>,
    /// Mean distance flown along x over the validation forests, metres.
    #[serde(default)]
    pub validation_mean_distance_m: Option<f64>,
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
    /// Validation forests flown per iteration (seeds `seed + 2_000_000 ..`; 0: none).
    #[serde(default)]
    pub validation_forests: usize,
    /// One entry per finished iteration.
    pub iterations: Vec<IterationReport>,
    /// The iteration whose model the run delivers as `DIR/model`, and why.
    #[serde(default)]
    pub chosen: Option<Chosen>,
    /// Wall time of the whole run so far, seconds.
    pub total_seconds: f64,
}

/// The iteration a run delivers, and why.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Chosen {
    /// The iteration.
    pub iteration: usize,
    /// Why: its validation figures, or that the run has no validation forests.
    pub reason: String,
}

/// The delivered iteration of `rows`: the highest validation success rate, ties broken by the
/// longer mean validation distance, then by the later iteration (more frames aggregated); the
/// last iteration when the rows have no validation figures. `None` for no rows.
///
/// Mean distances within `tie_m` of each other are a tie: every flight that reaches the end of
/// a forest stops within one step past it, so between two models that fly every validation
/// forest the distance differs only by that overshoot and must not decide.
pub fn choose(rows: &[IterationReport], tie_m: f64) -> Option<Chosen> {
    let last = rows.last()?;
    let mut best: Option<(f64, f64, usize)> = None;
    for r in rows {
        let (Some(rate), Some(distance_m)) =
            (r.validation_success_rate, r.validation_mean_distance_m)
        else {
            continue;
        };
        let better = match best {
            None => true,
            Some((b_rate, b_distance_m, _)) => {
                rate > b_rate || (rate == b_rate && distance_m >= b_distance_m - tie_m)
            }
        };
        if better {
            best = Some((rate, distance_m, r.iteration));
        }
    }
    Some(match best {
        Some((rate, distance_m, iteration)) => Chosen {
            iteration,
            reason: format!(
                "best on the validation forests: {:.0} % flown, mean {distance_m:.1} m \
                 (ties go to the longer distance, then the later iteration; distances within \
                 {tie_m:.2} m, one step, are a tie)",
                100.0 * rate
            ),
        },
        None => Chosen {
            iteration: last.iteration,
            reason: "the last iteration (the run has no validation forests)".into(),
        },
    })
}

/// The header of the per-iteration table.
pub fn table_header() -> String {
    format!(
        "{:>4} {:>7} {:>7} {:>7} {:>9} {:>8} {:>10} {:>9} {:>6} {:>7}",
        "iter",
        "frames",
        "trained",
        "LOO",
        "success",
        "dist m",
        "m/collis.",
        "train ok",
        "valid.",
        "time s"
    )
}

/// One row of the per-iteration table.
pub fn table_row(r: &IterationReport) -> String {
    format!(
        "{:>4} {:>7} {:>7} {:>7} {:>8.0}% {:>8.1} {:>10.1} {:>8.0}% {:>6} {:>7.1}",
        r.iteration,
        r.frames,
        r.train_frames,
        r.loo_error.map_or("-".to_string(), |e| format!("{e:.3}")),
        100.0 * r.success_rate,
        r.mean_distance_m,
        r.mean_distance_between_collisions_m,
        100.0 * r.train_success_rate,
        r.validation_success_rate
            .map_or("-".to_string(), |v| format!("{:.0}%", 100.0 * v)),
        r.seconds
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(iteration: usize, validation: Option<(f64, f64)>) -> IterationReport {
        IterationReport {
            iteration,
            frames: 0,
            train_frames: 0,
            loo_error: None,
            gamma: 1.0,
            lambda: 0.01,
            success_rate: 0.5,
            mean_distance_m: 100.0,
            mean_distance_between_collisions_m: 100.0,
            collisions: 1,
            train_success_rate: 1.0,
            validation_success_rate: validation.map(|v| v.0),
            validation_mean_distance_m: validation.map(|v| v.1),
            seconds: 1.0,
        }
    }

    #[test]
    fn the_best_validation_rate_wins_then_the_distance_then_the_later_iteration() {
        let rows = [
            row(0, Some((0.25, 120.0))),
            row(1, Some((0.95, 190.0))),
            row(2, Some((0.95, 192.8))),
            row(3, Some((0.90, 199.0))),
            row(4, Some((0.95, 192.8))),
            row(5, Some((0.85, 180.0))),
        ];
        assert_eq!(choose(&rows, 0.1).unwrap().iteration, 4);
        assert_eq!(choose(&rows[..4], 0.1).unwrap().iteration, 2);
        assert_eq!(choose(&rows[..2], 0.1).unwrap().iteration, 1);
        assert!(choose(&rows, 0.1).unwrap().reason.contains("95 %"));
    }

    #[test]
    fn distances_within_one_step_are_a_tie_that_the_later_iteration_wins() {
        // Figures of a person-labelled run: iterations 1 and 5 fly all 20 validation forests,
        // 198.045 m and 198.042 m on average (the last step's overshoot).
        let rows = [
            row(0, Some((0.0, 76.4))),
            row(1, Some((1.0, 198.045))),
            row(2, Some((0.75, 164.2))),
            row(3, Some((0.95, 189.9))),
            row(4, Some((0.95, 191.6))),
            row(5, Some((1.0, 198.042))),
        ];
        assert_eq!(choose(&rows, 0.1).unwrap().iteration, 5);
        assert_eq!(choose(&rows, 0.0).unwrap().iteration, 1);
        // A shorter mean distance by more than the step still loses.
        let rows = [row(1, Some((0.95, 195.0))), row(2, Some((0.95, 194.0)))];
        assert_eq!(choose(&rows, 0.1).unwrap().iteration, 1);
    }

    #[test]
    fn without_validation_figures_the_last_iteration_is_delivered() {
        let rows = [row(0, None), row(1, None), row(2, None)];
        let c = choose(&rows, 0.1).unwrap();
        assert_eq!(c.iteration, 2);
        assert!(c.reason.contains("no validation"), "{}", c.reason);
        assert_eq!(choose(&[], 0.1), None);
    }
}
