//! Timings for `sudav bench` and `benches/model.rs` on synthetic data shaped like the features.

use std::time::Instant;

use rand::{Rng, SeedableRng};

use super::{FitOptions, KernelRidge, Model};
use crate::Result;

/// Feature dimension of the default spec.
pub const D: usize = 2646;

/// A unit-variance, zero-mean draw (uniform: the timings do not depend on the distribution).
fn normal(rng: &mut impl Rng) -> f64 {
    rng.gen_range(-1.0..1.0) * 3f64.sqrt()
}

/// Synthetic, structured data (as in the scikit-learn baseline of BENCHMARKS.md): rank-40 latent
/// factors mapped to `d` features plus (uniform, unit-variance) noise, `y = tanh(...)` in (-1, 1).
/// Row-major features and labels.
pub fn synthetic(n: usize, d: usize, seed: u64) -> (Vec<f32>, Vec<f64>) {
    const RANK: usize = 40;
    let mut world = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
    let load: Vec<f64> = (0..RANK * d)
        .map(|_| normal(&mut world) / (RANK as f64).sqrt())
        .collect();
    let beta: Vec<f64> = (0..RANK)
        .map(|_| normal(&mut world) / (RANK as f64).sqrt())
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut x = vec![0.0f32; n * d];
    let mut y = vec![0.0f64; n];
    for i in 0..n {
        let z: Vec<f64> = (0..RANK).map(|_| normal(&mut rng)).collect();
        let row = &mut x[i * d..(i + 1) * d];
        for (j, v) in row.iter_mut().enumerate() {
            let s: f64 = (0..RANK).map(|k| z[k] * load[k * d + j]).sum();
            *v = (s + 0.3 * normal(&mut rng)) as f32;
        }
        let lin: f64 = z.iter().zip(&beta).map(|(a, b)| a * b).sum();
        y[i] = (1.5 * lin + 0.5 * z[0].sin() * z[1]).tanh();
    }
    (x, y)
}

/// Fixed gamma and lambda (what scikit-learn's `fit` does), seconds.
pub fn fit_seconds(x: &[f32], y: &[f64], d: usize, threads: usize) -> Result<f64> {
    let opts = FitOptions {
        threads,
        ..FitOptions::exact(1.0 / d as f64, 0.1)
    };
    let t = Instant::now();
    KernelRidge::fit(x, d, y, None, &opts)?;
    Ok(t.elapsed().as_secs_f64())
}

/// Default fit with the median heuristic and LOO selection of lambda, seconds.
pub fn select_seconds(x: &[f32], y: &[f64], d: usize, threads: usize) -> Result<f64> {
    let opts = FitOptions {
        threads,
        ..FitOptions::default()
    };
    let t = Instant::now();
    KernelRidge::fit(x, d, y, None, &opts)?;
    Ok(t.elapsed().as_secs_f64())
}

/// Update of an `n`-frame model with `m` frames, seconds (the model is fitted untimed first).
pub fn update_seconds(x: &[f32], y: &[f64], d: usize, n: usize, threads: usize) -> Result<f64> {
    let opts = FitOptions {
        threads,
        ..FitOptions::exact(1.0 / d as f64, 0.1)
    };
    let (mut model, _) = KernelRidge::fit(&x[..n * d], d, &y[..n], None, &opts)?;
    let t = Instant::now();
    model.update_with(&x[n * d..], &y[n..], None, super::par_for(threads), None)?;
    Ok(t.elapsed().as_secs_f64())
}

