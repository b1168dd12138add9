//! Offline study of behaviour cloning: held-out R^2 of the expert's labels for several settings.
use rayon::prelude::*;
use std::sync::Arc;
use sudav::app::dagger::{train_flight, DaggerOptions};
use sudav::model::{FitOptions, KernelRidge};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let hold: f64 = args.first().map_or(Ok(2.0), |s| s.parse())?;
    let opts = DaggerOptions {
        hold: (hold > 0.0).then_some(sudav::policy::HeadingHold::towards_zero(hold)),
        ..DaggerOptions::default()
    };
    let d = opts.spec.len();
    let train: Vec<_> = (0..4u64)
        .into_par_iter()
        .map(|s| {
            train_flight(
                s,
                None,
                &opts,
                &std::env::temp_dir().join(format!("study-{s}")),
                0,
            )
        })
        .collect::<Result<_, _>>()?;
    let test: Vec<_> = (100..102u64)
        .into_par_iter()
        .map(|s| {
            train_flight(
                s,
                None,
                &opts,
                &std::env::temp_dir().join(format!("study-{s}")),
                0,
            )
        })
        .collect::<Result<_, _>>()?;
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for f in &train {
        x.extend_from_slice(&f.x);
        y.extend_from_slice(&f.y);
    }
    let (mut xt, mut yt) = (Vec::new(), Vec::new());
    for f in &test {
        xt.extend_from_slice(&f.x);
        yt.extend_from_slice(&f.y);
    }
    let mean = yt.iter().sum::<f64>() / yt.len() as f64;
    let var = yt.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / yt.len() as f64;
    let vtr = {
        let m = y.iter().sum::<f64>() / y.len() as f64;
        y.iter().map(|v| (v - m).powi(2)).sum::<f64>() / y.len() as f64
    };
    println!(
        "n={} test={} label var train {:.4} test {:.4}",
        y.len(),
        yt.len(),
        vtr,
        var
    );
    for &gs in &[0.25, 1.0, 4.0] {
        for &lam in &[1e-3, 1e-2, 1e-1, 1.0] {
            let fo = FitOptions {
                gamma_multiples: vec![gs],
                lambda: Some(lam),
                clamp: false,
                landmarks: Some(1000),
                ..FitOptions::default()
            };
            let (m, _) = KernelRidge::fit(&x, d, &y, None, &fo)?;
            let m = Arc::new(m);
            let p = m.predict_batch(&xt)?;
            let mse = p
                .iter()
                .zip(&yt)
                .map(|(a, b)| (f64::from(*a) - b).powi(2))
                .sum::<f64>()
                / yt.len() as f64;
            println!(
                "gamma x{gs:<5} lambda {lam:<6} test R2 {:.3}  rmse {:.3}",
                1.0 - mse / var,
                mse.sqrt()
            );
        }
    }
    Ok(())
}
