//! `sudav compare --sim`: models side by side over the same forests, the settings warning, and a
//! missing model directory.

use std::path::{Path, PathBuf};

use crate::common::cli::{succeeded, sudav};
use crate::common::sim::{hold_policy, tiny_model, TempDir};
use sudav::sim::SimSettings;

/// Short forests (20 m) so that a tiny model flies them in a few seconds.
const SHORT: &str = r#"{"forest": {"length_m": 20.0, "trunks": 100}}"#;

fn short_settings(dir: &Path) -> (PathBuf, SimSettings) {
    let path = dir.join("sim.json");
    std::fs::write(&path, SHORT).unwrap();
    (path, serde_json::from_str(SHORT).unwrap())
}

/// Saves `policy` in `dir` with `trained_in` as the simulator settings of its training.
fn save_trained_in(
    mut policy: sudav::policy::ComposedPolicy,
    trained_in: Option<&SimSettings>,
    dir: &Path,
) {
    if let Some(s) = trained_in {
        sudav::app::policy_fit::set_sim_settings(&mut policy, s).unwrap();
    }
    policy.save(dir).unwrap();
}

fn json_of(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn each_model_gets_the_numbers_fly_gives_it_and_only_a_mismatch_warns() {
    let tmp = TempDir::new("compare");
    let (settings_file, settings) = short_settings(&tmp.0);
    let mut other = settings.clone();
    other.forest.trunks = 50;
    let (a, b) = (tmp.0.join("a"), tmp.0.join("b"));
    save_trained_in(
        sudav::policy::ComposedPolicy {
            avoid: std::sync::Arc::new(tiny_model()),
            gate: None,
            hold: None,
            joint: None,
            avoid_gain: 1.0,
        },
        Some(&settings),
        &a,
    );
    save_trained_in(hold_policy(), Some(&other), &b);

    let out = sudav()
        .args([
            "compare",
            "--sim",
            "--seed",
            "7",
            "--forests",
            "2",
            "--json",
        ])
        .arg("--sim-settings")
        .arg(&settings_file)
        .arg("--model")
        .arg(&a)
        .arg("--model")
        .arg(&b)
        .output()
        .unwrap();
    let compared = json_of(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let warnings: Vec<&str> = stderr.lines().filter(|l| l.contains("warning")).collect();
    assert_eq!(warnings.len(), 1, "{stderr}");
    assert!(warnings[0].contains(&b.display().to_string()), "{stderr}");
    assert!(
        warnings[0].contains("forest.trunks trained 50 flown 100"),
        "{stderr}"
    );
    let models = compared["models"].as_array().unwrap();
    assert_eq!(models.len(), 2);
    assert_eq!(models[0]["training_settings"], "match");
    assert_eq!(models[1]["training_settings"], "differ");
    assert_eq!(models[1]["settings_differ"][0]["field"], "forest.trunks");

    for (dir, compared) in [(&a, &models[0]), (&b, &models[1])] {
        let flown = json_of(
            &sudav()
                .args(["fly", "--sim", "--seed", "7", "--forests", "2", "--json"])
                .arg("--sim-settings")
                .arg(&settings_file)
                .arg("--model")
                .arg(dir)
                .output()
                .unwrap(),
        );
        assert_eq!(compared["model"], dir.display().to_string());
        for key in [
            "forests",
            "successes",
            "success_rate",
            "mean_distance_m",
            "collisions",
            "left_forest",
            "timeouts",
            "min_clearance_m",
            "frames",
        ] {
            assert_eq!(compared[key], flown[key], "{key} of {}", dir.display());
        }
    }
}

#[test]
fn a_model_without_training_settings_gets_a_note_not_a_warning() {
    let tmp = TempDir::new("compare-unknown");
    let (settings_file, _) = short_settings(&tmp.0);
    let a = tmp.0.join("a");
    save_trained_in(hold_policy(), None, &a);
    let out = sudav()
        .args(["compare", "--sim", "--forests", "1", "--json"])
        .arg("--sim-settings")
        .arg(&settings_file)
        .arg("--model")
        .arg(&a)
        .output()
        .unwrap();
    let compared = json_of(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("warning"), "{stderr}");
    assert!(stderr.contains("cannot tell"), "{stderr}");
    assert_eq!(compared["models"][0]["training_settings"], "unknown");
}

#[test]
fn a_missing_model_directory_is_named_before_anything_flies() {
    let tmp = TempDir::new("compare-missing");
    let (settings_file, settings) = short_settings(&tmp.0);
    let a = tmp.0.join("a");
    save_trained_in(hold_policy(), Some(&settings), &a);
    let missing = tmp.0.join("no-such-model");
    let out = sudav()
        .args(["compare", "--sim", "--forests", "1"])
        .arg("--sim-settings")
        .arg(&settings_file)
        .arg("--model")
        .arg(&a)
        .arg("--model")
        .arg(&missing)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        out.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&missing.display().to_string()), "{stderr}");
    assert!(stderr.contains("no such directory"), "{stderr}");
}

