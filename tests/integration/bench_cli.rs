//! `sudav bench`: counted runs, the hyperfine-style table and the JSON figures.

use crate::common::cli::{succeeded, sudav};

#[test]
fn json_figures_are_summaries_over_the_counted_runs() {
    let out = succeeded(
        sudav()
            .args([
                "bench",
                "--sections",
                "render",
                "--runs",
                "3",
                "--warmup",
                "1",
                "--json",
            ])
            .output()
            .unwrap(),
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let fps = &json["render_fps"];
    assert_eq!(fps["runs"], 3, "{json}");
    assert_eq!(fps["unit"], "frames/s");
    let get = |k: &str| fps[k].as_f64().unwrap_or_else(|| panic!("{k} in {fps}"));
    let (mean, sd, min, max) = (get("mean"), get("stddev"), get("min"), get("max"));
    assert!(min > 0.0 && min <= mean && mean <= max, "{fps}");
    // The sample standard deviation of three values in [min, max] is at most
    // (max - min) * sqrt(3 / 8), below the range.
    assert!(sd >= 0.0 && sd <= max - min, "{fps}");
    assert!(
        json.get("features_ms").is_none(),
        "only the render section ran: {json}"
    );
}

#[test]
fn table_shows_mean_sigma_and_range_with_the_run_count() {
    let out = succeeded(
        sudav()
            .args([
                "bench",
                "--sections",
                "render",
                "--runs",
                "2",
                "--warmup",
                "0",
            ])
            .output()
            .unwrap(),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("[render_fps]"), "{text}");
    assert!(text.contains("Rate (mean ± σ):"), "{text}");
    let range = text
        .lines()
        .find(|l| l.contains("Range (min … max):"))
        .unwrap_or_else(|| panic!("no range line in {text}"));
    assert!(range.trim_end().ends_with("2 runs"), "{range}");
}

#[test]
fn zero_runs_is_refused() {
    let out = sudav()
        .args(["bench", "--sections", "render", "--runs", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--runs"), "{err}");
}
