//! The kernel ridge model against independent truth: scikit-learn's `KernelRidge` predictions
//! (tests/data/make_krr_reference.py) and brute-force leave-one-out refits.

use std::path::PathBuf;

use sudav::model::kernel::Rows;
use sudav::model::{loo, FitOptions, KernelRidge};
use sudav::npy::{read_matrix_f32, read_vector_f64};

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn params(name: &str) -> (f64, f64) {
    let text = std::fs::read_to_string(data(&format!("krr_{name}_params.json"))).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    (v["gamma"].as_f64().unwrap(), v["alpha"].as_f64().unwrap())
}

fn max_rel_err(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / scale.max(1e-300))
        .fold(0.0, f64::max)
}

fn check_case(name: &str) {
    let (gamma, alpha) = params(name);
    let (x, d) = read_matrix_f32(&data(&format!("krr_{name}_x_train.npy"))).unwrap();
    let y = read_vector_f64(&data(&format!("krr_{name}_y.npy"))).unwrap();
    let (xt, dt) = read_matrix_f32(&data(&format!("krr_{name}_x_test.npy"))).unwrap();
    let want = read_vector_f64(&data(&format!("krr_{name}_pred.npy"))).unwrap();
    assert_eq!(d, dt);
    for threads in [1, 0] {
        let opts = FitOptions {
            threads,
            ..FitOptions::exact(gamma, alpha)
        };
        let (model, report) = KernelRidge::fit(&x, d, &y, None, &opts).unwrap();
        assert_eq!(report.lambda, alpha);
        let got = model.raw_batch(&xt).unwrap();
        let err = max_rel_err(&got, &want);
        eprintln!("{name}: threads {threads}: max relative error vs scikit-learn {err:e}");
        assert!(err < 1e-6, "{name}: {err:e}");
        // predict_one (support rows in f16, see model::half_rows) agrees to half precision
        let mut ws = model.workspace();
        for (i, row) in xt.chunks_exact(d).enumerate().take(10) {
            let one = f64::from(model.predict_one(row, &mut ws));
            assert!(
                (one - want[i]).abs() < 3e-4,
                "{name} predict_one {i}: {one} vs {}",
                want[i]
            );
        }
    }
}

#[test]
fn exact_mode_matches_sklearn_small() {
    check_case("small");
}

#[test]
fn exact_mode_matches_sklearn_wide() {
    check_case("wide");
}

/// Brute force: for each i refit on the other n-1 frames and predict frame i.
fn brute_loo(x: &[f32], d: usize, y: &[f64], w: &[f64], gamma: f64, lambda: f64) -> f64 {
    let n = y.len();
    let mut se = 0.0;
    for i in 0..n {
        let xi: Vec<f32> = (0..n)
            .filter(|&j| j != i)
            .flat_map(|j| x[j * d..(j + 1) * d].to_vec())
            .collect();
        let yi: Vec<f64> = (0..n).filter(|&j| j != i).map(|j| y[j]).collect();
        let wi: Vec<f64> = (0..n).filter(|&j| j != i).map(|j| w[j]).collect();
        let opts = FitOptions {
            threads: 1,
            ..FitOptions::exact(gamma, lambda)
        };
        let (m, _) = KernelRidge::fit(&xi, d, &yi, Some(&wi), &opts).unwrap();
        let p = m.raw_batch(&x[i * d..(i + 1) * d]).unwrap()[0];
        se += w[i] * (p - y[i]).powi(2);
    }
    (se / w.iter().sum::<f64>()).sqrt()
}

#[test]
fn loo_shortcut_equals_brute_force_refits() {
    let (x, d) = read_matrix_f32(&data("krr_small_x_train.npy")).unwrap();
    let y = read_vector_f64(&data("krr_small_y.npy")).unwrap();
    let n = 40;
    let (x, y) = (&x[..n * d], &y[..n]);
    let weights: Vec<f64> = (0..n).map(|i| 0.5 + (i % 3) as f64).collect();
    let rows = Rows::from_f32(x, d);
    let lambdas = [1e-3, 0.1, 1.0];
    for w in [vec![1.0; n], weights] {
        let curve = loo::loo_curve(&rows, 0.02, &lambdas, &w, y, faer::Par::Seq).unwrap();
        for p in &curve {
            let brute = brute_loo(x, d, y, &w, 0.02, p.lambda);
            eprintln!("lambda {}: shortcut {} brute {}", p.lambda, p.rmse, brute);
            assert!(
                (p.rmse - brute).abs() < 1e-8 * brute.max(1e-3),
                "{} vs {brute}",
                p.rmse
            );
        }
    }
}

#[test]
fn default_fit_picks_a_sensible_lambda_and_generalises() {
    let (x, d) = read_matrix_f32(&data("krr_wide_x_train.npy")).unwrap();
    let y = read_vector_f64(&data("krr_wide_y.npy")).unwrap();
    let (xt, _) = read_matrix_f32(&data("krr_wide_x_test.npy")).unwrap();
    // Labels with noise of sd ~0.17 (a deterministic pseudo-random sequence): the LOO choice
    // must then regularise (lambda inside the grid) and its error stay near the noise level.
    let y: Vec<f64> = y
        .iter()
        .enumerate()
        .map(|(i, v)| v + 0.3 * (((i * 7919) % 101) as f64 / 100.0 - 0.5))
        .collect();
    let opts = FitOptions {
        gamma_multiples: vec![0.5, 1.0, 2.0],
        ..FitOptions::default()
    };
    let (model, report) = KernelRidge::fit(&x, d, &y, None, &opts).unwrap();
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let sd = (y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / y.len() as f64).sqrt();
    let loo = report.loo_rmse.unwrap();
    eprintln!(
        "default fit: gamma {:e} ({}), lambda {:e}, LOO RMSE {loo:.4} (label sd {sd:.4}), grid {} points",
        report.gamma,
        report.gamma_source,
        report.lambda,
        report.loo_table.len()
    );
    for p in report.loo_table.iter().filter(|p| p.gamma == report.gamma) {
        eprintln!("  lambda {:9.3e}  LOO {:.4}", p.lambda, p.rmse);
    }
    assert!(
        loo < 0.8 * sd,
        "LOO {loo} not better than predicting the mean ({sd})"
    );
    assert!(
        loo > 0.1,
        "LOO {loo} below the label noise: not a leave-one-out error"
    );
    let best = report
        .loo_table
        .iter()
        .map(|p| p.rmse)
        .fold(f64::INFINITY, f64::min);
    assert_eq!(best, loo, "the chosen point is the LOO minimum");
    assert_eq!(report.loo_table.len(), 3 * loo::default_lambda_grid().len());
    let p = model.predict_batch(&xt).unwrap();
    assert!(p.iter().all(|v| (-1.0..=1.0).contains(v)));
}
