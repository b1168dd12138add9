//! `sudav record --drone 127.0.0.1 --pilot keyboard` end to end against the in-process emulator
//! on loopback ports, a person at the keyboard of a real pseudo-terminal: take-off, the start key,
//! steering right, q lands; the session's labels are the pilot's yaw. And `--pilot expert` is
//! refused on a drone.

use crate::common::emulator::drone_args;
use expectrl::{Eof, Regex};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use sudav::emulator::state::Major;
use sudav::emulator::EmulatorHandle;
use sudav::session::{Pilot, Session, Source};

/// The binary under test (`SUDAV_BIN` overrides it, as in record_cli.rs).
fn bin() -> String {
    std::env::var("SUDAV_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_sudav").to_string())
}

/// The emulator in a forest with a few trunks well off the flight line.
fn emulator() -> EmulatorHandle {
    crate::common::emulator::in_open_forest()
}

fn record_cmd(emu: &EmulatorHandle, pilot: &str, dir: &std::path::Path) -> Command {
    let p = emu.ports();
    let mut cmd = Command::new(bin());
    cmd.arg("record")
        .args(drone_args(&p))
        .args([
            "--pilot",
            pilot,
            "--altitude",
            "0.5",
            "--pitch",
            "0.2",
            "-o",
        ])
        .arg(dir);
    cmd
}

#[test]
fn a_person_flies_the_drone_with_the_keyboard_in_a_pty_and_q_lands() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("flight");
    let emu = emulator();
    let (x0, h0) = {
        let st = emu.status();
        (st.pose.x_m, st.pose.heading_rad)
    };
    let done = AtomicBool::new(false);
    let (tail, airborne, max_x, max_heading) = std::thread::scope(|s| {
        let watcher = s.spawn(|| {
            let (mut airborne, mut max_x, mut max_h) = (false, f64::MIN, f64::MIN);
            while !done.load(Ordering::SeqCst) {
                let st = emu.status();
                airborne |= matches!(st.major, Major::Flying | Major::Hovering);
                max_x = max_x.max(st.pose.x_m);
                max_h = max_h.max(st.pose.heading_rad);
                std::thread::sleep(Duration::from_millis(20));
            }
            (airborne, max_x, max_h)
        });
        let mut p = expectrl::Session::spawn(record_cmd(&emu, "keyboard", &dir)).unwrap();
        p.get_process_mut().set_window_size(100, 40).unwrap();
        p.set_expect_timeout(Some(Duration::from_secs(40)));
        // Take-off and climb, then hovering until the start key.
        p.expect("space or Enter starts forward flight").unwrap();
        p.send(" ").unwrap();
        // The cockpit: the camera view, the yaw bar and the status, flying forward.
        p.expect(Regex("FORWARD  frame [1-9]")).unwrap();
        p.expect("\u{2580}").unwrap();
        // The drone's line beside the cockpit's: control state, battery and altitude.
        p.expect(Regex(
            r"(FLYING|HOVERING)  battery [0-9]{1,3} %  altitude [0-9]+\.[0-9]{2} m  ",
        ))
        .unwrap();
        p.send("\x1b[C\x1b[C").unwrap(); // right, right
        p.expect("yaw +0.40").unwrap();
        p.expect(Regex("FORWARD  frame [2-9][0-9] ")).unwrap();
        p.send("\x1b[C").unwrap();
        p.expect(Regex("FORWARD  frame [4-9][0-9] ")).unwrap();
        // Space: hover (forward flight off) for a while, then forward again: hover frames.
        // (Reading the screen as it goes: a full pty would hold the cockpit's drawing.)
        p.send(" ").unwrap();
        for _ in 0..20 {
            p.expect("HOVERING (space: forward)  frame").unwrap();
        }
        p.send(" ").unwrap();
        for _ in 0..5 {
            p.expect(Regex("FORWARD  frame [0-9]+ ")).unwrap();
        }
        p.send("q").unwrap();
        let out = p.expect(Eof).unwrap();
        let mut bytes = out.before().to_vec();
        for m in out.matches() {
            bytes.extend_from_slice(m);
        }
        done.store(true, Ordering::SeqCst);
        let (airborne, max_x, max_h) = watcher.join().unwrap();
        (
            String::from_utf8_lossy(&bytes).to_string(),
            airborne,
            max_x,
            max_h,
        )
    });
    let end: String = {
        let chars: Vec<char> = tail.chars().collect();
        chars[chars.len().saturating_sub(1500)..].iter().collect()
    };
    assert!(airborne, "the emulator never flew: {end}");
    assert_eq!(emu.status().major, Major::Landed, "q landed: {end}");
    assert!(emu.status().flat_trims > 0, "flat trim on the ground");
    assert!(max_x > x0 + 0.3, "flew forward: {x0:.2} -> {max_x:.2}");
    assert!(
        max_heading > h0 + 0.05,
        "turned right: {h0:.3} -> {max_heading:.3}"
    );
    assert!(tail.contains("\x1b[?1049l"), "left the alternate screen");
    assert!(tail.contains("ending: stopped, landed"), "{end}");

    let s = Session::open(&dir).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.meta.source, Source::Drone);
    assert_eq!(
        s.meta.pilot,
        Pilot::Human {
            device: Some("keyboard".into())
        }
    );
    let n = s.frame_count();
    assert!(n >= 40, "{n} frames");
    let f = s.load_frame(n - 1).unwrap();
    assert_eq!((f.width, f.height), (320, 240));
    assert!(
        f.data.iter().any(|&p| p != f.data[0]),
        "a decoded camera view"
    );
    // navdata.csv marks each frame's flight phase; only forward frames are labelled, with the
    // pilot's yaw, which is what was flown. Hover frames (space) are recorded, unlabelled.
    let nav = std::fs::read_to_string(dir.join("navdata.csv")).unwrap();
    let header: Vec<&str> = nav.lines().next().unwrap().split(',').collect();
    let col = header
        .iter()
        .position(|c| *c == "phase")
        .expect("a phase column");
    let phases: Vec<String> = nav
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(col).unwrap().to_string())
        .collect();
    assert_eq!(phases.len(), n);
    let hover = phases.iter().filter(|p| *p == "hover").count();
    assert!(
        hover >= 5,
        "hover frames while forward flight was off: {hover}"
    );
    assert!(phases.iter().all(|p| p == "hover" || p == "forward"));
    assert_eq!(
        s.labels().len(),
        n - hover,
        "labels only for forward frames"
    );
    for r in s.flown() {
        assert_eq!(r.source, "human");
        match s.labels().get(&r.frame) {
            Some(l) => {
                assert_eq!(phases[r.frame], "forward", "frame {}", r.frame);
                assert_eq!(l.yaw, r.yaw_flown, "frame {}", r.frame);
                assert_eq!(l.labeller, "human");
            }
            None => assert_eq!(phases[r.frame], "hover", "frame {} unlabelled", r.frame),
        }
    }
    assert!(
        (s.flown()[0].yaw_flown).abs() < 1e-6,
        "no steering before the presses"
    );
    assert!(
        s.flown()
            .iter()
            .any(|r| (r.yaw_flown - 0.4).abs() < 1e-6 || r.yaw_flown > 0.45),
        "the presses were flown"
    );
    // navdata.csv: one row per frame.
    let nav = std::fs::read_to_string(dir.join("navdata.csv")).unwrap();
    assert_eq!(nav.lines().count() - 1, n, "{nav}");
    let meta = std::fs::read_to_string(dir.join("session.json")).unwrap();
    assert!(meta.contains("\"stopped\""), "{meta}");
}

