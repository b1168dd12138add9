//! `sudav dagger --sim --pilot keyboard` end to end in a pseudo-terminal: the person flies
//! iteration 0 with scripted keys, the model flies, the relabel terminal opens on its flight,
//! a SIGKILL in the middle of relabelling, and `--resume` finishes without losing a label.

use expectrl::{Eof, Regex};
use std::path::Path;
use std::process::Command;
use std::time::Duration;
use sudav::app::guided::{GuidedReport, GuidedRow};
use sudav::session::Session;

fn bin() -> String {
    std::env::var("SUDAV_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_sudav").to_string())
}

fn spawn(args: &[&str], dir: &Path, settings: &Path) -> expectrl::session::Session {
    let mut cmd = Command::new(bin());
    cmd.args(["dagger", "--sim", "--pilot", "keyboard"])
        .args(args)
        .arg(dir)
        .arg("--sim-settings")
        .arg(settings);
    let mut p = expectrl::Session::spawn(cmd).unwrap();
    p.get_process_mut().set_window_size(120, 50).unwrap();
    p.set_expect_timeout(Some(Duration::from_secs(120)));
    p
}

fn session(dir: &Path, k: usize) -> std::path::PathBuf {
    dir.join(format!("iter-{k}")).join("forest-000003")
}

#[test]
fn a_person_flies_relabels_is_killed_and_resumes_without_losing_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let settings = tmp.path().join("sim.json");
    std::fs::write(
        &settings,
        br#"{"forest": {"length_m": 22.0, "trunks": 110}}"#,
    )
    .unwrap();
    let start = [
        "--train-forests",
        "1",
        "--iterations",
        "1",
        "--seed",
        "3",
        "--landmarks",
        "60",
        "-o",
    ];
    let mut p = spawn(&start, &dir, &settings);
    // Iteration 0: the record cockpit; fly a little with a right turn, then end with q.
    p.expect("PAUSED (space to fly)  frame 0").unwrap();
    p.send("\x1b[C").unwrap();
    p.expect("yaw +0.20").unwrap();
    p.send(" ").unwrap();
    p.expect(Regex("FLYING  frame [4-9][0-9] ")).unwrap();
    p.send("q").unwrap();
    // The model flies, then the relabel terminal opens on its flight.
    p.expect(Regex("frame 0/[0-9]+")).unwrap();
    p.expect("labelled 0/").unwrap();
    p.send("\r").unwrap(); // the expert's yaw for frame 0
    p.expect("frame 1/").unwrap();
    p.send("\x1b[C\x1b[C").unwrap();
    p.expect("expert +0.20").unwrap();
    p.send("\r").unwrap();
    p.expect("frame 2/").unwrap();
    p.send("a").unwrap(); // the model's yaw for frame 2
    p.expect("labelled 3/").unwrap();
    let pid = p.get_process().pid().as_raw();
    // SAFETY: a signal to our own child process.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    std::thread::sleep(Duration::from_millis(300));

    // What was on disk at the kill: the person's session, the first model, three labels.
    let flown0 = Session::open(session(&dir, 0)).unwrap();
    let n0 = flown0.frame_count();
    assert!(n0 >= 40, "{n0} frames flown by the person");
    assert_eq!(
        flown0.labels().len(),
        n0,
        "the pilot's command labels every frame"
    );
    assert!(dir.join("iter-0/model").is_dir());
    assert!(!dir.join("iter-1/model").exists());
    let s1 = Session::open(session(&dir, 1)).unwrap();
    let n1 = s1.frame_count();
    assert_eq!(s1.labels().len(), 3);
    assert_eq!(s1.labels()[&1].yaw, 0.2);
    let labels_before = std::fs::read_to_string(session(&dir, 1).join("labels.csv")).unwrap();
    let report: GuidedReport =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report.iterations.len(), 1);
    assert_eq!(report.iterations[0].frames, n0);

    // A new run in the same directory is refused; --resume opens the relabelling at frame 3.
    let refused = Command::new(bin())
        .args(["dagger", "--sim", "--pilot", "keyboard", "-o"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!refused.status.success());
    // The guided loop's fits weigh every label alike: a turn weight is refused, not ignored.
    let weighted = Command::new(bin())
        .args([
            "dagger",
            "--sim",
            "--pilot",
            "keyboard",
            "--turn-weight",
            "2",
            "-o",
        ])
        .arg(dir.join("other"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&weighted.stderr);
    assert!(!weighted.status.success());
    assert!(text.contains("--turn-weight"), "{text}");
    let mut p = spawn(&["--resume"], &dir, &settings);
    p.expect("resumed at frame 3").unwrap();
    p.send("-0.5").unwrap();
    p.expect("typing: -0.5_").unwrap();
    p.send("\r").unwrap(); // -0.5 for frame 3
    p.expect("frame 4/").unwrap();
    p.send("q").unwrap();
    p.expect("wrote ").unwrap();
    p.expect(Eof).unwrap();

    // Nothing lost: the person's flight untouched, the labels before the kill kept as they were.
    assert_eq!(Session::open(session(&dir, 0)).unwrap().frame_count(), n0);
    let labels_after = std::fs::read_to_string(session(&dir, 1).join("labels.csv")).unwrap();
    assert!(labels_after.starts_with(&labels_before), "{labels_after}");
    let s1 = Session::open(session(&dir, 1)).unwrap();
    assert_eq!(s1.frame_count(), n1);
    assert_eq!(s1.labels().len(), 4);
    assert!((s1.labels()[&3].yaw + 0.5).abs() < 1e-6);
    assert!(dir.join("iter-1/forest-000003.relabelled").exists());

    // The model was updated with the new labels, and the report has the iteration's row.
    let a0 = std::fs::read(dir.join("iter-0/model/avoid/alpha.npy")).unwrap();
    let a1 = std::fs::read(dir.join("iter-1/model/avoid/alpha.npy")).unwrap();
    assert_ne!(a0, a1, "iteration 1's model differs from iteration 0's");
    let report: GuidedReport =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report.iterations.len(), 2);
    let r: &GuidedRow = &report.iterations[1];
    assert_eq!((r.iteration, r.frames, r.labels), (1, n1, 4));
    // Frames 0, 1 and 3 got labels the model did not fly (unless it flew them exactly).
    let changed = s1
        .labels()
        .iter()
        .filter(|(i, l)| (s1.flown()[**i].yaw_flown - l.yaw).abs() > 0.05)
        .count();
    assert_eq!(r.changed, changed);
    assert_eq!(r.trained, 2, "frames 0 and 3 (every third)");
    assert!(r.distance_m > 0.0);
}