#[test]
fn a_model_trained_on_simulator_sessions_is_checked_against_their_settings() {
    let tmp = TempDir::new("compare-train");
    let (settings_file, _) = short_settings(&tmp.0);
    let flights = tmp.0.join("flights");
    succeeded(
        sudav()
            .args(["fly", "--sim", "--expert", "--seed", "4", "-o"])
            .arg(&flights)
            .arg("--sim-settings")
            .arg(&settings_file)
            .output()
            .unwrap(),
    );
    let model = tmp.0.join("model");
    succeeded(
        sudav()
            .arg("train")
            .arg(flights.join("forest-000004"))
            .arg("-o")
            .arg(&model)
            .output()
            .unwrap(),
    );
    let compare = |extra: &[&str]| {
        let out = sudav()
            .args([
                "compare",
                "--sim",
                "--seed",
                "4",
                "--forests",
                "1",
                "--json",
            ])
            .arg("--sim-settings")
            .arg(&settings_file)
            .arg("--model")
            .arg(&model)
            .args(extra)
            .output()
            .unwrap();
        let v = json_of(&out);
        (v, String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let (same, stderr) = compare(&[]);
    assert_eq!(same["models"][0]["training_settings"], "match", "{stderr}");
    assert!(!stderr.contains("warning"), "{stderr}");
    let (faster, stderr) = compare(&["--speed", "2.5"]);
    assert_eq!(faster["models"][0]["training_settings"], "differ");
    assert!(
        stderr.contains("vehicle.speed_mps trained 1.5 flown 2.5"),
        "{stderr}"
    );
}

#[test]
fn train_records_the_settings_of_its_simulator_sessions_so_compare_needs_no_sessions() {
    let tmp = TempDir::new("train-settings");
    let (settings_file, settings) = short_settings(&tmp.0);
    let sessions = tmp.0.join("flights");
    succeeded(
        sudav()
            .args(["fly", "--sim", "--expert", "--forests", "2", "--seed", "3"])
            .arg("--sim-settings")
            .arg(&settings_file)
            .arg("-o")
            .arg(&sessions)
            .output()
            .unwrap(),
    );
    let model = tmp.0.join("model");
    let train = |inputs: &[PathBuf], out: &Path| {
        succeeded(
            sudav()
                .args(["train", "--landmarks", "30"])
                .args(inputs)
                .arg("-o")
                .arg(out)
                .output()
                .unwrap(),
        )
    };
    let flights = [
        sessions.join("forest-000003"),
        sessions.join("forest-000004"),
    ];
    train(&flights, &model);
    let recorded = |dir: &Path| {
        sudav::policy::ComposedPolicy::load(dir)
            .unwrap()
            .avoid
            .provenance
            .sim_settings
            .clone()
    };
    assert_eq!(
        recorded(&model),
        Some(serde_json::to_value(&settings).unwrap())
    );

    // Another session flown in other settings: a model of both records none of them.
    let other = tmp.0.join("other");
    succeeded(
        sudav()
            .args(["fly", "--sim", "--expert", "--forests", "1", "--seed", "5"])
            .arg("-o")
            .arg(&other)
            .output()
            .unwrap(),
    );
    let mixed = tmp.0.join("mixed");
    train(&[flights[0].clone(), other.join("forest-000005")], &mixed);
    assert_eq!(recorded(&mixed), None);

    // With the sessions gone, compare still knows what the first model was trained in.
    std::fs::remove_dir_all(&sessions).unwrap();
    let out = sudav()
        .args(["compare", "--sim", "--forests", "1", "--json"])
        .arg("--sim-settings")
        .arg(&settings_file)
        .arg("--model")
        .arg(&model)
        .output()
        .unwrap();
    let compared = json_of(&out);
    assert_eq!(
        compared["models"][0]["training_settings"], "match",
        "{compared}"
    );
}
