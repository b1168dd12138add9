//! Update against refit, Nystroem with M = n against the exact fit, model files, bad input.

use sudav::features::FeatureSpec;
use sudav::model::bench::synthetic;
use sudav::model::{nystroem, FitOptions, KernelRidge, Model};

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / scale)
        .fold(0.0, f64::max)
}

#[test]
fn update_equals_refit_with_the_same_values() {
    let d = 40;
    let (x, y) = synthetic(260, d, 7);
    let (n, m) = (200, 60);
    let w: Vec<f64> = (0..n + m).map(|i| 1.0 + (i % 4) as f64 * 0.5).collect();
    let (mut model, rep) = KernelRidge::fit(
        &x[..n * d],
        d,
        &y[..n],
        Some(&w[..n]),
        &FitOptions::default(),
    )
    .unwrap();
    model
        .update(&x[n * d..(n + m) * d], &y[n..n + m], Some(&w[n..]))
        .unwrap();
    let refit_opts = FitOptions {
        gamma: Some(rep.gamma),
        lambda: Some(rep.lambda),
        scaler: model.scaler().cloned(),
        ..FitOptions::default()
    };
    let (refit, _) = KernelRidge::fit(&x, d, &y, Some(&w), &refit_opts).unwrap();
    let (xt, _) = synthetic(50, d, 99);
    let (a, b) = (model.raw_batch(&xt).unwrap(), refit.raw_batch(&xt).unwrap());
    let err = rel(&a, &b);
    eprintln!("update vs refit: max relative difference {err:e}");
    assert!(err < 1e-8, "{err:e}");
    assert!(rel(model.alpha(), refit.alpha()) < 1e-7);
    assert_eq!(model.n_support(), n + m);
    assert!((model.label_mean() - refit.label_mean()).abs() < 1e-14);
}

#[test]
fn nystroem_with_all_frames_equals_exact() {
    let d = 30;
    let (x, y) = synthetic(150, d, 3);
    let opts = FitOptions {
        gamma: Some(0.01),
        lambda: Some(0.05),
        ..FitOptions::default()
    };
    let (exact, _) = KernelRidge::fit(&x, d, &y, None, &opts).unwrap();
    let w = vec![1.0; y.len()];
    let (ny, rep) =
        nystroem::fit(&x, d, &y, &w, &opts, y.len(), std::time::Instant::now()).unwrap();
    assert_eq!(rep.landmarks, Some(150));
    let (xt, _) = synthetic(40, d, 5);
    let err = rel(&ny.raw_batch(&xt).unwrap(), &exact.raw_batch(&xt).unwrap());
    eprintln!("nystroem M = n vs exact: {err:e}");
    assert!(err < 1e-6, "{err:e}");
    // and fewer landmarks approximate it
    let (ny50, _) = KernelRidge::fit(
        &x,
        d,
        &y,
        None,
        &FitOptions {
            landmarks: Some(100),
            ..opts.clone()
        },
    )
    .unwrap();
    assert_eq!(ny50.n_support(), 100);
    assert!(!ny50.is_exact());
    let err = rel(
        &ny50.raw_batch(&xt).unwrap(),
        &exact.raw_batch(&xt).unwrap(),
    );
    assert!(err < 0.2, "{err}");
}

#[test]
fn fitting_two_targets_at_once_equals_fitting_each() {
    let d = 30;
    let (x, y) = synthetic(600, d, 13);
    // A second target that is not a multiple of the first.
    let y2: Vec<f64> = y
        .iter()
        .enumerate()
        .map(|(i, v)| v.sin() + (i % 5) as f64 * 0.1)
        .collect();
    let w: Vec<f64> = (0..y.len()).map(|i| 1.0 + (i % 3) as f64 * 0.5).collect();
    let (xt, _) = synthetic(40, d, 17);
    // Nystroem (shared kernel blocks) with the median gamma, and the exact fit (in turn).
    for landmarks in [Some(150), None] {
        let opts = FitOptions {
            lambda: Some(0.05),
            landmarks,
            ..FitOptions::default()
        };
        let both = KernelRidge::fit_targets(&x, d, &[&y, &y2], Some(&w), &opts).unwrap();
        assert_eq!(both.len(), 2);
        for ((model, _), target) in both.iter().zip([&y, &y2]) {
            let (alone, _) = KernelRidge::fit(&x, d, target, Some(&w), &opts).unwrap();
            assert_eq!(model.gamma(), alone.gamma());
            let err = rel(
                &model.raw_batch(&xt).unwrap(),
                &alone.raw_batch(&xt).unwrap(),
            );
            assert!(err < 1e-9, "{landmarks:?}: {err:e}");
        }
        let (a, b) = (&both[0].0, &both[1].0);
        assert!(a.shares_support(b) || landmarks.is_none());
        assert!(rel(&a.raw_batch(&xt).unwrap(), &b.raw_batch(&xt).unwrap()) > 0.01);
    }
    // Targets of different lengths are refused.
    let e = KernelRidge::fit_targets(&x, d, &[&y, &y2[..10]], None, &FitOptions::default());
    assert!(e.is_err());
}

