//! Input out of bounds is refused with a message naming the field (or flag) and the bound:
//! simulator settings, the dagger's numeric flags, labels outside [-1, 1] in a `.npy`.

use std::process::{Command, Output};

fn sudav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
        .args(args)
        .output()
        .unwrap()
}

fn refused(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "accepted:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

#[test]
fn simulator_settings_are_bounded() {
    let err = refused(&sudav(&[
        "fly",
        "--sim",
        "--expert",
        "--no-frames",
        "--trunks",
        "2000000",
    ]));
    assert!(
        err.contains("forest.trunks") && err.contains("at most 1000000"),
        "{err}"
    );
    // The most trunks allowed cannot be placed apart in the default forest: refused at once
    // (placement used to try for minutes), saying how many fit.
    let err = refused(&sudav(&[
        "fly",
        "--sim",
        "--expert",
        "--no-frames",
        "--trunks",
        "1000000",
    ]));
    assert!(
        err.contains("forest.trunks") && err.contains("at most 50 %") && err.contains("73"),
        "{err}"
    );
    let tmp = tempfile::tempdir().unwrap();
    for (json, field, bound) in [
        (r#"{"vehicle": {"dt_s": 5.0}}"#, "vehicle.dt_s", "at most 1"),
        (
            r#"{"vehicle": {"dt_s": 1e-9}}"#,
            "vehicle.dt_s",
            "more than 10000000",
        ),
        (
            r#"{"vehicle": {"dt_s": 1e-6}}"#,
            "vehicle.dt_s",
            "more than 10000000",
        ),
        (
            r#"{"forest": {"length_m": 1e9}}"#,
            "forest.length_m",
            "at most 10000",
        ),
        (
            r#"{"forest": {"trunks": 1000000000}}"#,
            "forest.trunks",
            "at most 1000000",
        ),
        (
            r#"{"forest": {"width_m": 1e9}}"#,
            "forest.width_m",
            "at most 10000",
        ),
        (
            r#"{"vehicle": {"timeout_s": 1e12}}"#,
            "vehicle.timeout_s",
            "at most 86400",
        ),
    ] {
        let path = tmp.path().join("sim.json");
        std::fs::write(&path, json).unwrap();
        let err = refused(&sudav(&[
            "fly",
            "--sim",
            "--expert",
            "--no-frames",
            "--sim-settings",
            path.to_str().unwrap(),
        ]));
        assert!(err.contains(field) && err.contains(bound), "{json}: {err}");
    }
}

#[test]
fn dagger_flags_out_of_range_are_refused_by_name() {
    for (flag, value) in [
        ("--gamma-scale", "0"),
        ("--lambda", "-1"),
        ("--hold-gain", "NaN"),
        ("--avoid-gain", "0"),
        ("--avoid-gain", "-1"),
        ("--keep-every", "0"),
        ("--train-forests", "0"),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("run");
        let err = refused(&sudav(&[
            "dagger",
            "--sim",
            flag,
            value,
            "-o",
            out.to_str().unwrap(),
        ]));
        assert!(
            err.contains(flag) && err.contains(value),
            "{flag} {value}: {err}"
        );
        assert!(!out.exists(), "nothing written for {flag} {value}");
    }
}

/// `x.npy` (three frames of four features) and `y.npy` (their `labels`) in `dir`.
fn three_frames(
    dir: &std::path::Path,
    labels: [f64; 3],
) -> (std::path::PathBuf, std::path::PathBuf) {
    let x = dir.join("x.npy");
    let y = dir.join("y.npy");
    let rows: Vec<f32> = (0..12).map(|i| i as f32 * 0.1).collect();
    sudav::npy::write(&x, &[3, 4], &rows, sudav::npy::Order::C).unwrap();
    sudav::npy::write(&y, &[3], &labels, sudav::npy::Order::C).unwrap();
    (x, y)
}

/// The error of `sudav train X --labels Y EXTRA... -o M`, which must fail.
fn train_refused(
    x: &std::path::Path,
    y: &std::path::Path,
    extra: &[&str],
    m: &std::path::Path,
) -> String {
    let (x, y, m) = (
        x.to_str().unwrap(),
        y.to_str().unwrap(),
        m.to_str().unwrap(),
    );
    let mut args = vec!["train", x, "--labels", y];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["-o", m]);
    refused(&sudav(&args))
}

#[test]
fn a_label_outside_the_yaw_range_in_a_npy_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (x, y) = three_frames(tmp.path(), [0.5, 5.0, -0.2]);
    let m = tmp.path().join("m");
    let err = train_refused(&x, &y, &[], &m);
    assert!(
        err.contains("y.npy") && err.contains("label 1: 5 is outside [-1, 1]"),
        "{err}"
    );
    assert!(!m.exists());
}

#[test]
fn a_hold_max_that_is_not_a_positive_number_is_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let (x, y) = three_frames(tmp.path(), [0.5, 0.1, -0.2]);
    let m = tmp.path().join("m");
    for value in ["0", "NaN"] {
        let err = train_refused(&x, &y, &["--hold-max", value], &m);
        assert!(
            err.contains("--hold-max") && err.contains(value),
            "{value}: {err}"
        );
        assert!(!m.exists());
    }
}
