//! Failure study: flies a model through held-out forests and, for every collision, reports where
//! the trunk it hit was in the camera's view over the last seconds and what the expert would
//! have commanded. `cargo run --release --example failures -- MODEL_DIR [FORESTS] [GAIN]`: FORESTS
//! is a count (the seeds 1000000, 1000001, ...; default 20) or a comma-separated list of seeds;
//! GAIN the avoidance gain (default the policy's own, which then flies the policy's command bit
//! for bit). `SETTINGS=FILE` flies other simulator settings.
use std::path::PathBuf;
use std::sync::Arc;

use rayon::prelude::*;
use sudav::flight::{Ending, NoRecorder, Observation, Policy};
use sudav::policy::{ComposedPolicy, Gate, ModelPolicy};
use sudav::sim::{self, Forest, OracleExpert};

mod settings_env;

struct Spy {
    inner: ModelPolicy,
    expert: OracleExpert,
    gain: f32,
    log: Vec<(sudav::flight::SimPose, f32, f32)>,
    parts: Vec<(f64, f64, f32, f64)>,
    gates: Vec<f32>,
    gate: Option<Gate>,
    gate_ws: sudav::model::PredictWorkspace,
    /// The policy's own gain: the flown command is then the policy's, not recomputed here.
    own_gain: bool,
    features: Vec<f32>,
}

impl Policy for Spy {
    fn yaw(&mut self, obs: &Observation) -> sudav::Result<f32> {
        let pose = obs.pose.expect("sim pose");
        let learned = self.inner.yaw_of(&obs.frame)?;
        let hold = self
            .inner
            .hold()
            .map_or(0.0, |h| h.command(pose.heading_rad));
        let e = self.expert.command_at(&pose);
        if let Some(p) = self.expert.visible_parts(&pose) {
            self.parts.push((p.avoid, p.gate, learned, p.hold));
        }
        let g = match &self.gate {
            Some(g) => g.value(
                g.model
                    .try_predict_one(self.inner.last_features(), &mut self.gate_ws)?,
            ),
            None => 1.0,
        };
        self.gates.push(g);
        let m = if self.own_gain {
            // The policy's own command, so that the flight is the one `sudav fly` flew.
            self.features.clear();
            self.features.extend_from_slice(self.inner.last_features());
            self.inner
                .command_of_features(&self.features, obs.heading_rad.or(Some(pose.heading_rad)))?
        } else {
            (learned * self.gain + g * hold).clamp(-1.0, 1.0)
        };
        self.log.push((pose, m, e));
        Ok(m)
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = PathBuf::from(&args[0]);
    let seeds: Vec<u64> = match args.get(1) {
        None => (1_000_000..1_000_020).collect(),
        Some(a) if a.contains(',') => a
            .split(',')
            .map(|s| s.trim().parse())
            .collect::<Result<_, _>>()?,
        Some(a) => (1_000_000..1_000_000 + a.parse::<u64>()?).collect(),
    };
    let model = ComposedPolicy::load(&dir)?;
    let gain: f32 = args
        .get(2)
        .map_or(Ok(model.avoid_gain as f32), |s| s.parse())?;
    let own_gain = args.get(2).is_none();
    let settings = settings_env::settings_from_env()?;
    let half_fov = (settings.camera.view_hfov_deg() / 2.0).to_radians();
    let rows: Vec<String> = seeds
        .into_par_iter()
        .map(|seed| {
            let forest = Arc::new(Forest::generate(seed, &settings).unwrap());
            let mut spy = Spy {
                inner: ModelPolicy::new(model.clone()).unwrap(),
                expert: OracleExpert::new(forest.clone(), &settings).unwrap(),
                gain,
                log: Vec::new(),
                parts: Vec::new(),
                gates: Vec::new(),
                gate: model.gate.clone(),
                gate_ws: model.gate.as_ref().map_or(&model.avoid, |g| &g.model).workspace(),
                own_gain,
                features: Vec::new(),
            };
            let flight = sim::fly(forest.clone(), &settings, &mut spy, &mut NoRecorder, true).unwrap();
            let end = flight.metrics.ending;
            let mut s = format!(
                "seed {seed} {:?} x={:.1}",
                end.unwrap_or(Ending::Stopped),
                flight.path.last().map_or(0.0, |p| p.0)
            );
            if end == Some(Ending::Collision) {
                let last = flight.path.last().copied().unwrap();
                let (_, ti) = forest.nearest_surface(last.0, last.1, 2.0).unwrap();
                let t = &forest.trunks[ti];
                s += &format!(" trunk r={:.2}\n", t.r);
                let k = spy.log.len();
                for (j, (p, m, e)) in spy.log.iter().enumerate().skip(k.saturating_sub(40)) {
                    if (k - j) % 4 != 1 {
                        continue;
                    }
                    let d = (t.x - p.x_m).hypot(t.y - p.y_m);
                    let bearing = sudav::geometry::wrap_pi((t.y - p.y_m).atan2(t.x - p.x_m) - p.heading_rad);
                    let edge = bearing.abs() - (t.r / d).asin();
                    let vis = if edge < half_fov { "in " } else { "OUT" };
                    s += &format!(
                        "   t-{:.2}s d={:.2} bearing={:+5.1} {vis} heading={:+5.1} model={:+.2} expert={:+.2}\n",
                        (k - 1 - j) as f64 / 15.0,
                        d,
                        bearing.to_degrees(),
                        p.heading_rad.to_degrees(),
                        m,
                        e
                    );
                    if let Some((a, g, l, h)) = spy.parts.get(j) {
                        s += &format!("        expert: avoid={a:+.2} gate={g:.2} hold={h:+.2} | model: avoid={l:+.2} gate={:.2}\n", spy.gates[j]);
                    }
                }
            }
            s
        })
        .collect();
    for r in rows {
        println!("{r}");
    }
    Ok(())
}
