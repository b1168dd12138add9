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
        "--playoff-forests",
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

/// [`tiny`]'s flags for iterations 0 and 1 in a 14 m forest of `trunks` trunks (settings
/// written in `dir`), and the run directory in `dir`.
fn two_iterations(dir: &Path, trunks: usize) -> (std::path::PathBuf, Vec<String>) {
    let sim = dir.join("sim-two.json");
    let text = format!(r#"{{"forest": {{"length_m": 14.0, "trunks": {trunks}}}}}"#);
    std::fs::write(&sim, text).unwrap();
    let mut flags = tiny(&sim);
    flags[3] = "1".into(); // --iterations 1
    (dir.join("run"), flags)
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
            "--turn-weight",
            "3",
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
    assert!(
        text.contains("--turn-weight: given 3.0, the run has 2.0"),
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

/// The files of a saved policy directory, by relative path.
fn policy_files(dir: &Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut files = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                todo.push(path);
            } else {
                let rel = path.strip_prefix(dir).unwrap().to_path_buf();
                files.push((rel, std::fs::read(&path).unwrap()));
            }
        }
    }
    files.sort();
    files
}

#[test]
fn a_resumed_run_delivers_the_iteration_its_choice_moves_to() {
    // A run whose saved choice is not the one the rule now makes (a run chosen by an older
    // rule): the next iteration's choice moves to an earlier iteration than the newest, and the
    // delivered model must move with it.
    let tmp = tempfile::tempdir().unwrap();
    // A forest dense enough that the tiny run's models fail its one validation forest.
    let (run, flags) = two_iterations(tmp.path(), 150);
    let first = sudav().args(&flags).arg("-o").arg(&run).output().unwrap();
    assert!(first.status.success(), "{}", log(&first));
    let path = run.join("report.json");
    let mut report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    report["iterations"][0]["validation_success_rate"] = 1.0.into();
    report["iterations"][1]["validation_success_rate"] = 0.0.into();
    report["chosen"]["iteration"] = 1.into();
    std::fs::write(&path, serde_json::to_vec_pretty(&report).unwrap()).unwrap();
    std::fs::remove_dir_all(run.join("model")).unwrap();
    let iter1 = run.join("iter-1").join("model");
    sudav::policy::ComposedPolicy::load(&iter1)
        .unwrap()
        .save(&run.join("model"))
        .unwrap();

    // The rule is the run's: another one given on resuming is refused by name.
    let other = sudav()
        .args(["dagger", "--sim", "--choice", "best", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(!other.status.success(), "{}", log(&other));
    assert!(
        err.contains(r#"--choice: given "best", the run has "within_error""#),
        "{err}"
    );

    let resumed = sudav()
        .args(["dagger", "--sim", "--json", "--iterations", "2", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(resumed.status.success(), "{}", log(&resumed));
    let v: serde_json::Value = serde_json::from_slice(&resumed.stdout).unwrap();
    let rates: Vec<f64> = (0..3)
        .map(|i| {
            v["iterations"][i]["validation_success_rate"]
                .as_f64()
                .unwrap()
        })
        .collect();
    // The dense forest defeats iteration 2's model too, so the rule goes back to iteration 0,
    // which the run did not deliver before.
    assert_eq!(rates, [1.0, 0.0, 0.0], "{v}");
    assert_eq!(v["chosen"]["iteration"], 0, "{v}");
    assert!(
        policy_files(&run.join("model")) == policy_files(&run.join("iter-0").join("model")),
        "DIR/model is not iteration 0's model"
    );
}

#[test]
fn runs_saved_before_the_choice_option_keep_delivering_the_best_rate() {
    use sudav::app::dagger::{Choice, DaggerOptions};
    let mut saved = serde_json::to_value(DaggerOptions::default()).unwrap();
    assert_eq!(saved["choice"], "within_error");
    saved.as_object_mut().unwrap().remove("choice");
    let back: DaggerOptions = serde_json::from_value(saved).unwrap();
    assert_eq!(back.choice, Choice::Best);
}

#[test]
fn a_run_stopped_during_its_playoff_resumes_it_and_delivers_by_it() {
    let tmp = tempfile::tempdir().unwrap();
    // A sparse forest that both tiny models fly: their one validation forest ties them.
    let (run, mut flags) = two_iterations(tmp.path(), 10);
    let playoff = flags.iter().position(|f| f == "--playoff-forests").unwrap();
    flags[playoff + 1] = "2".into();
    let first = sudav()
        .args(&flags)
        .arg("--json")
        .arg("-o")
        .arg(&run)
        .output()
        .unwrap();
    assert!(first.status.success(), "{}", log(&first));
    let v: serde_json::Value = serde_json::from_slice(&first.stdout).unwrap();
    let rows = v["iterations"].as_array().unwrap();
    assert_eq!(
        rows[0]["validation_success_rate"], rows[1]["validation_success_rate"],
        "the test needs a tie: {v}"
    );
    // Both tied iterations flew the two playoff forests (validation seeds 2000001 and 2000002).
    for row in rows {
        assert_eq!(row["playoff"]["forests"], 2, "{v}");
    }
    let chosen = v["chosen"]["iteration"].as_u64().unwrap() as usize;
    assert!(
        v["chosen"]["reason"].as_str().unwrap().contains("playoff"),
        "{v}"
    );
    let delivered = policy_files(&run.join("model"));
    assert!(delivered == policy_files(&run.join(format!("iter-{chosen}")).join("model")));

    // Stopped after iteration 0's playoff: iteration 1's is missing and the choice is still the
    // latest tied iteration's.
    let path = run.join("report.json");
    let mut stopped = v.clone();
    stopped["iterations"][1]["playoff"] = serde_json::Value::Null;
    stopped["chosen"]["iteration"] = 1.into();
    std::fs::write(&path, serde_json::to_vec_pretty(&stopped).unwrap()).unwrap();
    std::fs::remove_dir_all(run.join("model")).unwrap();
    sudav::policy::ComposedPolicy::load(&run.join("iter-1").join("model"))
        .unwrap()
        .save(&run.join("model"))
        .unwrap();

    let resumed = sudav()
        .args(["dagger", "--sim", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(resumed.status.success(), "{}", log(&resumed));
    let text = String::from_utf8_lossy(&resumed.stdout);
    assert!(
        text.contains("playoff: iteration 1 flies") && !text.contains("playoff: iteration 0"),
        "{}",
        log(&resumed)
    );
    assert!(!text.contains("nothing to do"), "{}", log(&resumed));
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    // The same flights give the same figures, so the same choice and the same delivered model.
    assert_eq!(again["iterations"], v["iterations"]);
    assert_eq!(again["chosen"], v["chosen"]);
    assert!(policy_files(&run.join("model")) == delivered);

    // Nothing is left to do now; a different playoff is refused by name.
    let idle = sudav()
        .args(["dagger", "--sim", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&idle.stdout).contains("nothing to do"),
        "{}",
        log(&idle)
    );
    let other = sudav()
        .args(["dagger", "--sim", "--playoff-forests", "5", "--resume"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(!other.status.success(), "{}", log(&other));
    assert!(
        String::from_utf8_lossy(&other.stderr)
            .contains("--playoff-forests: given 5, the run has 2"),
        "{}",
        log(&other)
    );
}

#[test]
fn runs_saved_before_the_playoff_option_fly_none() {
    use sudav::app::dagger::DaggerOptions;
    let mut saved = serde_json::to_value(DaggerOptions::default()).unwrap();
    assert_eq!(saved["playoff_forests"], 0);
    saved.as_object_mut().unwrap().remove("playoff_forests");
    let back: DaggerOptions = serde_json::from_value(saved).unwrap();
    assert_eq!(back.playoff_forests, 0);
}

#[test]
fn choice_mean_delivers_the_mean_of_the_tied_iterations_and_moves_with_the_choice() {
    use sudav::policy::{FlightPolicy, ModelPolicy};
    let tmp = tempfile::tempdir().unwrap();
    // A forest so sparse that both tiny models fly the validation forest: a tie.
    let (run, mut flags) = two_iterations(tmp.path(), 4);
    let playoff = flags.iter().position(|f| f == "--playoff-forests").unwrap();
    flags[playoff + 1] = "0".into();
    // The playoff decides within-error ties only.
    let mut with_playoff = flags.clone();
    with_playoff[playoff + 1] = "2".into();
    let refused = sudav()
        .args(&with_playoff)
        .args(["--choice", "mean", "-o"])
        .arg(tmp.path().join("refused"))
        .output()
        .unwrap();
    assert!(!refused.status.success(), "{}", log(&refused));
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("--choice mean"),
        "{}",
        log(&refused)
    );
    let first = sudav()
        .args(&flags)
        .args(["--choice", "mean", "-o"])
        .arg(&run)
        .output()
        .unwrap();
    assert!(first.status.success(), "{}", log(&first));
    let text = String::from_utf8_lossy(&first.stdout);
    assert!(
        text.contains("is the mean command of iterations 0, 1's models"),
        "{}",
        log(&first)
    );
    let path = run.join("report.json");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(
        report["chosen"]["members"],
        serde_json::json!([0, 1]),
        "{report}"
    );
    assert_eq!(report["chosen"]["iteration"], 1, "{report}");
    let delivered = run.join("model");
    assert!(delivered.join("ensemble.json").is_file());
    // The members are the iterations' models without their joint sums, flown as they fly.
    for k in 0..2 {
        let member = delivered.join(format!("member-{k}"));
        assert!(!member.join("joint").exists());
        let mut iteration = policy_files(&run.join(format!("iter-{k}")).join("model"));
        iteration.retain(|(p, _)| !p.starts_with("joint") && !p.ends_with("policy.json"));
        let mut copied = policy_files(&member);
        copied.retain(|(p, _)| !p.ends_with("policy.json"));
        assert!(
            iteration == copied,
            "member-{k} is not iteration {k}'s models"
        );
    }
    let ensemble = FlightPolicy::load(&delivered).unwrap();
    let spec = ensemble.spec().unwrap().clone();
    let mut mean = ModelPolicy::new(ensemble).unwrap();
    let mut each: Vec<ModelPolicy> = (0..2)
        .map(|k| {
            let dir = run.join(format!("iter-{k}")).join("model");
            ModelPolicy::new(sudav::policy::ComposedPolicy::load(&dir).unwrap()).unwrap()
        })
        .collect();
    for k in 0..5usize {
        let frame = sudav::image::GrayFrame {
            width: spec.width,
            height: spec.height,
            data: (0..spec.width * spec.height)
                .map(|i| ((i * (k + 3) / 7 + (i / spec.width) * 5) % 251) as u8)
                .collect(),
        };
        let a = each[0].command_of(&frame, Some(0.2)).unwrap();
        let b = each[1].command_of(&frame, Some(0.2)).unwrap();
        let got = mean.command_of(&frame, Some(0.2)).unwrap();
        assert!((got - (a + b) / 2.0).abs() < 1e-6, "{got} {a} {b}");
    }
    // The ensemble flies where a model flies, and the run's own figure for it is what
    // `fly` measures on its held-out forest.
    let flown = sudav()
        .args([
            "fly",
            "--sim",
            "--forests",
            "1",
            "--json",
            "--seed",
            "1000000",
            "--model",
        ])
        .arg(&delivered)
        .arg("--sim-settings")
        .arg(tmp.path().join("sim-two.json"))
        .output()
        .unwrap();
    assert!(flown.status.success(), "{}", log(&flown));
    let fly: serde_json::Value = serde_json::from_slice(&flown.stdout).unwrap();
    let held_out = &report["chosen"]["held_out"];
    assert_eq!(held_out["forests"], 1, "{report}");
    assert_eq!(held_out["success_rate"], fly["success_rate"], "{fly}");
    assert_eq!(held_out["mean_distance_m"], fly["mean_distance_m"], "{fly}");
    assert!(text.contains("the delivered model flew"), "{}", log(&first));

    // `predict` gives an ensemble's avoidance as its members' mean regression, and `train
    // --update` refuses it by name (an ensemble is not one model to update).
    let d = spec.len();
    let x: Vec<f32> = (0..3 * d).map(|i| ((i * 37) % 101) as f32 / 50.0).collect();
    let npy = tmp.path().join("x.npy");
    sudav::npy::write(&npy, &[3, d as u64], &x, sudav::npy::Order::C).unwrap();
    let csv = tmp.path().join("p.csv");
    let predicted = sudav()
        .arg("predict")
        .arg(&delivered)
        .arg(&npy)
        .arg("-o")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(predicted.status.success(), "{}", log(&predicted));
    let members: Vec<Vec<f64>> = (0..2)
        .map(|k| {
            let dir = run.join(format!("iter-{k}")).join("model");
            let p = sudav::policy::ComposedPolicy::load(&dir).unwrap();
            p.avoid.predict_batch_f64(&x).unwrap()
        })
        .collect();
    let text = std::fs::read_to_string(&csv).unwrap();
    for (i, line) in text.lines().skip(1).enumerate() {
        let y: f64 = line.split_once(',').unwrap().1.parse().unwrap();
        let expected = (members[0][i] + members[1][i]) / 2.0;
        assert!((y - expected).abs() < 1e-6, "{y} {expected}");
    }
    let update = sudav()
        .args(["train", "--update"])
        .arg(&delivered)
        .arg("-o")
        .arg(tmp.path().join("updated"))
        .arg(run.join("iter-0").join("train-0"))
        .output()
        .unwrap();
    assert!(!update.status.success(), "{}", log(&update));
    assert!(
        String::from_utf8_lossy(&update.stderr).contains("ensemble"),
        "{}",
        log(&update)
    );

    // A run stopped before its ensemble flew the held-out forests flies them on resuming.
    let mut stopped = report.clone();
    stopped["chosen"]
        .as_object_mut()
        .unwrap()
        .remove("held_out");
    // Resumes the finished run over `edited` as its report, and reads the report it leaves.
    let resume_over = |edited: &serde_json::Value| -> serde_json::Value {
        std::fs::write(&path, serde_json::to_vec_pretty(edited).unwrap()).unwrap();
        let resumed = sudav()
            .args(["dagger", "--sim", "--resume"])
            .arg(&run)
            .output()
            .unwrap();
        assert!(resumed.status.success(), "{}", log(&resumed));
        // It did something: it says what it delivers, not that there was nothing to do.
        let said = String::from_utf8_lossy(&resumed.stdout);
        assert!(
            said.contains("delivered:") && !said.contains("nothing to do"),
            "{}",
            log(&resumed)
        );
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
    };
    let again = resume_over(&stopped);
    assert_eq!(again["chosen"]["held_out"], report["chosen"]["held_out"]);

    // When the tie breaks (here: iteration 1's validation figure edited down), resuming the
    // finished run delivers iteration 0's model alone, as a single policy again.
    let mut edited = report.clone();
    edited["iterations"][1]["validation_success_rate"] = 0.0.into();
    let after = resume_over(&edited);
    assert_eq!(
        after["chosen"]["members"],
        serde_json::json!([0]),
        "{after}"
    );
    assert!(after["chosen"].get("held_out").is_none(), "{after}");
    assert!(!delivered.join("ensemble.json").exists());
    assert!(
        policy_files(&delivered) == policy_files(&run.join("iter-0").join("model")),
        "DIR/model is not iteration 0's model"
    );
}
