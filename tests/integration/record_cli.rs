//! `sudav record --sim` end to end: a person flies in a real pseudo-terminal (keys in, screen
//! out), the expert records without one, and a killed recording leaves a session that loads.

use expectrl::{Eof, Regex};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use sudav::session::{Pilot, Session, Source};

/// The binary under test (`SUDAV_BIN` overrides it: the shared build directory of a team can
/// relink `target/debug/sudav` from another checkout while the tests run).
fn bin() -> String {
    std::env::var("SUDAV_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_sudav").to_string())
}

#[test]
fn a_person_flies_with_the_keyboard_in_a_pty() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("flight");
    let mut cmd = Command::new(bin());
    cmd.args([
        "record", "--sim", "--seed", "5", "--pilot", "keyboard", "-o",
    ])
    .arg(&dir);
    let mut p = expectrl::Session::spawn(cmd).unwrap();
    p.get_process_mut().set_window_size(100, 40).unwrap();
    p.set_expect_timeout(Some(Duration::from_secs(30)));
    // The first frame, paused until space: half-blocks in true colour, the bar and the status.
    p.expect("PAUSED (space to fly)  frame 0").unwrap();
    p.expect("\u{2580}").unwrap();
    p.send("\x1b[C\x1b[C").unwrap(); // right, right
    p.expect("yaw +0.40").unwrap();
    p.send("\x1b[D").unwrap(); // left
    p.expect("yaw +0.20").unwrap();
    p.send(" ").unwrap();
    p.expect(Regex("FLYING  frame [1-9]")).unwrap();
    p.send("\x1b[C\x1b[C\x1b[C").unwrap();
    p.expect(Regex("yaw \\+0\\.[5-8]")).unwrap();
    // Let it fly a little, pause, check that no frames pass while paused, then quit.
    p.expect(Regex("FLYING  frame [2-9][0-9] ")).unwrap();
    p.send(" ").unwrap();
    p.expect("PAUSED").unwrap();
    p.send("q").unwrap();
    let out = p.expect(Eof).unwrap();
    let mut bytes = out.before().to_vec();
    for m in out.matches() {
        bytes.extend_from_slice(m);
    }
    let tail = String::from_utf8_lossy(&bytes).to_string();
    let end: String = tail
        .chars()
        .rev()
        .take(400)
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    assert!(
        tail.contains("\x1b[?1049l"),
        "left the alternate screen: {end:?}"
    );
    assert!(tail.contains("\x1b[?25h"), "showed the cursor again");
    assert!(tail.contains("recorded "), "{tail}");
    assert!(tail.contains("stopped"), "{tail}");

    let s = Session::open(&dir).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.meta.source, Source::Sim);
    assert_eq!(s.meta.seed, Some(5));
    assert_eq!(
        s.meta.pilot,
        Pilot::Human {
            device: Some("keyboard".into())
        }
    );
    let n = s.frame_count();
    assert!((20..400).contains(&n), "{n} frames");
    let first = &s.flown()[0];
    assert!(
        (first.yaw_flown - 0.2).abs() < 1e-6,
        "the command set before the start: {}",
        first.yaw_flown
    );
    assert!(
        s.flown().iter().any(|r| r.yaw_flown > 0.45),
        "the later presses were flown"
    );
    // The pilot's command is the label of every frame, and the sim turned right (y grows).
    for r in s.flown() {
        assert_eq!(s.labels()[&r.frame].yaw, r.yaw_flown);
        assert_eq!(s.labels()[&r.frame].labeller, "human");
    }
    let last = s.flown()[n - 1].pose.unwrap();
    assert!(last.y_m > 50.0 && last.heading_rad > 0.0, "{last:?}");
    // Frame times are spaced at the control rate (paused time does not count).
    assert!((s.flown()[1].t_s - 1.0 / 15.0).abs() < 1e-9);
}

#[test]
fn expert_records_without_a_person_and_keyboard_needs_a_terminal() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("e");
    let out = Command::new(bin())
        .args(["record", "--sim", "--seed", "2", "--pilot", "expert", "-o"])
        .arg(&dir)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.meta.pilot, Pilot::Expert);
    assert!(
        s.frame_count() > 1000,
        "flew the forest: {}",
        s.frame_count()
    );
    assert_eq!(s.labels().len(), s.frame_count());
    assert!(s.meta.ending.is_some());

    // The same seed again: refused without --overwrite (the message names it), and the same
    // flight with it (here as its older name --force), which clears what the old session held:
    // a drone session's navdata.csv, the feature cache, but not a file of the user's.
    let again = Command::new(bin())
        .args(["record", "--sim", "--seed", "2", "--pilot", "expert", "-o"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!again.status.success());
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("already holds a session") && err.contains("--overwrite"),
        "{err}"
    );
    std::fs::write(dir.join("navdata.csv"), b"frame,t_s\n0,0\n").unwrap();
    std::fs::create_dir_all(dir.join("features")).unwrap();
    std::fs::write(dir.join("features").join("0123.npy"), b"stale").unwrap();
    std::fs::write(dir.join("notes.txt"), b"mine").unwrap();
    let forced = Command::new(bin())
        .args([
            "record", "--sim", "--seed", "2", "--pilot", "expert", "--force", "-o",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(forced.status.success());
    assert!(
        !dir.join("navdata.csv").exists(),
        "the old navdata.csv is gone"
    );
    assert!(
        !dir.join("features").exists(),
        "the old feature cache is gone"
    );
    assert_eq!(std::fs::read(dir.join("notes.txt")).unwrap(), b"mine");
    let s2 = Session::open(&dir).unwrap();
    assert_eq!(s2.flown(), s.flown(), "deterministic for a seed");
    // The flag's own name does the same.
    std::fs::write(dir.join("navdata.csv"), b"frame,t_s\n0,0\n").unwrap();
    let over = Command::new(bin())
        .args([
            "record",
            "--sim",
            "--seed",
            "2",
            "--pilot",
            "expert",
            "--overwrite",
            "-o",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    crate::common::cli::succeeded(over);
    assert!(!dir.join("navdata.csv").exists());
    assert_eq!(Session::open(&dir).unwrap().flown(), s.flown());

    let kb = Command::new(bin())
        .args(["record", "--sim", "--pilot", "keyboard", "-o"])
        .arg(tmp.path().join("k"))
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(!kb.status.success());
    let err = String::from_utf8_lossy(&kb.stderr);
    assert!(
        err.starts_with("error: ") && err.contains("needs a terminal"),
        "{err}"
    );
}

#[test]
fn killed_record_leaves_a_session_that_loads() {
    let tmp = tempfile::tempdir().unwrap();
    for (round, ms) in [40u64, 150, 400, 900].into_iter().enumerate() {
        let dir = tmp.path().join(format!("k{round}"));
        let mut child = Command::new(bin())
            .args(["record", "--sim", "--pilot", "expert", "--seed", "9", "-o"])
            .arg(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let start = Instant::now();
        while !dir.join("session.json").exists() && start.elapsed() < Duration::from_secs(20) {
            std::thread::sleep(Duration::from_millis(1));
        }
        std::thread::sleep(Duration::from_millis(ms));
        child.kill().unwrap();
        child.wait().unwrap();
        let s = Session::open(&dir).unwrap();
        for i in 0..s.frame_count() {
            let f = s.load_frame(i).unwrap();
            assert_eq!((f.width, f.height), (320, 240));
        }
        assert!(s.labels().keys().all(|&i| i < s.frame_count()));
    }
}
