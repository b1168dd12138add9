//! What limits a person-labelled DAgger run: how well each iteration's policy fits the labels of
//! its own training flights and of the next iteration's flights (frames it has not seen, from
//! the states its own flights reached), against the person's labels and against the expert's
//! exact command at those frames (the labels without the person's noise and rounding).
//! `cargo run --release --example person_r2 -- RUN_DIR...` prints one row per iteration pair.
use std::path::Path;
use std::sync::Arc;

use rayon::prelude::*;
use sudav::app::dagger::DaggerOptions;
use sudav::features::Workspace;
use sudav::policy::{ComposedPolicy, ModelPolicy};
use sudav::session::Session;
use sudav::sim::{Forest, OracleExpert};

/// Per frame: the policy's command as flown, the person's label, the expert's exact command,
/// and the avoidance model's part of the command (the command without the heading hold).
type Triples = Vec<(f64, f64, f64, f64)>;

fn frames_of(
    run: &Path,
    opts: &DaggerOptions,
    policy: &ComposedPolicy,
    iteration: usize,
) -> Result<Triples, Box<dyn std::error::Error + Send + Sync>> {
    let seeds: Vec<u64> = (0..opts.train_forests as u64)
        .map(|i| opts.seed + i)
        .collect();
    let per: Vec<Triples> = seeds
        .par_iter()
        .map(
            |&seed| -> Result<Triples, Box<dyn std::error::Error + Send + Sync>> {
                let s = Session::open(run.join(format!("iter-{iteration}/train-{seed}")))?;
                let forest = Arc::new(Forest::generate(seed, &opts.sim)?);
                let mut expert = OracleExpert::new(forest, &opts.sim)?;
                let mut pilot = ModelPolicy::new(policy.clone())?;
                let stored = s.stored_features()?;
                let mut ws = Workspace::new(&opts.spec)?;
                let mut row = vec![0.0; opts.spec.len()];
                let mut out = Vec::new();
                for (i, flown) in s.flown().iter().enumerate() {
                    let (Some(label), Some(pose)) = (s.labels().get(&i), flown.pose) else {
                        continue;
                    };
                    if i % opts.keep_every.max(1) != 0 {
                        continue;
                    }
                    let features = match stored.as_ref().and_then(|st| st.row(i)) {
                        Some(r) => r,
                        None => {
                            ws.extract(&s.load_frame(i)?, &mut row)?;
                            &row[..]
                        }
                    };
                    let command = pilot.command_of_features(features, Some(pose.heading_rad))?;
                    let avoid = pilot.command_of_features(features, None)?;
                    let truth = expert.command_at(&pose);
                    out.push((
                        f64::from(command),
                        f64::from(label.yaw),
                        f64::from(truth),
                        f64::from(avoid),
                    ));
                }
                Ok(out)
            },
        )
        .collect::<Result<_, _>>()?;
    Ok(per.into_iter().flatten().collect())
}

/// RMSE of `a` against `b`, and R^2 of `a` as a prediction of `b`.
fn fit(pairs: impl Iterator<Item = (f64, f64)> + Clone) -> (f64, f64) {
    let n = pairs.clone().count().max(1) as f64;
    let mean = pairs.clone().map(|(_, b)| b).sum::<f64>() / n;
    let sse: f64 = pairs.clone().map(|(a, b)| (a - b).powi(2)).sum();
    let sst: f64 = pairs.map(|(_, b)| (b - mean).powi(2)).sum();
    ((sse / n).sqrt(), 1.0 - sse / sst.max(1e-12))
}

/// The least-squares coefficients `(b_avoid, b_hold)` of `truth ~ c + b_avoid * avoid + b_hold *
/// (command - avoid)`: how much each part of the command would have to be scaled to fit the
/// expert best (1, 1: calibrated; above 1: the part is too timid).
fn calibration(t: &Triples) -> (f64, f64) {
    let n = t.len().max(1) as f64;
    let rows: Vec<(f64, f64, f64)> = t.iter().map(|&(c, _, e, a)| (a, c - a, e)).collect();
    let m = |f: &dyn Fn(&(f64, f64, f64)) -> f64| rows.iter().map(f).sum::<f64>() / n;
    let (ma, mh, me) = (m(&|r| r.0), m(&|r| r.1), m(&|r| r.2));
    let saa = m(&|r| (r.0 - ma).powi(2));
    let shh = m(&|r| (r.1 - mh).powi(2));
    let sah = m(&|r| (r.0 - ma) * (r.1 - mh));
    let sae = m(&|r| (r.0 - ma) * (r.2 - me));
    let she = m(&|r| (r.1 - mh) * (r.2 - me));
    let det = (saa * shh - sah * sah).max(1e-18);
    ((shh * sae - sah * she) / det, (saa * she - sah * sae) / det)
}

fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    println!(
        "run\tmodel\tframes of\tn\tRMSE label\tR2 label\tRMSE truth\tR2 truth\tlabel-truth RMSE\tb_avoid\tb_hold"
    );
    for run in std::env::args().skip(1) {
        let run = Path::new(&run);
        let opts: DaggerOptions =
            serde_json::from_str(&std::fs::read_to_string(run.join("options.json"))?)?;
        let last = (0..)
            .take_while(|k| run.join(format!("iter-{k}/model")).exists())
            .last()
            .unwrap_or(0);
        for k in 0..=last {
            let policy = ComposedPolicy::load(&run.join(format!("iter-{k}/model")))?;
            for j in [k, k + 1] {
                if j > last {
                    continue;
                }
                let t = frames_of(run, &opts, &policy, j)?;
                let (rl, r2l) = fit(t.iter().map(|&(c, l, _, _)| (c, l)));
                let (rt, r2t) = fit(t.iter().map(|&(c, _, e, _)| (c, e)));
                let (noise, _) = fit(t.iter().map(|&(_, l, e, _)| (l, e)));
                let (ba, bh) = calibration(&t);
                println!(
                    "{}\t{k}\titer-{j}{}\t{}\t{rl:.3}\t{r2l:.3}\t{rt:.3}\t{r2t:.3}\t{noise:.3}\t{ba:.2}\t{bh:.2}",
                    run.display(),
                    if j == k { " (trained on)" } else { " (next)" },
                    t.len()
                );
            }
        }
    }
    Ok(())
}
