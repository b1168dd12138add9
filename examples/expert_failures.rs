//! Failure study of the oracle expert itself: flies it (pose only, no frames) through forests
//! and, for every collision, reports where the trunk it hit was in the camera's view over the
//! last seconds, and a count of the failures by kind. `cargo run --release --example
//! expert_failures -- FIRST_SEED COUNT`; `SETTINGS=FILE` flies other simulator settings.
use std::sync::Arc;

use rayon::prelude::*;
use sudav::flight::{Ending, NoRecorder, Observation, Policy, SimPose};
use sudav::sim::{self, Forest, OracleExpert};

mod settings_env;

/// The expert, with every pose and command it flew.
struct Logged {
    expert: OracleExpert,
    log: Vec<(SimPose, f32)>,
}

impl Policy for Logged {
    fn yaw(&mut self, obs: &Observation) -> sudav::Result<f32> {
        let yaw = self.expert.yaw(obs)?;
        if let Some(p) = obs.pose {
            self.log.push((p, yaw));
        }
        Ok(yaw)
    }
}

/// How a failed flight failed.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    /// Left the forest by a side.
    LeftForest,
    /// Hit a trunk that was out of the camera's view for the last half second.
    Unseen,
    /// Hit a trunk it saw until the end.
    Seen,
    /// Anything else (timeout).
    Other,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let first: u64 = args.first().map_or(Ok(1_000_000), |s| s.parse())?;
    let count: u64 = args.get(1).map_or(Ok(100), |s| s.parse())?;
    let settings = settings_env::settings_from_env()?;
    let half_fov = (settings.camera.view_hfov_deg() / 2.0).to_radians();
    let fps = 1.0 / settings.vehicle.dt_s;
    let flown: Vec<Option<(Kind, String)>> = (first..first + count)
        .into_par_iter()
        .map(|seed| -> sudav::Result<Option<(Kind, String)>> {
            let forest = Arc::new(Forest::generate(seed, &settings)?);
            let mut spy = Logged {
                expert: OracleExpert::new(forest.clone(), &settings)?,
                log: Vec::new(),
            };
            let flight = sim::fly(forest.clone(), &settings, &mut spy, &mut NoRecorder, false)?;
            let (end, last) = match (flight.metrics.ending, flight.path.last()) {
                (Some(Ending::ReachedEnd) | None, _) | (_, None) => return Ok(None),
                (Some(end), Some(&last)) => (end, last),
            };
            let mut s = format!("seed {seed} {end:?} x={:.1} y={:.1}", last.0, last.1);
            let hit = forest.nearest_surface(last.0, last.1, 2.0);
            let (Ending::Collision, Some((_, ti))) = (end, hit) else {
                let kind = if end == Ending::LeftForest {
                    Kind::LeftForest
                } else {
                    Kind::Other
                };
                return Ok(Some((kind, s)));
            };
            let t = &forest.trunks[ti];
            // How many seconds before the collision the trunk was last in view.
            let k = spy.log.len();
            let in_view = |p: &SimPose| {
                let d = (t.x - p.x_m).hypot(t.y - p.y_m);
                let bearing =
                    sudav::geometry::wrap_pi((t.y - p.y_m).atan2(t.x - p.x_m) - p.heading_rad);
                (
                    d,
                    bearing,
                    bearing.abs() - (t.r / d).min(1.0).asin() < half_fov,
                )
            };
            let last_seen = spy
                .log
                .iter()
                .rposition(|(p, _)| in_view(p).2)
                .map(|j| (k - 1 - j) as f64 / fps);
            let kind = match last_seen {
                Some(ago) if ago < 0.5 => Kind::Seen,
                _ => Kind::Unseen,
            };
            s += &format!(
                " trunk r={:.2}, last in view {} before\n",
                t.r,
                last_seen.map_or("never".into(), |a| format!("{a:.2} s"))
            );
            let step = (fps / 4.0).round().max(1.0) as usize;
            for (j, (p, yaw)) in spy.log.iter().enumerate().skip(k.saturating_sub(12 * step)) {
                if !(k - 1 - j).is_multiple_of(step) {
                    continue;
                }
                let (d, bearing, vis) = in_view(p);
                s += &format!(
                    "   t-{:.2}s d={d:.2} bearing={:+6.1} {} heading={:+6.1} expert={yaw:+.2}\n",
                    (k - 1 - j) as f64 / fps,
                    bearing.to_degrees(),
                    if vis { "in " } else { "OUT" },
                    p.heading_rad.to_degrees(),
                );
            }
            Ok(Some((kind, s)))
        })
        .collect::<sudav::Result<_>>()?;
    let rows: Vec<(Kind, String)> = flown.into_iter().flatten().collect();
    for (_, r) in &rows {
        println!("{r}");
    }
    let n = |k: Kind| rows.iter().filter(|(kind, _)| *kind == k).count();
    println!(
        "{} failures of {count}: {} left the forest, {} hit a trunk out of view for the last 0.5 s, {} hit a trunk in view, {} other",
        rows.len(),
        n(Kind::LeftForest),
        n(Kind::Unseen),
        n(Kind::Seen),
        n(Kind::Other)
    );
    Ok(())
}
