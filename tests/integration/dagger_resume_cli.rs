//! `sudav dagger -o DIR` over an existing run: refused unless --overwrite (which clears it) or
//! --resume; --resume refuses flags that differ from the run's options, works after a kill in
//! iteration 0, reprints the earlier rows, and says when there is nothing to do.

use std::path::Path;
use std::process::{Command, Output};

fn sudav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
}

fn log(out: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// A tiny run's flags: short forests, one training and one held-out forest.
fn tiny(settings: &Path) -> Vec<String> {
    [
        "dagger",
        "--sim",
        "--iterations",
        "0",
        "--train-forests",
        "1",
        "--eval-forests",
        "1",
        "--validation-forests",
        "1",
        "--landmarks",
        "40",
        "--sim-settings",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([settings.display().to_string()])
    .collect()
}

fn settings(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("sim.json");
    std::fs::write(&path, r#"{"forest": {"length_m": 14.0, "trunks": 60}}"#).unwrap();
    path
}

#[test]
fn an_existing_run_is_refused_overwritten_or_resumed_with_its_own_options() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = settings(tmp.path());
    let run = tmp.path().join("run");
    let first = sudav()
        .args(tiny(&sim))
        .arg("-o")
        .arg(&run)
        .output()
        .unwrap();
    assert!(first.status.success(), "{}", log(&first));
    // It says what it writes before it starts, and at the end that it kept no frames.
    let text = log(&first);
    assert!(
        text.contains("writes their features and labels")
            && text.contains("--keep-frames would add"),
        "{text}"
    );
    assert!(
        String::from_utf8_lossy(&first.stdout).contains("not their frames"),
        "{text}"
    );
    let row0 = String::from_utf8_lossy(&first.stdout)
        .lines()
        .find(|l| l.trim_start().starts_with("0 "))
        .expect("iteration 0's row")
        .to_string();

    // The same command again: refused, naming both ways on.
    let again = sudav()
        .args(tiny(&sim))
        .arg("-o")
        .arg(&run)
        .output()
        .unwrap();
    let text = log(&again);
    assert!(!again.status.success(), "{text}");
    assert!(text.contains("already holds a DAgger run"), "{text}");
    assert!(
        text.contains("--resume") && text.contains("--overwrite"),
        "{text}"
    );
    assert!(
        !text.contains("this run visits"),
        "no estimate for a run that does not start: {text}"
    );

    // --resume with flags that differ from the run's: each named with both values.
    let differ = sudav()
        .args([
            "dagger",
            "--sim",
            "--seed",
            "5",
            "--landmarks",
            "40",
            "--lambda",
            "0.5",
            "--avoid-gain",
            "1.3",
        ])
        .arg("--resume")
        .arg(&run)
        .output()
        .unwrap();
    let text = log(&differ);
    assert!(!differ.status.success(), "{text}");
    assert!(text.contains("--seed: given 5, the run has 0"), "{text}");
    assert!(
        text.contains("--lambda: given 0.5, the run has 0.03"),
        "{text}"
    );
    assert!(
        text.contains("--avoid-gain: given 1.3, the run has 1.6"),
        "{text}"
    );
    let keep = sudav()
        .args(["dagger", "--sim", "--keep-frames", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    let keep_text = log(&keep);
    assert!(!keep.status.success(), "{keep_text}");
    assert!(
        keep_text.contains("--keep-frames: given true, the run has false"),
        "{keep_text}"
    );
    assert!(
        !text.contains("--landmarks:"),
        "an agreeing flag is no difference: {text}"
    );

    // --resume of the finished run: its rows again, and nothing to do.
    let done = sudav()
        .args(["dagger", "--sim", "--landmarks", "40", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    let text = log(&done);
    assert!(done.status.success(), "{text}");
    let stdout = String::from_utf8_lossy(&done.stdout);
    assert!(
        stdout.contains(&row0),
        "the earlier row is reprinted: {text}"
    );
    assert!(stdout.contains("nothing to do"), "{text}");

    // --overwrite clears the run (and only the run's files) and starts over.
    std::fs::write(run.join("notes.txt"), b"mine").unwrap();
    std::fs::create_dir_all(run.join("iter-7")).unwrap();
    let over = sudav()
        .args(tiny(&sim))
        .arg("-o")
        .arg(&run)
        .arg("--overwrite")
        .output()
        .unwrap();
    assert!(over.status.success(), "{}", log(&over));
    assert!(
        !run.join("iter-7").exists(),
        "the old run's iterations are removed"
    );
    assert_eq!(std::fs::read(run.join("notes.txt")).unwrap(), b"mine");
    assert!(run.join("report.json").is_file());
}

#[test]
fn a_run_killed_in_iteration_zero_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = settings(tmp.path());
    let run = tmp.path().join("run");
    // Killed while saving iteration 0's model: options.json, no report.json.
    let killed = sudav()
        .args(tiny(&sim))
        .arg("-o")
        .arg(&run)
        .env(sudav::atomic::FAILPOINT_ENV, "wrote:model.json")
        .output()
        .unwrap();
    assert!(!killed.status.success(), "{}", log(&killed));
    assert!(run.join("options.json").is_file());
    assert!(!run.join("report.json").exists());
    let resumed = sudav()
        .args(["dagger", "--sim", "--json", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(resumed.status.success(), "{}", log(&resumed));
    let v: serde_json::Value = serde_json::from_slice(&resumed.stdout).unwrap();
    assert_eq!(v["iterations"].as_array().map(Vec::len), Some(1), "{v}");
    assert!(run.join("report.json").is_file());
    sudav::policy::ComposedPolicy::load(&run.join("iter-0").join("model")).unwrap();
}
