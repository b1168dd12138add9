//! End-to-end tests of `sudav fly --sim --expert`: JSON totals, sessions and plots on disk.

use std::process::Command;

use sudav::session::Session;

fn sudav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
}

fn short_forest_settings(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("sim.json");
    std::fs::write(&path, r#"{"forest": {"length_m": 20.0, "trunks": 100}}"#).unwrap();
    path
}

#[test]
fn json_totals_have_the_documented_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let settings = short_forest_settings(tmp.path());
    let out = sudav()
        .args([
            "fly",
            "--sim",
            "--expert",
            "--seed",
            "5",
            "--forests",
            "3",
            "--json",
            "--sim-settings",
        ])
        .arg(&settings)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["forests"], 3);
    assert_eq!(v["success_rate"], 1.0);
    assert_eq!(v["collisions"], 0);
    assert!(v["mean_distance_m"].as_f64().unwrap() >= 18.0);
    let flights = v["flights"].as_array().unwrap();
    let seeds: Vec<u64> = flights
        .iter()
        .map(|f| f["seed"].as_u64().unwrap())
        .collect();
    assert_eq!(seeds, [5, 6, 7]);
}

#[test]
fn output_dir_holds_a_session_and_a_plot_per_forest() {
    let tmp = tempfile::tempdir().unwrap();
    let settings = short_forest_settings(tmp.path());
    let dir = tmp.path().join("out");
    let run = |extra: &[&str]| {
        sudav()
            .args([
                "fly",
                "--sim",
                "--expert",
                "--seed",
                "1",
                "--forests",
                "2",
                "-o",
            ])
            .arg(&dir)
            .arg("--sim-settings")
            .arg(&settings)
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for seed in [1, 2] {
        let sub = dir.join(format!("forest-{seed:06}"));
        assert!(sub.join("plot.png").is_file() && sub.join("plot.svg").is_file());
        let metrics: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(sub.join("metrics.json")).unwrap())
                .unwrap();
        assert_eq!(metrics["success"], true);
        let frames = metrics["frames"].as_u64().unwrap() as usize;
        let session = Session::open(&sub).unwrap();
        assert!(session.warnings.is_empty(), "{:?}", session.warnings);
        assert_eq!(session.meta.seed, Some(seed));
        assert_eq!(session.frame_count(), frames);
        assert_eq!(session.labels().len(), frames);
    }
    // A second run does not silently replace the sessions (the refusal names the flag);
    // --overwrite does, clearing what the old session held (a stale feature cache) and
    // keeping the user's own files.
    let refused = run(&[]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(
        err.contains("already holds a session") && err.contains("--overwrite"),
        "{err}"
    );
    let sub = dir.join(format!("forest-{:06}", 1));
    std::fs::create_dir_all(sub.join("features")).unwrap();
    std::fs::write(sub.join("features").join("0123.npy"), b"stale").unwrap();
    std::fs::write(sub.join("notes.txt"), b"mine").unwrap();
    assert!(run(&["--overwrite"]).status.success());
    assert!(!sub.join("features").exists(), "the old cache is gone");
    assert_eq!(std::fs::read(sub.join("notes.txt")).unwrap(), b"mine");
}

#[test]
fn bad_settings_file_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("bad.json");
    std::fs::write(&path, "{\"forest\": {\"trunks\": \"many\"}}").unwrap();
    let out = sudav()
        .args(["fly", "--sim", "--expert", "--sim-settings"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("error: ") && err.contains("bad.json:1"),
        "{err}"
    );
    let out = sudav().args(["fly", "--expert"]).output().unwrap();
    assert!(!out.status.success());
}

/// The `points` of the polyline of class `class` in `svg`.
fn polyline_points(svg: &str, class: &str) -> Option<String> {
    let at = svg.find(&format!("class=\"{class}\" points=\""))?;
    let rest = &svg[at..];
    let start = rest.find("points=\"")? + "points=\"".len();
    let end = start + rest[start..].find('"')?;
    Some(rest[start..end].to_string())
}

#[test]
fn a_model_flights_svg_plot_shows_the_expert_flying_the_same_forest() {
    let tmp = tempfile::tempdir().unwrap();
    let settings = short_forest_settings(tmp.path());
    let model = tmp.path().join("model");
    crate::common::sim::tiny_model().save(&model).unwrap();
    let fly = |policy: &[&str], out: &std::path::Path| {
        let o = sudav()
            .args(["fly", "--sim", "--seed", "3", "-o"])
            .arg(out)
            .arg("--sim-settings")
            .arg(&settings)
            .args(policy)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(out.join("forest-000003").join("plot.svg")).unwrap()
    };
    let model_arg = model.display().to_string();
    let by_model = fly(&["--model", &model_arg], &tmp.path().join("m"));
    let by_expert = fly(&["--expert"], &tmp.path().join("e"));
    // The expert flown for the model's plot is the expert's own flight, point for point.
    let expert_in_model_plot = polyline_points(&by_model, "path expert").expect("expert path");
    assert_eq!(
        Some(expert_in_model_plot),
        polyline_points(&by_expert, "path flown")
    );
    assert!(polyline_points(&by_model, "path flown").is_some());
    // The expert's own plot draws its path once; the legend says whose each line is.
    assert!(polyline_points(&by_expert, "path expert").is_none());
    assert!(by_model.contains(">model path</text>") && by_model.contains(">expert path</text>"));
    assert!(
        by_model.contains(&format!("flown by model {model_arg}")),
        "{by_model}"
    );
    assert!(by_expert.contains("flown by the expert"));
    // A 20 m forest gets a 2 m scale bar (its pixel length: the unit tests of sim::plot).
    assert!(by_model.contains("data-metres=\"2\""), "{by_model}");
    assert!(by_model.contains(">2 m</text>"));
}