/// Median milliseconds of [`Model::predict_one`] over `reps` calls on `queries` (row-major).
pub fn predict_one_ms(model: &Model, queries: &[f32], reps: usize) -> f64 {
    let d = model.dim();
    let mut ws = model.workspace();
    let nq = queries.len() / d;
    let mut times = Vec::with_capacity(reps);
    let mut sink = 0.0f32;
    for r in 0..reps {
        let q = &queries[(r % nq) * d..(r % nq + 1) * d];
        let t = Instant::now();
        sink += model.predict_one(q, &mut ws);
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    std::hint::black_box(sink);
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

/// One model figure of a run: its JSON key, a label with the sizes actually used, its unit and
/// its value.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    /// The JSON key (`fit_s_4000`; `_quick` appended for the quarter sizes).
    pub key: String,
    /// What was measured, with the sizes of this run (`exact fit, n = 1000`).
    pub label: String,
    /// `s` or `ms`.
    pub unit: &'static str,
    /// The figure.
    pub value: f64,
}

/// All model figures of `sudav bench --json`: `fit_s_4000`, `fit_s_8000`, `select_s_4000`,
/// `update_s_8000_500`, `predict_ms_5000` (and `refit_s_8500` for the update's ratio).
/// `quick` shrinks every n by 4 for smoke tests: the keys keep their names with `_quick`
/// appended (so they never pass for full-size figures), the labels give the sizes used.
pub fn run(threads: usize, quick: bool) -> Result<Vec<Timing>> {
    let s = if quick { 4 } else { 1 };
    let tag = if quick { "_quick" } else { "" };
    let mut out = Vec::new();
    let mut add = |key: &str, label: String, unit: &'static str, value: f64| {
        out.push(Timing {
            key: format!("{key}{tag}"),
            label,
            unit,
            value,
        })
    };
    let (x, y) = synthetic(8500 / s, D, 1);
    let n4 = 4000 / s;
    add(
        "fit_s_4000",
        format!("exact fit, fixed gamma and lambda, n = {n4}"),
        "s",
        fit_seconds(&x[..n4 * D], &y[..n4], D, threads)?,
    );
    add(
        "select_s_4000",
        format!("fit with gamma and LOO lambda selection, n = {n4}"),
        "s",
        select_seconds(&x[..n4 * D], &y[..n4], D, threads)?,
    );
    let n8 = 8000 / s;
    add(
        "fit_s_8000",
        format!("exact fit, fixed gamma and lambda, n = {n8}"),
        "s",
        fit_seconds(&x[..n8 * D], &y[..n8], D, threads)?,
    );
    let m = 500 / s;
    add(
        "update_s_8000_500",
        format!("update of n = {n8} with {m} frames"),
        "s",
        update_seconds(&x[..(n8 + m) * D], &y[..n8 + m], D, n8, threads)?,
    );
    add(
        "refit_s_8500",
        format!("exact refit, n = {}", n8 + m),
        "s",
        fit_seconds(&x[..(n8 + m) * D], &y[..n8 + m], D, threads)?,
    );
    let n5 = 5000 / s;
    let opts = FitOptions {
        threads,
        ..FitOptions::exact(1.0 / D as f64, 0.1)
    };
    let (model, _) = KernelRidge::fit(
        &x[..n5 * D],
        D,
        &y[..n5],
        None,
        &FitOptions {
            standardize: true,
            ..opts
        },
    )?;
    add(
        "predict_ms_5000",
        format!("one-frame prediction, n = {n5} (1 thread, median of 200)"),
        "ms",
        predict_one_ms(&model, &x[n5 * D..(n5 + 200) * D], 200),
    );
    add(
        "frame_to_yaw_ms_5000",
        format!("frame to yaw: features and prediction, n = {n5} (1 thread, median of 200)"),
        "ms",
        frame_to_yaw_ms(&model, 200)?,
    );
    Ok(out)
}

/// Median milliseconds from a 320 x 240 frame to the model's yaw on one thread: the features
/// (default spec) and one prediction, as the flight loop does it.
pub fn frame_to_yaw_ms(model: &Model, reps: usize) -> Result<f64> {
    let spec = crate::features::FeatureSpec::default();
    let frames = crate::features::synth::forest_frames(16, spec.width, spec.height, 7);
    let mut features = crate::features::Workspace::new(&spec)?;
    let mut buffer = vec![0.0f32; spec.len()];
    let mut ws = model.workspace();
    let mut times = Vec::with_capacity(reps);
    for i in 0..reps.max(1) + 8 {
        let t = Instant::now();
        features.extract(&frames[i % frames.len()], &mut buffer)?;
        std::hint::black_box(model.predict_one(&buffer, &mut ws));
        if i >= 8 {
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    Ok(times[times.len() / 2])
}
