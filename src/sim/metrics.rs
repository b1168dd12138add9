//! What every simulated flight reports, and totals over many flights.

use serde::{Deserialize, Serialize};

use crate::flight::Ending;

/// The metrics of one simulated flight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlightMetrics {
    /// The forest's seed.
    pub seed: u64,
    /// Whether the flight reached the end of the forest.
    pub success: bool,
    /// How it ended (`None` while still flying).
    pub ending: Option<Ending>,
    /// Distance flown along x (final x minus start x), metres.
    pub distance_x_m: f64,
    /// Path length flown, metres.
    pub path_m: f64,
    /// Number of collisions (a collision ends the flight, so 0 or 1).
    pub collisions: usize,
    /// Smallest gap between the vehicle's disc and a trunk surface, metres (negative: contact).
    pub min_clearance_m: f64,
    /// Mean absolute yaw command.
    pub mean_abs_yaw: f64,
    /// Frames observed.
    pub frames: usize,
    /// Simulated flight time, seconds.
    pub sim_time_s: f64,
    /// Wall-clock time of the flight, seconds.
    pub wall_time_s: f64,
    /// Where the flight ended, metres.
    pub end_x_m: f64,
    /// Where the flight ended, metres.
    pub end_y_m: f64,
}

/// Totals over several flights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Totals {
    /// Number of forests flown.
    pub forests: usize,
    /// Flights that reached the end.
    pub successes: usize,
    /// `successes / forests`.
    pub success_rate: f64,
    /// Mean distance flown along x, metres.
    pub mean_distance_m: f64,
    /// Total collisions.
    pub collisions: usize,
    /// Flights that left the forest sideways.
    pub left_forest: usize,
    /// Flights that timed out.
    pub timeouts: usize,
    /// Smallest clearance of all flights, metres.
    pub min_clearance_m: f64,
    /// Mean of the flights' mean absolute yaw commands.
    pub mean_abs_yaw: f64,
    /// Total frames.
    pub frames: usize,
    /// Sum of the flights' wall-clock times, seconds.
    pub wall_time_s: f64,
    /// Seeds of the flights that failed.
    pub failed_seeds: Vec<u64>,
    /// Total path length flown, metres (not in the JSON of `fly`, which predates it).
    #[serde(skip)]
    pub path_m: f64,
}

impl Totals {
    /// Sums `flights`.
    pub fn of(flights: &[FlightMetrics]) -> Totals {
        let n = flights.len();
        let mean = |f: &dyn Fn(&FlightMetrics) -> f64| {
            if n == 0 {
                0.0
            } else {
                flights.iter().map(f).sum::<f64>() / n as f64
            }
        };
        let count = |e: Ending| flights.iter().filter(|m| m.ending == Some(e)).count();
        let successes = flights.iter().filter(|m| m.success).count();
        Totals {
            forests: n,
            successes,
            success_rate: if n == 0 {
                0.0
            } else {
                successes as f64 / n as f64
            },
            mean_distance_m: mean(&|m| m.distance_x_m),
            collisions: flights.iter().map(|m| m.collisions).sum(),
            left_forest: count(Ending::LeftForest),
            timeouts: count(Ending::Timeout),
            min_clearance_m: flights
                .iter()
                .map(|m| m.min_clearance_m)
                .fold(f64::INFINITY, f64::min),
            mean_abs_yaw: mean(&|m| m.mean_abs_yaw),
            frames: flights.iter().map(|m| m.frames).sum(),
            wall_time_s: flights.iter().map(|m| m.wall_time_s).sum(),
            failed_seeds: flights
                .iter()
                .filter(|m| !m.success)
                .map(|m| m.seed)
                .collect(),
            path_m: flights.iter().map(|m| m.path_m).sum(),
        }
    }

    /// Path flown per collision, metres (the whole path when nothing collided).
    pub fn distance_between_collisions_m(&self) -> f64 {
        self.path_m / self.collisions.max(1) as f64
    }
}

/// A short human name of an ending, for tables.
pub fn ending_name(ending: Option<Ending>) -> &'static str {
    match ending {
        None => "flying",
        Some(Ending::ReachedEnd) => "reached end",
        Some(Ending::Collision) => "collision",
        Some(Ending::LeftForest) => "left forest",
        Some(Ending::Timeout) => "timeout",
        Some(Ending::Stopped) => "stopped",
        Some(Ending::LinkLost) => "link lost",
    }
}
