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
    /// More validation forests flown by this iteration's model when its validation rate tied
    /// others' (`null`: not flown; see [`choose`]).
    #[serde(default)]
    pub playoff: Option<Playoff>,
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
    /// The iteration (under [`Choice::Mean`], the latest of [`Chosen::members`]).
    pub iteration: usize,
    /// Why: its validation figures, or that the run has no validation forests.
    pub reason: String,
    /// Under [`Choice::Mean`]: the iterations whose models' mean command is delivered, earliest
    /// first (empty: the model of [`Chosen::iteration`] alone).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub members: Vec<usize>,
    /// An ensemble's own flights through the held-out forests (its members' are in their
    /// rows), flown once the iterations are done; `null`: not flown, or a single model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_out: Option<HeldOut>,
}

/// A delivered ensemble's flights through the held-out forests.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct HeldOut {
    /// Forests flown.
    pub forests: usize,
    /// Fraction of them flown to the end without a collision.
    pub success_rate: f64,
    /// Mean distance flown along x over them, metres.
    pub mean_distance_m: f64,
    /// Flights that ended in a collision.
    pub collisions: usize,
}

impl Chosen {
    /// The iterations whose models make the delivered policy, earliest first.
    pub fn iterations(&self) -> Vec<usize> {
        if self.members.is_empty() {
            vec![self.iteration]
        } else {
            self.members.clone()
        }
    }
}

/// An iteration's flights through the playoff forests: validation seeds after the first
/// `validation_forests`, flown only by the models whose validation rates tie.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct Playoff {
    /// Forests flown.
    pub forests: usize,
    /// Fraction of them flown to the end without a collision.
    pub success_rate: f64,
    /// Mean distance flown along x over them, metres.
    pub mean_distance_m: f64,
}

/// How a run chooses the model it delivers among its iterations' models.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Choice {
    /// The latest iteration within one standard error of the best validation success rate.
    #[default]
    WithinError,
    /// The best validation success rate, ties to the longer mean distance (within one step),
    /// then to the later iteration: the rule of runs saved before the option.
    Best,
    /// The mean command of the models of every iteration within one standard error of the best
    /// validation success rate (an ensemble, [`crate::policy::FlightPolicy`]).
    Mean,
}

/// The iteration of `rows` a run delivers under `choice`: `validation_forests` is how many
/// forests each rate was measured on, `step_m` the distance of one simulation step (mean
/// distances closer than it are a tie under [`Choice::Best`]). `None` for no rows.
pub fn choose(
    rows: &[IterationReport],
    choice: Choice,
    validation_forests: usize,
    step_m: f64,
) -> Option<Chosen> {
    match choice {
        Choice::WithinError => choose_within_error(rows, validation_forests),
        Choice::Best => choose_best(rows, step_m),
        Choice::Mean => choose_mean(rows, validation_forests),
    }
}

/// The choice of a run without validation figures: its `last` row, as `members`.
fn no_validation(last: &IterationReport, members: Vec<usize>) -> Chosen {
    Chosen {
        iteration: last.iteration,
        reason: "the last iteration (the run has no validation forests)".into(),
        members,
        held_out: None,
    }
}

/// [`Choice::Mean`]: the iterations [`tied`] on the validation forests, whose models' mean
/// command is delivered; the last iteration alone when the rows have no validation figures.
/// `None` for no rows.
///
/// The tied models differ by less than the validation forests resolve, and they fail
/// different forests (BENCHMARKS.md, "The mean of the tied iterations"), so their mean command
/// steers past much of what defeats one of them alone.
fn choose_mean(rows: &[IterationReport], validation_forests: usize) -> Option<Chosen> {
    let last = rows.last()?;
    let Some(Tie {
        rows: tied_rows,
        best_rate,
        se,
    }) = tie(rows, validation_forests)
    else {
        return Some(no_validation(last, vec![last.iteration]));
    };
    let members: Vec<usize> = tied_rows.iter().map(|r| r.iteration).collect();
    let names: Vec<String> = members.iter().map(usize::to_string).collect();
    Some(Chosen {
        iteration: *members.last()?,
        reason: format!(
            "the mean command of the {} iterations within one standard error of the best on the \
             {validation_forests} validation forests ({}): the best {:.0} %, the error {:.1} \
             points",
            members.len(),
            names.join(", "),
            100.0 * best_rate,
            100.0 * se
        ),
        members,
        held_out: None,
    })
}

