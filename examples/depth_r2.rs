//! Is it the features or the expert? For a finished oracle-labelled DAgger run, fits the run's
//! joint design (its landmarks, ridge, kernel width and turn weights) on the labelled frames of
//! iterations 0..=K, on three inputs: the frames' stored image features; a perfect depth profile
//! of the same frames (`COLUMNS` rays cast across the camera's field of view, what an ideal
//! vision system could recover); and that profile beside the heading and the offset across the
//! forest (what the expert's goal heading depends on). Each fit is measured on iteration K+1's
//! frames (the states K's policy reached, unseen by the fit) against the expert's labels, by the
//! fit's own command (without the run's avoidance gain). If depth predicts the expert where the
//! image features do not, the features are the limit; if neither does, the expert's command is
//! not a function of one view.
//!
//! `cargo run --release --example depth_r2 -- RUN_DIR [COLUMNS] [--upto K] [--only]
//! [--gamma-scale X] [--exact N]` (default 64 columns) fits on 0..=K for every K up to the run's
//! last iteration but one (`--only`: the last K alone), with the run's kernel width unless
//! `--gamma-scale` (`--exact N`: an exact fit, no landmarks, on every k-th training frame, at
//! most N of them). It prints a row per fit and input: R^2 in sample and on the next
//! iteration's frames, and of the next frames where the expert turns harder than 0.3, how many
//! the fit turns its way.
use std::path::Path;
use std::str::FromStr;

use rayon::prelude::*;
use sudav::app::dagger::{fit_options, DaggerOptions};
use sudav::app::policy_fit::turn_weights;
use sudav::geometry::{Point2, Vector2};
use sudav::model::JointFit;
use sudav::session::Session;
use sudav::sim::Forest;

mod common;

use common::{joint_command, last_iteration, r2, run_options, BoxError};

/// Depth rays reach this far (m); a ray that hits nothing reads this.
const RANGE_M: f64 = 12.0;

/// The expert turns "hard" beyond this label.
const HARD: f64 = 0.3;

/// The rows of one iteration: image features, depth profile (and with the pose), hold, label.
#[derive(Default)]
struct Rows {
    image: Vec<f32>,
    depth: Vec<f32>,
    depth_pose: Vec<f32>,
    hold: Vec<f64>,
    label: Vec<f64>,
}

fn rows_of(
    run: &Path,
    opts: &DaggerOptions,
    iteration: usize,
    columns: usize,
) -> Result<Rows, BoxError> {
    let hold = opts.hold.ok_or("the run has no heading hold")?;
    let half = (opts.sim.camera.hfov_deg / 2.0).to_radians();
    let per: Vec<Rows> = (0..opts.train_forests as u64)
        .into_par_iter()
        .map(|i| -> Result<Rows, BoxError> {
            let seed = opts.seed + i;
            let dir = run.join(format!("iter-{iteration}/train-{seed}"));
            let s = Session::open(&dir)?;
            let stored = s
                .stored_features()?
                .ok_or(format!("{} keeps no stored features", dir.display()))?;
            let forest = Forest::generate(seed, &opts.sim)?;
            let mut out = Rows::default();
            for (i, flown) in s.flown().iter().enumerate() {
                let (Some(label), Some(pose), Some(row)) =
                    (s.labels().get(&i), flown.pose, stored.row(i))
                else {
                    continue;
                };
                out.image.extend_from_slice(row);
                for c in 0..columns {
                    // Pixel-uniform angles across the pinhole image, left to right.
                    let px = (c as f64 + 0.5) / columns as f64 * 2.0 - 1.0;
                    let a = pose.heading_rad + (px * half.tan()).atan();
                    let d = forest
                        .cast_ray(
                            Point2::new(pose.x_m, pose.y_m),
                            Vector2::new(a.cos(), a.sin()),
                            RANGE_M,
                        )
                        .map_or(RANGE_M, |r| r.t);
                    out.depth.push(d as f32);
                    out.depth_pose.push(d as f32);
                }
                // The heading and the offset across the forest: what the expert's goal depends on.
                out.depth_pose.push(pose.heading_rad as f32);
                out.depth_pose.push(pose.y_m as f32);
                out.hold.push(f64::from(hold.command(pose.heading_rad)));
                out.label.push(f64::from(label.yaw));
            }
            Ok(out)
        })
        .collect::<Result<_, _>>()?;
    let mut all = Rows::default();
    for r in per {
        all.image.extend(r.image);
        all.depth.extend(r.depth);
        all.depth_pose.extend(r.depth_pose);
        all.hold.extend(r.hold);
        all.label.extend(r.label);
    }
    Ok(all)
}