#[test]
fn save_load_round_trip_and_checks() {
    let spec = FeatureSpec {
        grid: 1,
        tensor_bins: 1,
        laws: false,
        radon_angles: 2,
        radon_bins: 2,
        ..FeatureSpec::default()
    };
    let d = spec.len();
    assert_eq!(d, 5);
    let (x, y) = synthetic(50, d, 11);
    let opts = FitOptions {
        spec: Some(spec.clone()),
        ..FitOptions::default()
    };
    let (mut model, _) = KernelRidge::fit(&x, d, &y, None, &opts).unwrap();
    model.provenance.sessions = vec!["a".into(), "b".into()];
    model.provenance.dagger_iteration = Some(2);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m");
    model.save(&path).unwrap();
    let back = Model::load(&path).unwrap();
    let (xt, _) = synthetic(10, d, 12);
    assert_eq!(
        model.predict_batch(&xt).unwrap(),
        back.predict_batch(&xt).unwrap()
    );
    assert_eq!(back.provenance.dagger_iteration, Some(2));
    assert!(back.check_spec(&spec).is_ok());
    assert!(back.check_spec(&FeatureSpec::default()).is_err());
    let names: Vec<String> = std::fs::read_dir(&path)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
    // an updated, reloaded model still updates
    let mut back = back;
    back.update(&xt, &[0.1; 10], None).unwrap();
    // wrong version and wrong shape are refused
    let json = std::fs::read_to_string(path.join("model.json")).unwrap();
    // The error of loading the model with `from` replaced by `to` in `text` (its model.json).
    let load_edited = |text: &str, from: &str, to: &str| {
        std::fs::write(path.join("model.json"), text.replace(from, to)).unwrap();
        Model::load(&path).unwrap_err().to_string()
    };
    let e = load_edited(&json, "sudav-model/1", "sudav-model/9");
    assert!(e.contains("sudav-model/9"), "{e}");
    let e = load_edited(&json, "\"n_support\": 50", "\"n_support\": 49");
    assert!(e.contains("shape"), "{e}");
    // model.json is the regressor's alone: a field about flying is not one of its own.
    let e = load_edited(
        &json,
        "\"dagger_iteration\": 2",
        "\"dagger_iteration\": 2, \"gate_power\": 3.0",
    );
    assert!(e.contains("gate_power") && e.contains("model.json"), "{e}");
}

#[test]
fn bad_input_gets_clear_errors() {
    let d = 4;
    let (mut x, y) = synthetic(20, d, 1);
    let o = FitOptions::default();
    let e = KernelRidge::fit(&x[..d], d, &y[..1], None, &o)
        .unwrap_err()
        .to_string();
    assert!(e.contains("need at least 2"), "{e}");
    let mut yb = y.clone();
    yb[3] = f64::NAN;
    let e = KernelRidge::fit(&x, d, &yb, None, &o)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 3"), "{e}");
    x[9] = f32::INFINITY;
    let e = KernelRidge::fit(&x, d, &y, None, &o)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 2 feature 1"), "{e}");
    x[9] = 0.0;
    let e = KernelRidge::fit(
        &x,
        d,
        &y,
        None,
        &FitOptions {
            spec: Some(FeatureSpec::default()),
            ..o.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("feature spec"), "{e}");
    let e = KernelRidge::fit(
        &x,
        d,
        &y,
        None,
        &FitOptions {
            memory_available: Some(1000),
            ..o.clone()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("--landmarks"), "{e}");
    let e = KernelRidge::fit(&x, d, &y, Some(&[0.0; 20]), &o)
        .unwrap_err()
        .to_string();
    assert!(e.contains("weight of frame 0"), "{e}");
    // a singular system (duplicate frames, lambda 0) raises lambda instead of returning NaN
    let dup: Vec<f32> = x[..5 * d].iter().chain(&x[..5 * d]).copied().collect();
    let yd: Vec<f64> = y[..5].iter().chain(&y[..5]).copied().collect();
    let (m, rep) = KernelRidge::fit(&dup, d, &yd, None, &FitOptions::exact(0.1, 0.0)).unwrap();
    assert!(rep.lambda > 0.0 && rep.lambda_requested == 0.0, "{rep:?}");
    assert!(m.raw_batch(&x).unwrap().iter().all(|v| v.is_finite()));
    // so does a singular Nystroem system (duplicate landmarks), by the same recovery
    let o = FitOptions {
        landmarks: Some(8),
        ..FitOptions::exact(0.1, 0.0)
    };
    let (mn, rep) = KernelRidge::fit(&dup, d, &yd, None, &o).unwrap();
    assert!(rep.lambda > 0.0 && rep.lambda_requested == 0.0, "{rep:?}");
    assert!(mn.raw_batch(&x).unwrap().iter().all(|v| v.is_finite()));
    // predict_one on wrong-length or non-finite features steers straight, try_ says why
    let mut ws = m.workspace();
    assert_eq!(m.predict_one(&[1.0; 3], &mut ws), 0.0);
    assert!(m.try_predict_one(&[f32::NAN; 4], &mut ws).is_err());
}