/// The iterations whose validation success rate is within one standard error of the best
/// rate ([`standard_error`] of the best over `validation_forests`), earliest first: the models
/// [`Choice::WithinError`] cannot tell apart on the validation forests alone.
pub fn tied(rows: &[IterationReport], validation_forests: usize) -> Vec<usize> {
    tie(rows, validation_forests)
        .map_or_else(Vec::new, |t| t.rows.iter().map(|r| r.iteration).collect())
}

/// The tied rows of [`tied`] with the best rate and its standard error.
struct Tie<'a> {
    rows: Vec<&'a IterationReport>,
    best_rate: f64,
    se: f64,
}

/// [`Tie`] of `rows`; `None` when no row has a validation rate.
fn tie(rows: &[IterationReport], validation_forests: usize) -> Option<Tie<'_>> {
    let best_rate = rows
        .iter()
        .filter_map(|r| r.validation_success_rate)
        .reduce(f64::max)?;
    let se = standard_error(best_rate, validation_forests);
    // The rates are counts over the same flights: the margin absorbs their rounding.
    let rows = rows
        .iter()
        .filter(|r| {
            r.validation_success_rate
                .is_some_and(|rate| rate >= best_rate - se - 1e-9)
        })
        .collect();
    Some(Tie {
        rows,
        best_rate,
        se,
    })
}

/// [`Choice::WithinError`]: among the iterations [`tied`] on the validation forests, the one
/// with the most successes over the validation and playoff forests together when every tied
/// iteration has flown the playoff, else the latest tied iteration; the last iteration when
/// the rows have no validation figures. Equal counts go to the later iteration. `None` for
/// no rows.
///
/// `validation_forests` validation flights resolve a rate only to about one standard error
/// (one forest of 20 is 5 points, and the later models of a run differ by less), so rates
/// within it are a tie, and the tie goes to the later iteration: it has aggregated the frames
/// of every earlier model's flights (the one-standard-error rule of Breiman et al., favouring
/// more data where it usually favours the simpler model). The error is the binomial one of the
/// best rate with the Agresti-Coull adjustment (two successes and two failures added), so that
/// a perfect score still has one: with 20 forests it is 5.6 points at 20 of 20 and 6.8 at 19,
/// so one forest below the best is a tie and two are not.
fn choose_within_error(rows: &[IterationReport], validation_forests: usize) -> Option<Chosen> {
    let last = rows.last()?;
    let Some(Tie {
        rows: tied_rows,
        best_rate,
        se,
    }) = tie(rows, validation_forests)
    else {
        return Some(no_validation(last, Vec::new()));
    };
    let rate = |r: &IterationReport| r.validation_success_rate.unwrap_or(0.0);
    let playoffs: Option<Vec<Playoff>> = tied_rows.iter().map(|r| r.playoff).collect();
    if let (Some(playoffs), true) = (playoffs, tied_rows.len() > 1) {
        // Successes are counted, not rates averaged: the rows may have flown unequal playoffs.
        let successes = |r: &IterationReport, p: &Playoff| {
            (rate(r) * validation_forests as f64 + p.success_rate * p.forests as f64).round()
        };
        let mut best: Option<(f64, usize, usize)> = None;
        for (r, p) in tied_rows.iter().zip(&playoffs) {
            let n = validation_forests + p.forests;
            let wins = successes(r, p);
            // Compared as fractions, cross-multiplied: exact for counts.
            let at_least =
                |(b_wins, b_n, _): (f64, usize, usize)| wins * b_n as f64 >= b_wins * n as f64;
            if best.is_none_or(at_least) {
                best = Some((wins, n, r.iteration));
            }
        }
        let (wins, n, iteration) = best?;
        let others: Vec<String> = tied_rows
            .iter()
            .zip(&playoffs)
            .filter(|(r, _)| r.iteration != iteration)
            .map(|(r, p)| {
                format!(
                    "{}: {:.0} of {}",
                    r.iteration,
                    successes(r, p),
                    validation_forests + p.forests
                )
            })
            .collect();
        return Some(Chosen {
            iteration,
            reason: format!(
                "the most successes over the validation and playoff forests among the {} \
                 iterations within one standard error ({:.1} points) of the best on the \
                 {validation_forests} validation forests: {wins:.0} of {n} (iteration {})",
                tied_rows.len(),
                100.0 * se,
                others.join(", ")
            ),
            members: Vec::new(),
            held_out: None,
        });
    }
    let chosen = tied_rows.last()?;
    Some(Chosen {
        iteration: chosen.iteration,
        reason: format!(
            "the latest iteration within one standard error of the best on the {validation_forests} \
             validation forests: {:.0} % flown, the best {:.0} %, the error {:.1} points",
            100.0 * rate(chosen),
            100.0 * best_rate,
            100.0 * se
        ),
        members: Vec::new(),
            held_out: None,
    })
}