/// The rows of `r` of the input called `name`.
fn input<'a>(r: &'a Rows, name: &str) -> &'a [f32] {
    match name {
        "image" => &r.image,
        "depth" => &r.depth,
        _ => &r.depth_pose,
    }
}

/// Of the frames where `truth` turns harder than [`HARD`]: how many `pred` turns its way, of how
/// many.
fn hard_agreement(pred: &[f64], truth: &[f64]) -> (usize, usize) {
    pred.iter()
        .zip(truth)
        .filter(|(_, t)| t.abs() > HARD)
        .fold((0, 0), |(agree, n), (p, t)| {
            (agree + usize::from(p * t > 0.0), n + 1)
        })
}

/// The value after `flag`, parsed; the error names the flag and the value.
fn value_of<T: FromStr>(flag: &str, args: &mut impl Iterator<Item = String>) -> Result<T, String> {
    let v = args.next().ok_or(format!("{flag} needs a value"))?;
    v.parse().map_err(|_| format!("{flag} {v}: not a number"))
}

fn main() -> Result<(), BoxError> {
    let mut args = std::env::args().skip(1);
    let run = args.next().ok_or(
        "usage: depth_r2 RUN_DIR [COLUMNS] [--upto K] [--only] [--gamma-scale X] [--exact N]",
    )?;
    let run = Path::new(&run);
    let mut opts = run_options(run)?;
    let (mut columns, mut upto, mut only, mut exact) = (64, usize::MAX, false, None);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--upto" => upto = value_of(&a, &mut args)?,
            "--gamma-scale" => opts.gamma_scale = value_of(&a, &mut args)?,
            "--only" => only = true,
            "--exact" => exact = Some(value_of::<usize>(&a, &mut args)?.max(1)),
            c => {
                columns = c.parse().map_err(|_| {
                    format!("COLUMNS {c}: not a count of rays (or an unknown flag)")
                })?;
            }
        }
    }
    if columns == 0 {
        return Err("COLUMNS 0: the depth profile needs at least one ray".into());
    }
    let last = last_iteration(run, upto);
    let iterations: Vec<Rows> = (0..=last)
        .map(|k| rows_of(run, &opts, k, columns))
        .collect::<Result<_, _>>()?;
    let image_d = opts.spec.len();
    println!(
        "{columns} depth columns to {RANGE_M} m, gamma x{}",
        opts.gamma_scale
    );
    println!("run\tfit on\tinput\ttrain n\ttest n\tR2 (in)\tR2 (next)\thard turns its way (next)");
    let first = if only { last.saturating_sub(1) } else { 0 };
    for k in first..last {
        let test = &iterations[k + 1];
        let inputs = [
            ("image", image_d),
            ("depth", columns),
            ("depth+pose", columns + 2),
        ];
        for (name, d) in inputs {
            let mut x = Vec::new();
            let (mut s, mut y) = (Vec::new(), Vec::new());
            for it in &iterations[..=k] {
                x.extend_from_slice(input(it, name));
                s.extend_from_slice(&it.hold);
                y.extend_from_slice(&it.label);
            }
            if let Some(cap) = exact {
                let stride = y.len().div_ceil(cap);
                x = x.chunks(d).step_by(stride).flatten().copied().collect();
                s = s.into_iter().step_by(stride).collect();
                y = y.into_iter().step_by(stride).collect();
            }
            let mut fo = fit_options(&opts, k);
            fo.spec = None;
            if exact.is_some() {
                fo.landmarks = None;
            }
            let weights = turn_weights(&y, opts.turn_weight);
            let fit = JointFit::fit(&x, d, &s, &y, weights.as_deref(), &fo)?;
            let command = |x: &[f32], s: &[f64]| joint_command(&fit, x, s);
            let inside = command(&x, &s)?;
            let next = command(input(test, name), &test.hold)?;
            let (agree, hard) = hard_agreement(&next, &test.label);
            println!(
                "{}\t0..={k}\t{name}\t{}\t{}\t{:.3}\t{:.3}\t{agree} of {hard}",
                run.display(),
                y.len(),
                test.label.len(),
                r2(&inside, &y),
                r2(&next, &test.label),
            );
        }
    }
    Ok(())
}
