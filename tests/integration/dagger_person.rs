//! `sudav dagger --sim --labeller person` (a scripted person's labels through the relabel state
//! machine), and the hand-run loop giving the same policy: `sudav train --design joint` on the
//! run's sessions rebuilds each iteration's policy exactly, and `train --update` adds the next
//! iteration's frames to it incrementally.

use std::path::PathBuf;
use std::process::Command;

use crate::common::sim::{dagger_sessions as sessions, joint_policy, joint_train_flags};
use sudav::app::dagger::PERSON_LABELLER;
use sudav::policy::{ComposedPolicy, ModelPolicy};
use sudav::session::Session;

fn sudav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
}

fn ok(out: &std::process::Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The commands a policy flies for the stored frames of the sessions (at their simulator
/// headings): a run without --keep-frames stores the features of its kept frames, not frames.
fn commands(policy: &ComposedPolicy, sessions: &[PathBuf]) -> Vec<f32> {
    let mut pilot = ModelPolicy::new(policy.clone()).unwrap();
    let mut out = Vec::new();
    for dir in sessions {
        let s = Session::open(dir).unwrap();
        assert!(!s.has_frames() && !dir.join("frames").exists());
        let stored = s.stored_features().unwrap().unwrap();
        for &i in stored.frames.iter().step_by(3) {
            let heading = s.flown()[i].pose.map(|p| p.heading_rad);
            out.push(
                pilot
                    .command_of_features(stored.row(i).unwrap(), heading)
                    .unwrap(),
            );
        }
    }
    assert!(out.len() > 10);
    out
}

/// The stderr of a command that succeeded.
fn ok_err(out: &std::process::Output) -> String {
    ok(out);
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn person_run_and_train_build_the_same_joint_policy() {
    let tmp = tempfile::tempdir().unwrap();
    let settings = tmp.path().join("sim.json");
    std::fs::write(
        &settings,
        r#"{"forest": {"length_m": 22.0, "trunks": 110}}"#,
    )
    .unwrap();
    let run = tmp.path().join("run");
    let out = sudav()
        .args([
            "dagger",
            "--sim",
            "--labeller",
            "person",
            "--iterations",
            "1",
        ])
        .args([
            "--train-forests",
            "2",
            "--eval-forests",
            "2",
            "--validation-forests",
            "1",
            "--playoff-forests",
            "1",
            "--landmarks",
            "60",
        ])
        .args(["--seed", "0", "--json", "--sim-settings"])
        .arg(&settings)
        .arg("-o")
        .arg(&run)
        .output()
        .unwrap();
    let report: serde_json::Value = serde_json::from_str(&ok(&out)).unwrap();
    assert_eq!(
        report["iterations"].as_array().unwrap().len(),
        2,
        "{report}"
    );

    // The labels are the scripted person's: tenths, about a tenth of the frames skipped.
    let (mut frames, mut labelled) = (0, 0);
    for dir in sessions(&run, 0..=1) {
        let s = Session::open(&dir).unwrap();
        frames += s.frame_count();
        for l in s.labels().values() {
            assert_eq!(l.labeller, PERSON_LABELLER);
            assert!(
                ((l.yaw * 10.0).round() - l.yaw * 10.0).abs() < 1e-4,
                "{}",
                l.yaw
            );
            labelled += 1;
        }
    }
    let skipped = 1.0 - labelled as f64 / frames as f64;
    assert!((0.03..0.2).contains(&skipped), "{labelled} of {frames}");

    // The delivered policy is a joint one: gate power 1, shared landmarks, the sums beside.
    // A person's labels get the joint design's ridge and gain unless --lambda or --avoid-gain
    // is given.
    let dagger1 = joint_policy(&run.join("iter-1/model"));

    // train on the sessions of iterations 0 and 1 with DAgger's flags and iteration 1's seed.
    let trained = tmp.path().join("trained");
    ok(&sudav()
        .arg("train")
        .args(sessions(&run, 0..=1))
        .args(joint_train_flags(1, "0"))
        .arg("-o")
        .arg(&trained)
        .output()
        .unwrap());
    let hand = ComposedPolicy::load(&trained).unwrap();
    let probe = sessions(&run, 1..=1);
    assert_eq!(
        commands(&hand, &probe),
        commands(&dagger1, &probe),
        "train rebuilds dagger's iteration-1 policy command for command"
    );
    assert_eq!(hand.avoid.alpha(), dagger1.avoid.alpha());

    // The same from iteration 0's sessions alone gives iteration 0's policy; updating it with
    // iteration 1's frames keeps its landmarks and adds the frames (not a refit).
    let base = tmp.path().join("base");
    ok(&sudav()
        .arg("train")
        .args(sessions(&run, 0..=0))
        .args(joint_train_flags(0, "0"))
        .arg("-o")
        .arg(&base)
        .output()
        .unwrap());
    let dagger0 = ComposedPolicy::load(&run.join("iter-0/model")).unwrap();
    assert_eq!(
        ComposedPolicy::load(&base).unwrap().avoid.alpha(),
        dagger0.avoid.alpha()
    );
    let updated = tmp.path().join("updated");
    let text = ok(&sudav()
        .arg("train")
        .args(sessions(&run, 1..=1))
        .args(["--keep-every", "3", "--update"])
        .arg(&base)
        .arg("-o")
        .arg(&updated)
        .output()
        .unwrap());
    assert!(text.contains("landmarks 60"), "{text}");
    let up = ComposedPolicy::load(&updated).unwrap();
    let before = ComposedPolicy::load(&base).unwrap();
    assert_eq!(up.avoid.n_support(), 60);
    assert_eq!(
        up.avoid_gain, 1.6,
        "the update keeps the gain it is flown with"
    );
    assert!(up.avoid.shares_support(&before.avoid), "same landmarks");
    let n0 = before.joint.as_ref().unwrap().frames;
    let n1 = up.joint.as_ref().unwrap().frames;
    let kept1: usize = probe
        .iter()
        .map(|d| {
            let s = Session::open(d).unwrap();
            s.labels().keys().filter(|f| *f % 3 == 0).count()
        })
        .sum();
    assert_eq!(
        n1,
        n0 + kept1,
        "the update adds iteration 1's kept labelled frames"
    );
    assert_ne!(commands(&up, &probe), commands(&before, &probe));

    // The sessions store every 3rd frame's features: other frames cannot be trained on, and
    // relabel, which shows frames, says what the session lacks.
    let out = sudav()
        .arg("train")
        .args(sessions(&run, 0..=0))
        .args(["--keep-every", "1", "-o"])
        .arg(tmp.path().join("every"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("train-0") && err.contains("one frame in 3") && err.contains("--keep-every 3"),
        "{err}"
    );
    // Without --keep-every, train takes the labelled frames the sessions store, and says so.
    let plain = tmp.path().join("plain");
    let out = sudav()
        .arg("train")
        .args(sessions(&run, 0..=0))
        .args(["--landmarks", "60", "-o"])
        .arg(&plain)
        .output()
        .unwrap();
    let err = ok_err(&out);
    assert!(
        err.contains("stores the features of one frame in 3"),
        "{err}"
    );
    // Exactly the labelled frames of every 3rd, the ones it stores.
    let kept0: usize = sessions(&run, 0..=0)
        .iter()
        .map(|d| {
            let s = Session::open(d).unwrap();
            s.labels().keys().filter(|f| *f % 3 == 0).count()
        })
        .sum();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains(&format!(": n {kept0} ")), "{stdout}");
    let out = sudav()
        .arg("relabel")
        .arg(run.join("iter-1/train-0"))
        .arg("--model")
        .arg(run.join("iter-0/model"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("iter-1/train-0")
            && err.contains("without its frames")
            && err.contains("--keep-frames"),
        "{err}"
    );
}
