//! `sudav dagger --sim` with its default `--oracle-fit joint`: the oracle's whole command is the
//! label of every frame, fitted jointly at the frames' headings as a person's labels are; `sudav
//! train --design joint` on the run's sessions rebuilds each iteration's policy exactly, also
//! after `--resume` rebuilt the frames from the sessions.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::common::cli::{succeeded, sudav};
use crate::common::sim::{dagger_sessions as sessions, joint_policy, joint_train_flags};
use sudav::policy::ComposedPolicy;
use sudav::session::Session;
use sudav::sim::{Forest, OracleExpert, SimSettings};

/// `sudav train --design joint` with the run's defaults and the seed of `iteration`.
fn train(sessions: &[PathBuf], iteration: usize, out: &Path) -> ComposedPolicy {
    succeeded(
        sudav()
            .arg("train")
            .args(sessions)
            .args(joint_train_flags(iteration, "2"))
            .arg("-o")
            .arg(out)
            .output()
            .unwrap(),
    );
    ComposedPolicy::load(out).unwrap()
}

const SETTINGS: &str = r#"{"forest": {"length_m": 22.0, "trunks": 110}}"#;

#[test]
fn oracle_runs_fit_the_experts_command_jointly_by_default() {
    let tmp = tempfile::tempdir().unwrap();
    let settings = tmp.path().join("sim.json");
    std::fs::write(&settings, SETTINGS).unwrap();
    let run = tmp.path().join("run");
    let dagger = |extra: &[&str]| {
        sudav()
            .args(["dagger", "--sim", "--json"])
            .args(extra)
            .output()
            .unwrap()
    };
    let mut first = vec![
        "--iterations",
        "1",
        "--train-forests",
        "2",
        "--eval-forests",
        "1",
        "--validation-forests",
        "1",
        "--playoff-forests",
        "1",
        "--landmarks",
        "60",
        "--sim-settings",
    ];
    let settings_arg = settings.to_string_lossy().into_owned();
    let run_arg = run.to_string_lossy().into_owned();
    first.extend([settings_arg.as_str(), "-o", run_arg.as_str()]);
    succeeded(dagger(&first));
    let options: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("options.json")).unwrap()).unwrap();
    assert_eq!(options["oracle_fit"], "joint");
    // The oracle's joint fit weighs the large turns more by default.
    assert_eq!(options["turn_weight"], 2.0);

    // Iteration 1's flights were flown by iteration 0's model; every frame's label is the
    // oracle's whole command at that frame's pose, recomputed here from the forest.
    let sim: SimSettings = serde_json::from_str(SETTINGS).unwrap();
    for (seed, dir) in sessions(&run, 1..=1).iter().enumerate() {
        let forest = Arc::new(Forest::generate(seed as u64, &sim).unwrap());
        let mut expert = OracleExpert::new(forest, &sim).unwrap();
        let s = Session::open(dir).unwrap();
        assert!(s.frame_count() > 20);
        assert_eq!(s.labels().len(), s.frame_count());
        let mut worst = 0.0f32;
        for (i, row) in s.flown().iter().enumerate() {
            let label = &s.labels()[&i];
            assert_eq!(label.labeller, "expert");
            let want = expert.command_at(&row.pose.unwrap());
            worst = worst.max((label.yaw - want).abs());
        }
        // flown.csv keeps the pose to a millimetre and a milliradian.
        assert!(
            worst < 0.02,
            "{}: labels off the expert by {worst}",
            dir.display()
        );
    }

    // The policy is a joint fit: gate power 1, shared landmarks, the sums beside, the joint
    // design's ridge and avoidance gain.
    let dagger1 = joint_policy(&run.join("iter-1/model"));
    let hand = train(&sessions(&run, 0..=1), 1, &tmp.path().join("hand1"));
    assert_eq!(hand.avoid.alpha(), dagger1.avoid.alpha());

    // A resumed run rebuilds the frames from the sessions: its next fit is train's on them.
    succeeded(dagger(&["--iterations", "2", "--resume", run_arg.as_str()]));
    let dagger2 = ComposedPolicy::load(&run.join("iter-2/model")).unwrap();
    let hand = train(&sessions(&run, 0..=2), 2, &tmp.path().join("hand2"));
    assert_eq!(hand.avoid.alpha(), dagger2.avoid.alpha());
    assert_eq!(
        hand.gate.unwrap().model.alpha(),
        dagger2.gate.unwrap().model.alpha()
    );

    // The design is part of the run: a resume that asks for the other one is refused.
    let out = dagger(&["--oracle-fit", "parts", "--resume", run_arg.as_str()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--oracle-fit: given \"parts\", the run has \"joint\""),
        "{err}"
    );
}

#[test]
fn oracle_fit_is_refused_for_a_persons_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let out = sudav()
        .args([
            "dagger",
            "--sim",
            "--labeller",
            "person",
            "--oracle-fit",
            "parts",
        ])
        .arg("-o")
        .arg(tmp.path().join("run"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--oracle-fit") && err.contains("always fitted jointly"),
        "{err}"
    );
    assert!(!tmp.path().join("run").exists(), "nothing written");
}

#[test]
fn runs_saved_before_the_turn_weight_weigh_every_frame_alike() {
    let mut saved = serde_json::to_value(sudav::app::dagger::DaggerOptions::default()).unwrap();
    assert_eq!(saved["turn_weight"], 2.0);
    saved.as_object_mut().unwrap().remove("turn_weight");
    let back: sudav::app::dagger::DaggerOptions = serde_json::from_value(saved).unwrap();
    assert_eq!(back.turn_weight, 0.0);
}

#[test]
fn runs_saved_before_the_option_keep_fitting_the_parts() {
    let mut saved = serde_json::to_value(sudav::app::dagger::DaggerOptions::default()).unwrap();
    assert_eq!(saved["oracle_fit"], "joint");
    saved.as_object_mut().unwrap().remove("oracle_fit");
    let back: sudav::app::dagger::DaggerOptions = serde_json::from_value(saved).unwrap();
    assert_eq!(back.oracle_fit, sudav::app::dagger::OracleFit::Parts);
}