/// `sudav record --drone 127.0.0.1 --pilot PILOT -o DIR` without a terminal (port 9: nothing
/// answers, and nothing should be sent before the refusal).
fn record_refused(dir: &std::path::Path, pilot: &str) -> std::process::Output {
    Command::new(bin())
        .args(["record", "--drone", "127.0.0.1", "--pilot", pilot])
        .args(["--at-port", "9", "-o"])
        .arg(dir)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

#[test]
fn the_expert_pilot_is_refused_on_a_drone() {
    let tmp = tempfile::tempdir().unwrap();
    let out = record_refused(&tmp.path().join("x"), "expert");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("error: --pilot expert") && err.contains("a real drone has none"),
        "{err}"
    );
    assert!(!tmp.path().join("x").exists(), "nothing was recorded");
    // A person needs a terminal; without one the flight is refused before connecting.
    let out = record_refused(&tmp.path().join("y"), "keyboard");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("needs a terminal"), "{err}");
}

/// A terminal that goes away (SIGHUP), a `kill` (SIGTERM, SIGQUIT) or a closed pipe (SIGPIPE)
/// during `record --drone`: the drone lands by command and the session is closed with its
/// ending.
fn record_signal_lands(signal: i32) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("flight");
    let emu = emulator();
    let mut p = expectrl::Session::spawn(record_cmd(&emu, "keyboard", &dir)).unwrap();
    p.get_process_mut().set_window_size(100, 40).unwrap();
    p.set_expect_timeout(Some(Duration::from_secs(40)));
    p.expect("space or Enter starts forward flight").unwrap();
    p.send(" ").unwrap();
    p.expect(Regex("FORWARD  frame [1-9][0-9] ")).unwrap();
    assert_eq!(emu.status().land_commands, 0);
    let pid = p.get_process().pid().as_raw();
    // SAFETY: sends a signal to our own child process; no memory is involved.
    assert_eq!(unsafe { libc::kill(pid, signal) }, 0);
    p.expect(Eof).unwrap();
    let t0 = std::time::Instant::now();
    while emu.status().major != Major::Landed && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let st = emu.status();
    assert!(st.land_commands >= 1, "a land command reached the emulator");
    assert_eq!(st.major, Major::Landed);
    let s = Session::open(&dir).unwrap();
    assert!(s.frame_count() > 0);
    assert_eq!(s.meta.ending, Some(sudav::flight::Ending::Stopped));
}

#[test]
fn record_drone_lands_on_sighup() {
    record_signal_lands(libc::SIGHUP);
}

#[test]
fn record_drone_lands_on_sigterm() {
    record_signal_lands(libc::SIGTERM);
}

#[test]
fn record_drone_lands_on_sigquit() {
    record_signal_lands(libc::SIGQUIT);
}

#[test]
fn record_drone_lands_on_sigpipe() {
    record_signal_lands(libc::SIGPIPE);
}
