//! End-to-end test of `sudav dagger --sim --oracle-fit parts` on short forests: the JSON report,
//! the gated models on disk (policy.json beside the avoidance and gate models), sessions, plots
//! and `--resume`.

use std::path::Path;
use std::process::Command;

use sudav::policy::{ComposedPolicy, ModelPolicy};
use sudav::session::Session;

fn sudav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
}

fn report(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn check_iterations(v: &serde_json::Value, n: usize) {
    let its = v["iterations"].as_array().unwrap();
    assert_eq!(its.len(), n, "{v}");
    let mut frames = 0;
    for (i, it) in its.iter().enumerate() {
        assert_eq!(it["iteration"].as_u64(), Some(i as u64));
        for key in ["success_rate", "mean_distance_m", "seconds"] {
            assert!(it[key].as_f64().is_some(), "{key} in {it}");
        }
        assert!(it.get("loo_error").is_some(), "{it}");
        // Frames aggregate: never fewer than the iteration before.
        let f = it["frames"].as_u64().unwrap();
        assert!(f > frames, "{it}");
        frames = f;
        let rate = it["success_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate));
    }
}

fn gated_model(dir: &Path) -> ComposedPolicy {
    let policy = ComposedPolicy::load(dir).unwrap();
    let gate = policy
        .gate
        .clone()
        .expect("a gated policy has a gate model");
    assert!(dir.join("policy.json").is_file());
    assert!(dir.join("avoid").join("model.json").is_file());
    assert!(dir.join("gate").join("model.json").is_file());
    assert!(
        gate.model.shares_support(&policy.avoid),
        "the gate shares the landmarks"
    );
    assert_eq!(policy.hold.map(|h| h.gain_per_rad), Some(2.0));
    policy
}

#[test]
fn dagger_runs_resumes_and_saves_gated_models() {
    let tmp = tempfile::tempdir().unwrap();
    let settings = tmp.path().join("sim.json");
    std::fs::write(
        &settings,
        r#"{"forest": {"length_m": 22.0, "trunks": 110}}"#,
    )
    .unwrap();
    let out_dir = tmp.path().join("run");
    let common = [
        "--train-forests",
        "2",
        "--eval-forests",
        "2",
        "--validation-forests",
        "2",
        "--playoff-forests",
        "2",
        "--landmarks",
        "60",
    ];
    let out = sudav()
        .args([
            "dagger",
            "--sim",
            "--iterations",
            "1",
            "--json",
            "--keep-frames",
            "--oracle-fit",
            "parts",
        ])
        .args(common)
        .arg("--sim-settings")
        .arg(&settings)
        .arg("-o")
        .arg(&out_dir)
        .output()
        .unwrap();
    let v = report(&out);
    check_iterations(&v, 2);
    let on_disk: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap())
            .unwrap();
    assert_eq!(on_disk["iterations"], v["iterations"]);
    assert!(out_dir.join("learning-curve.svg").is_file());
    // The delivered model is the iteration the validation forests chose, copied whole: of the
    // iterations within one (Agresti-Coull) standard error of the best rate, the one with the
    // most successes over the validation and playoff forests (the later on equal counts), the
    // only one when no other ties.
    let chosen = v["chosen"]["iteration"].as_u64().unwrap() as usize;
    let rows = v["iterations"].as_array().unwrap();
    let rates: Vec<f64> = rows
        .iter()
        .map(|r| r["validation_success_rate"].as_f64().unwrap())
        .collect();
    let best = rates.iter().copied().fold(f64::MIN, f64::max);
    let n = v["validation_forests"].as_f64().unwrap();
    let p = (best * n + 2.0) / (n + 4.0);
    let se = (p * (1.0 - p) / (n + 4.0)).sqrt();
    let tied: Vec<usize> = (0..rates.len())
        .filter(|&k| rates[k] >= best - se - 1e-9)
        .collect();
    let want = if tied.len() > 1 {
        let wins = |k: usize| {
            let playoff = &rows[k]["playoff"];
            assert_eq!(playoff["forests"], 2, "iteration {k} tied: {v}");
            (rates[k] * n + playoff["success_rate"].as_f64().unwrap() * 2.0).round() as u64
        };
        let most = tied.iter().map(|&k| wins(k)).max().unwrap();
        *tied.iter().rev().find(|&&k| wins(k) == most).unwrap()
    } else {
        tied[0]
    };
    assert_eq!(chosen, want, "{v}");
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(
            row["playoff"].is_null(),
            tied.len() < 2 || !tied.contains(&k),
            "{v}"
        );
    }
    assert_eq!(
        std::fs::read(out_dir.join("model/avoid/alpha.npy")).unwrap(),
        std::fs::read(out_dir.join(format!("iter-{chosen}/model/avoid/alpha.npy"))).unwrap()
    );
    assert!(out_dir.join("paths").join("forest-1000000.png").is_file());
    let svg = std::fs::read_to_string(out_dir.join("paths").join("forest-1000000.svg")).unwrap();
    assert!(svg.contains("class=\"path expert\"") && svg.contains("class=\"scale-bar\""));
    // Iteration 1's training flights were flown by iteration 0's model and relabelled by the
    // expert: every frame has a label.
    let s = Session::open(out_dir.join("iter-1").join("train-0")).unwrap();
    assert!(s.frame_count() > 0);
    assert_eq!(s.labels().len(), s.frame_count());
    // --keep-frames keeps every frame as a PNG, and the features stored beside them (what a
    // resume reads) are those of the PNGs, every 3rd frame.
    assert!(s.has_frames() && s.frame_path(s.frame_count() - 1).is_file());
    let stored = s.stored_features().unwrap().unwrap();
    let want: Vec<usize> = (0..s.frame_count()).step_by(3).collect();
    assert_eq!(stored.frames, want);
    let mut ws = sudav::features::Workspace::new(&stored.spec).unwrap();
    let mut row = vec![0.0; stored.spec.len()];
    for &i in &[0, want[want.len() / 2], *want.last().unwrap()] {
        ws.extract(&s.load_frame(i).unwrap(), &mut row).unwrap();
        assert_eq!(stored.row(i).unwrap(), &row[..], "frame {i}");
    }
    let model = gated_model(&out_dir.join("iter-1").join("model"));
    // It records the simulator settings it was trained in (what `sudav compare` checks).
    let trained_in = model.avoid.provenance.sim_settings.as_ref().unwrap();
    assert_eq!(trained_in["forest"]["length_m"], 22.0);
    assert_eq!(trained_in["forest"]["trunks"], 110);

    // The gate matters: the command flown is the avoidance plus the gated hold, and with the
    // shared kernel distances it equals the gate model's own full prediction.
    let spec = model.spec().unwrap().clone();
    let mut policy = ModelPolicy::new(model.clone()).unwrap();
    let frame = s.load_frame(0).unwrap();
    let learned = policy.yaw_of(&frame).unwrap();
    let gate = model.gate.as_ref().unwrap();
    let free = gate
        .model
        .try_predict_one(policy.last_features(), &mut gate.model.workspace())
        .unwrap();
    // The gate model learns how free the goal direction is; the gate is that cubed.
    assert_eq!(gate.power, 3.0);
    let gate = free.clamp(0.0, 1.0).powi(3);
    let heading = 0.3;
    let hold = policy.hold().unwrap().command(heading);
    let flown = policy.command_of(&frame, Some(heading)).unwrap();
    assert!(
        (flown - (learned + gate * hold).clamp(-1.0, 1.0)).abs() < 1e-5,
        "{flown} vs {learned} + {gate} * {hold}"
    );
    assert_eq!(spec.len(), policy.last_features().len());

    // Resume to one more iteration: the saved frames are rebuilt and the loop goes on.
    let out = sudav()
        .args(["dagger", "--sim", "--iterations", "2", "--json", "--resume"])
        .arg(&out_dir)
        .output()
        .unwrap();
    let v2 = report(&out);
    check_iterations(&v2, 3);
    assert_eq!(v2["iterations"][0], v["iterations"][0]);
    gated_model(&out_dir.join("iter-2").join("model"));

    // A gated model cannot be updated with plain labels.
    let out = sudav()
        .args(["train", "--update"])
        .arg(out_dir.join("iter-2").join("model"))
        .arg(out_dir.join("iter-2").join("train-0"))
        .arg("-o")
        .arg(tmp.path().join("updated"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("error:") && err.contains("gated"), "{err}");
}

#[test]
fn dagger_help_says_how_long_a_default_run_takes() {
    let out = sudav().args(["dagger", "--help"]).output().unwrap();
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    // The run time is in the long help only (`-h` leaves `after_long_help` out).
    assert!(
        help.contains("Run time (--sim, a 2-core machine)"),
        "{help}"
    );
    assert!(
        help.contains("--eval-forests 10 --validation-forests 10"),
        "{help}"
    );
}
