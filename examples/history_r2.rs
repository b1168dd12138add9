//! Would a short history of frames help a person-labelled DAgger run? For each iteration K of a
//! run (with frames), fits the run's joint design on the labelled frames of iterations 0..=K,
//! once on the current frame's features and once on them beside the features of the frame
//! `LAG` frames back, and measures both on iteration K+1's frames (the states K's policy
//! reached, unseen by the fit) against the person's labels and the expert's exact command.
//! `cargo run --release --example history_r2 -- RUN_DIR [--grid N] [--gamma-scale X] [--upto K]
//! [LAG...]` prints a row per fit (`--grid`: features on another window grid; `--gamma-scale`:
//! another kernel width than the run's; `--upto`: fits on iterations up to K only).
use std::path::Path;
use std::sync::Arc;

use rayon::prelude::*;
use sudav::app::dagger::{fit_options, DaggerOptions};
use sudav::features::Workspace;
use sudav::model::JointFit;
use sudav::session::Session;
use sudav::sim::{Forest, OracleExpert};

mod common;

use common::{joint_command, last_iteration, r2_columns, run_options, BoxError};

/// The rows of one iteration: features at `t` and at `t - lag` for each lag, hold, label, truth.
#[derive(Default)]
struct Rows {
    now: Vec<f32>,
    back: Vec<Vec<f32>>,
    hold: Vec<f64>,
    label: Vec<f64>,
    truth: Vec<f64>,
}

fn rows_of(
    run: &Path,
    opts: &DaggerOptions,
    iteration: usize,
    lags: &[usize],
) -> Result<Rows, BoxError> {
    let hold = opts.hold.ok_or("the run has no heading hold")?;
    let max_lag = lags.iter().copied().max().unwrap_or(0);
    let per: Vec<Rows> = (0..opts.train_forests as u64)
        .into_par_iter()
        .map(|i| -> Result<Rows, BoxError> {
            let seed = opts.seed + i;
            let s = Session::open(run.join(format!("iter-{iteration}/train-{seed}")))?;
            let forest = Arc::new(Forest::generate(seed, &opts.sim)?);
            let mut expert = OracleExpert::new(forest, &opts.sim)?;
            let mut ws = Workspace::new(&opts.spec)?;
            let d = opts.spec.len();
            let mut row = vec![0.0f32; d];
            let mut out = Rows {
                back: vec![Vec::new(); lags.len()],
                ..Rows::default()
            };
            for (i, flown) in s.flown().iter().enumerate() {
                let (Some(label), Some(pose)) = (s.labels().get(&i), flown.pose) else {
                    continue;
                };
                if i % opts.keep_every.max(1) != 0 || i < max_lag {
                    continue;
                }
                ws.extract(&s.load_frame(i)?, &mut row)?;
                out.now.extend_from_slice(&row);
                for (k, &lag) in lags.iter().enumerate() {
                    ws.extract(&s.load_frame(i - lag)?, &mut row)?;
                    out.back[k].extend_from_slice(&row);
                }
                out.hold.push(f64::from(hold.command(pose.heading_rad)));
                out.label.push(f64::from(label.yaw));
                out.truth.push(f64::from(expert.command_at(&pose)));
            }
            Ok(out)
        })
        .collect::<Result<_, _>>()?;
    let mut all = Rows {
        back: vec![Vec::new(); lags.len()],
        ..Rows::default()
    };
    for r in per {
        all.now.extend(r.now);
        for (a, b) in all.back.iter_mut().zip(r.back) {
            a.extend(b);
        }
        all.hold.extend(r.hold);
        all.label.extend(r.label);
        all.truth.extend(r.truth);
    }
    Ok(all)
}

/// The input of variant `lag_index` (`None`: the current frame alone): rows of `d` or `2 d`.
fn input(rows: &Rows, d: usize, lag_index: Option<usize>) -> Vec<f32> {
    match lag_index {
        None => rows.now.clone(),
        Some(k) => rows
            .now
            .chunks(d)
            .zip(rows.back[k].chunks(d))
            .flat_map(|(a, b)| a.iter().chain(b).copied())
            .collect(),
    }
}

fn main() -> Result<(), BoxError> {
    let mut args = std::env::args().skip(1);
    let run = args
        .next()
        .ok_or("usage: history_r2 RUN_DIR [--grid N] [--gamma-scale X] [--upto K] [LAG...]")?;
    let run = Path::new(&run);
    let mut opts = run_options(run)?;
    let (mut lags, mut upto) = (Vec::new(), usize::MAX);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--grid" => opts.spec.grid = value()?.parse()?,
            "--gamma-scale" => opts.gamma_scale = value()?.parse()?,
            "--upto" => upto = value()?.parse()?,
            lag => lags.push(lag.parse()?),
        }
    }
    let d = opts.spec.len();
    let last = last_iteration(run, upto);
    let iterations: Vec<Rows> = (0..=last)
        .map(|k| rows_of(run, &opts, k, &lags))
        .collect::<Result<_, _>>()?;
    println!("grid {}, gamma x{}", opts.spec.grid, opts.gamma_scale);
    println!(
        "run\tfit on\tinput\ttrain n\ttest n\tR2 truth (in)\tR2 truth (next)\tR2 label (next)"
    );
    for k in 0..last {
        let test = &iterations[k + 1];
        let variants = std::iter::once(None).chain((0..lags.len()).map(Some));
        for v in variants {
            let mut x = Vec::new();
            let (mut s, mut y, mut truth_in) = (Vec::new(), Vec::new(), Vec::new());
            for it in &iterations[..=k] {
                x.extend(input(it, d, v));
                s.extend_from_slice(&it.hold);
                y.extend_from_slice(&it.label);
                truth_in.extend_from_slice(&it.truth);
            }
            let dim = if v.is_some() { 2 * d } else { d };
            let mut fo = fit_options(&opts, k);
            fo.spec = None;
            let fit = JointFit::fit(&x, dim, &s, &y, None, &fo)?;
            let command = |x: &[f32], s: &[f64]| joint_command(&fit, x, s);
            let inside = command(&x, &s)?;
            let xt = input(test, d, v);
            let next = command(&xt, &test.hold)?;
            let name = match v {
                None => "frame".to_string(),
                Some(i) => format!("frame + frame-{}", lags[i]),
            };
            println!(
                "{}\t0..={k}\t{name}\t{}\t{}\t{}",
                run.display(),
                y.len(),
                test.label.len(),
                r2_columns(&inside, &truth_in, &next, &test.truth, &test.label),
            );
        }
    }
    Ok(())
}