/// The standard error of a success rate measured on `n` flights, Agresti-Coull adjusted:
/// `sqrt(p (1 - p) / (n + 4))` with `p = (successes + 2) / (n + 4)`.
pub fn standard_error(rate: f64, n: usize) -> f64 {
    let n = n as f64;
    let p = (rate * n + 2.0) / (n + 4.0);
    (p * (1.0 - p) / (n + 4.0)).sqrt()
}

/// [`Choice::Best`]: the highest validation success rate, ties broken by the
/// longer mean validation distance, then by the later iteration (more frames aggregated); the
/// last iteration when the rows have no validation figures. `None` for no rows.
///
/// Mean distances within `tie_m` of each other are a tie: every flight that reaches the end of
/// a forest stops within one step past it, so between two models that fly every validation
/// forest the distance differs only by that overshoot and must not decide.
fn choose_best(rows: &[IterationReport], tie_m: f64) -> Option<Chosen> {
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
            members: Vec::new(),
            held_out: None,
        },
        None => no_validation(last, Vec::new()),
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
            playoff: None,
            seconds: 1.0,
        }
    }

    fn within(rows: &[IterationReport], validation_forests: usize) -> Option<Chosen> {
        choose(rows, Choice::WithinError, validation_forests, 0.1)
    }

    fn best(rows: &[IterationReport], step_m: f64) -> Option<Chosen> {
        choose(rows, Choice::Best, 20, step_m)
    }

    fn rows(validation_percent: &[f64]) -> Vec<IterationReport> {
        validation_percent
            .iter()
            .enumerate()
            .map(|(i, &v)| row(i, Some((v / 100.0, 190.0))))
            .collect()
    }

    #[test]
    fn the_mean_choice_delivers_every_tied_iteration() {
        let mean = |r: &[IterationReport]| choose(r, Choice::Mean, 20, 0.1).unwrap();
        // Seed 2 of the joint oracle runs: 100 % three times, 90 % two forests below (not tied).
        let c = mean(&rows(&[40.0, 80.0, 90.0, 100.0, 100.0, 100.0]));
        assert_eq!((c.members.clone(), c.iteration), (vec![3, 4, 5], 5));
        assert_eq!(c.iterations(), vec![3, 4, 5]);
        assert!(c.reason.contains("(3, 4, 5)"), "{}", c.reason);
        // Seed 4 of the fresh seeds: 95 % from iteration 1 on, and 70 % for behaviour cloning.
        let c = mean(&rows(&[70.0, 95.0, 95.0, 95.0, 95.0, 95.0]));
        assert_eq!(c.members, vec![1, 2, 3, 4, 5]);
        // One best, no tie: that iteration alone.
        let c = mean(&rows(&[40.0, 100.0, 80.0]));
        assert_eq!(c.iterations(), vec![1]);
        // Without validation figures the last iteration alone.
        let c = mean(&[row(0, None), row(1, None)]);
        assert_eq!(c.iterations(), vec![1]);
        // The other rules deliver one iteration, which `iterations` names.
        let c = within(&rows(&[40.0, 100.0, 100.0]), 20).unwrap();
        assert!(c.members.is_empty());
        assert_eq!(c.iterations(), vec![2]);
    }

    #[test]
    fn the_standard_error_is_agresti_coulls() {
        // Hand-computed: 19 of 20 gives p = 21/24, sqrt(p (1 - p) / 24) = 0.06751; 20 of 20
        // gives p = 22/24, 0.05642; 0 of 20 gives p = 2/24, 0.05642 (symmetric).
        assert!((standard_error(0.95, 20) - 0.067_507).abs() < 1e-6);
        assert!((standard_error(1.0, 20) - 0.056_417).abs() < 1e-6);
        assert!((standard_error(0.0, 20) - 0.056_417).abs() < 1e-6);
        // More flights, a smaller error: 39 of 40 gives p = 41/44, 0.03800.
        assert!((standard_error(0.975, 40) - 0.038_000).abs() < 1e-6);
    }

    #[test]
    fn the_latest_iteration_within_one_standard_error_of_the_best_wins() {
        // Validation figures of the oracle's seed-1 run (joint fit, drone camera): 95 % twice,
        // then 90 %: one forest below the best is a tie, so the last iteration is delivered.
        let seed1 = rows(&[30.0, 95.0, 90.0, 95.0, 90.0, 90.0]);
        let c = within(&seed1, 20).unwrap();
        assert_eq!(c.iteration, 5);
        assert!(
            c.reason.contains("90 % flown, the best 95 %"),
            "{}",
            c.reason
        );
        // A person-labelled run's: the last iteration is four forests below and loses.
        assert_eq!(
            within(&rows(&[20.0, 90.0, 95.0, 95.0, 95.0, 75.0]), 20)
                .unwrap()
                .iteration,
            4
        );
        // Two forests below the best is not a tie, at 20 of 20 one forest below is.
        assert_eq!(
            within(&rows(&[40.0, 100.0, 90.0]), 20).unwrap().iteration,
            1
        );
        assert_eq!(
            within(&rows(&[40.0, 100.0, 95.0]), 20).unwrap().iteration,
            2
        );
        // With 40 forests the error is 3.8 points: 95 % is a tie with 97.5 %, 92.5 % is not.
        assert_eq!(within(&rows(&[97.5, 95.0]), 40).unwrap().iteration, 1);
        assert_eq!(within(&rows(&[97.5, 92.5]), 40).unwrap().iteration, 0);
    }

    #[test]
    fn a_new_row_either_is_chosen_or_leaves_the_choice_as_it_was() {
        // The run saves the delivered model when its choice moves; the rule must never move it
        // back to an iteration it passed over, whatever a new row's rate.
        let figures = [30.0, 95.0, 90.0, 100.0, 85.0, 95.0, 90.0, 100.0, 80.0];
        for k in 1..figures.len() {
            let before = within(&rows(&figures[..k]), 20).unwrap().iteration;
            let after = within(&rows(&figures[..=k]), 20).unwrap().iteration;
            assert!(after == before || after == k, "{k}: {before} -> {after}");
        }
    }

    fn with_playoff(
        mut rows: Vec<IterationReport>,
        playoffs: &[(usize, usize, usize)],
    ) -> Vec<IterationReport> {
        for &(k, wins, forests) in playoffs {
            rows[k].playoff = Some(Playoff {
                forests,
                success_rate: wins as f64 / forests as f64,
                mean_distance_m: 190.0,
            });
        }
        rows
    }

    #[test]
    fn the_tied_iterations_are_those_within_one_error_of_the_best() {
        // The fresh seed-4 run: iterations 1-5 fly 19 of 20, iteration 0 14 of 20.
        assert_eq!(
            tied(&rows(&[70.0, 95.0, 95.0, 95.0, 95.0, 95.0]), 20),
            [1, 2, 3, 4, 5]
        );
        // 5.6 points at 20 of 20: 19 of 20 ties, 18 does not.
        assert_eq!(
            tied(&rows(&[20.0, 90.0, 85.0, 100.0, 95.0, 90.0]), 20),
            [3, 4]
        );
        assert!(tied(&[row(0, None)], 20).is_empty());
    }

    #[test]
    fn the_playoff_decides_between_tied_iterations_by_successes() {
        // The fresh seed-3 run: iterations 3-5 all fly 20 of 20 validation forests.
        let seed3 = rows(&[20.0, 90.0, 85.0, 100.0, 100.0, 100.0]);
        assert_eq!(within(&seed3, 20).unwrap().iteration, 5);
        // Until every tied iteration has flown the playoff the latest tied one is delivered.
        let partial = with_playoff(seed3.clone(), &[(3, 40, 40), (4, 38, 40)]);
        assert_eq!(within(&partial, 20).unwrap().iteration, 5);
        let full = with_playoff(seed3.clone(), &[(3, 39, 40), (4, 40, 40), (5, 36, 40)]);
        let c = within(&full, 20).unwrap();
        assert_eq!(c.iteration, 4);
        assert!(c.reason.contains("60 of 60"), "{}", c.reason);
        assert!(
            c.reason.contains("3: 59 of 60, 5: 56 of 60"),
            "{}",
            c.reason
        );
        // Equal counts go to the later iteration.
        let even = with_playoff(seed3.clone(), &[(3, 39, 40), (4, 39, 40), (5, 38, 40)]);
        assert_eq!(within(&even, 20).unwrap().iteration, 4);
        // The validation flights count with the playoff's: 19 + 40 beats 20 + 38.
        let pooled = with_playoff(rows(&[20.0, 95.0, 100.0]), &[(1, 40, 40), (2, 38, 40)]);
        assert_eq!(within(&pooled, 20).unwrap().iteration, 1);
        // Unequal playoffs compare as fractions: 19 + 20 of 40 (97.5 %) beats 20 + 38 of 60.
        let unequal = with_playoff(rows(&[20.0, 95.0, 100.0]), &[(1, 20, 20), (2, 38, 40)]);
        assert_eq!(within(&unequal, 20).unwrap().iteration, 1);
    }

    #[test]
    fn a_playoff_outside_the_tie_does_not_count() {
        // Iteration 1's playoff, flown while it tied, no longer counts once iteration 3 beats
        // it by more than the error; a lone best needs no playoff.
        let rows = with_playoff(
            rows(&[20.0, 90.0, 85.0, 100.0]),
            &[(1, 40, 40), (3, 30, 40)],
        );
        let c = within(&rows, 20).unwrap();
        assert_eq!(c.iteration, 3);
        assert!(c.reason.contains("the latest iteration"), "{}", c.reason);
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
        assert_eq!(best(&rows, 0.1).unwrap().iteration, 4);
        assert_eq!(best(&rows[..4], 0.1).unwrap().iteration, 2);
        assert_eq!(best(&rows[..2], 0.1).unwrap().iteration, 1);
        assert!(best(&rows, 0.1).unwrap().reason.contains("95 %"));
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
        assert_eq!(best(&rows, 0.1).unwrap().iteration, 5);
        assert_eq!(best(&rows, 0.0).unwrap().iteration, 1);
        // A shorter mean distance by more than the step still loses.
        let rows = [row(1, Some((0.95, 195.0))), row(2, Some((0.95, 194.0)))];
        assert_eq!(best(&rows, 0.1).unwrap().iteration, 1);
    }

    #[test]
    fn without_validation_figures_the_last_iteration_is_delivered() {
        let rows = [row(0, None), row(1, None), row(2, None)];
        let c = within(&rows, 20).unwrap();
        assert_eq!(c.iteration, 2);
        assert!(c.reason.contains("no validation"), "{}", c.reason);
        assert_eq!(within(&[], 20), None);
        assert_eq!(best(&rows, 0.1).unwrap().iteration, 2);
        assert_eq!(best(&[], 0.1), None);
    }
}
