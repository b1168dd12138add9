//! A reader or a terminal that goes away: a closed stdout or stderr (`sudav ... | true`) ends a
//! command quietly instead of a panic, and a drone flight ended by SIGHUP, SIGTERM, SIGQUIT,
//! SIGINT, SIGPIPE or a closed
//! pipe still lands the drone (the emulator sees a land command) and closes its session.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::common::emulator::drone_args;
use crate::common::sim::{open_forest, TempDir};
use sudav::emulator::state::Major;
use sudav::emulator::{Emulator, EmulatorConfig, EmulatorHandle, Ports};
use sudav::session::Session;
use sudav::sim::SimSettings;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
}

fn text(out: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Waits for `child` to end (killing it after `limit`); its stderr, if piped.
fn wait(mut child: Child, limit: Duration) -> Output {
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!("sudav did not end within {limit:?}\n{}", text(&out));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// Runs `sudav args` with its stdout a pipe whose reader is already gone.
fn with_closed_stdout(args: &[&str]) -> Output {
    let mut child = bin()
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    wait(child, Duration::from_secs(120))
}

fn assert_quiet(out: &Output) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{}", text(out));
    assert!(!err.contains("failed printing"), "{}", text(out));
    assert!(
        out.status.success(),
        "a closed reader is no failure\n{}",
        text(out)
    );
}

#[test]
fn fly_sim_into_a_closed_pipe_exits_quietly() {
    let out = with_closed_stdout(&["fly", "--sim", "--expert", "--forests", "1", "--no-frames"]);
    assert_quiet(&out);
    let out = with_closed_stdout(&[
        "fly",
        "--sim",
        "--expert",
        "--forests",
        "1",
        "--no-frames",
        "--json",
    ]);
    assert_quiet(&out);
}

#[test]
fn train_into_a_closed_pipe_exits_quietly() {
    let tmp = TempDir::new("closed-train");
    let x: Vec<f32> = (0..40).map(|i| (i as f32 * 0.37).sin()).collect();
    let y: Vec<f64> = (0..10)
        .map(|i| (i as f64 * 0.2) - 1.0)
        .map(|v| v.clamp(-1.0, 1.0))
        .collect();
    let xp = tmp.0.join("x.npy");
    let yp = tmp.0.join("y.npy");
    sudav::npy::write(&xp, &[10, 4], &x, sudav::npy::Order::C).unwrap();
    sudav::npy::write(&yp, &[10], &y, sudav::npy::Order::C).unwrap();
    let model = tmp.0.join("m");
    let out = with_closed_stdout(&[
        "train",
        xp.to_str().unwrap(),
        "--labels",
        yp.to_str().unwrap(),
        "-o",
        model.to_str().unwrap(),
    ]);
    assert_quiet(&out);
    assert!(
        model.join("model.json").exists(),
        "the model is saved all the same"
    );
    // A command whose error message goes to a closed stderr exits non-zero without a panic.
    let mut child = bin()
        .args(["train", "/no/such/session", "-o"])
        .arg(tmp.0.join("m2"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take());
    let out = wait(child, Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(1), "{}", text(&out));
}

fn emulator() -> EmulatorHandle {
    let settings = SimSettings::default();
    Emulator::start(EmulatorConfig {
        ports: Ports::ephemeral(),
        forest: Some(Arc::new(open_forest(&settings))),
        sim: settings,
        ..EmulatorConfig::default()
    })
    .unwrap()
}

fn tiny_model(dir: &Path) -> PathBuf {
    let mdir = dir.join("model");
    crate::common::sim::tiny_model().save(&mdir).unwrap();
    mdir
}

/// `sudav fly --drone` against `emu` for at most `seconds` of forward flight.
fn fly_drone(emu: &EmulatorHandle, model: &Path, out: &Path, seconds: &str) -> Command {
    let p = emu.ports();
    let mut cmd = bin();
    cmd.arg("fly")
        .args(drone_args(&p))
        .arg("--model")
        .arg(model)
        .arg("-o")
        .arg(out)
        .args(["--start-now", "--max-seconds", seconds, "--pitch", "0.05"])
        .stdin(Stdio::null());
    cmd
}

/// Waits until the emulated drone flies (or fails the test after `limit`).
fn wait_airborne(emu: &EmulatorHandle, child: &mut Child, limit: Duration) {
    let t0 = Instant::now();
    while !matches!(emu.status().major, Major::Flying | Major::Hovering) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "sudav ended before the drone flew"
        );
        assert!(t0.elapsed() < limit, "the drone never took off");
        std::thread::sleep(Duration::from_millis(20));
    }
    // Airborne for a moment: some frames are recorded.
    std::thread::sleep(Duration::from_millis(1500));
}

/// Checks that the flight landed by command and that the session was closed with its ending.
fn assert_landed_and_closed(emu: &EmulatorHandle, session: &Path, ending: &str, log: &str) {
    let t0 = Instant::now();
    while emu.status().major != Major::Landed && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let st = emu.status();
    assert!(
        st.land_commands >= 1,
        "no land command reached the emulator\n{log}"
    );
    assert_eq!(st.major, Major::Landed, "{log}");
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(session.join("session.json")).unwrap())
            .unwrap();
    assert_eq!(meta["ending"], ending, "session.json has its ending\n{log}");
    let s = Session::open(session).unwrap();
    assert!(s.frame_count() > 0, "{log}");
}

fn signal_ends_the_flight_with_a_landing(signal: i32, name: &str) {
    let tmp = TempDir::new(&format!("drone-{name}"));
    let model = tiny_model(&tmp.0);
    let emu = emulator();
    let session = tmp.0.join("flight");
    let mut child = fly_drone(&emu, &model, &session, "20")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_airborne(&emu, &mut child, Duration::from_secs(30));
    assert_eq!(
        emu.status().land_commands,
        0,
        "not landed before the signal"
    );
    let pid = libc::pid_t::try_from(child.id()).unwrap();
    // SAFETY: sends a signal to our own child process; no memory is involved.
    assert_eq!(unsafe { libc::kill(pid, signal) }, 0);
    let out = wait(child, Duration::from_secs(30));
    let log = text(&out);
    assert_landed_and_closed(&emu, &session, "stopped", &log);
    assert!(
        !String::from_utf8_lossy(&out.stderr).contains("panicked"),
        "{log}"
    );
}

#[test]
fn sighup_lands_the_drone_and_closes_the_session() {
    signal_ends_the_flight_with_a_landing(libc::SIGHUP, "hup");
}

#[test]
fn sigterm_lands_the_drone_and_closes_the_session() {
    signal_ends_the_flight_with_a_landing(libc::SIGTERM, "term");
}

#[test]
fn sigquit_lands_the_drone_and_closes_the_session() {
    signal_ends_the_flight_with_a_landing(libc::SIGQUIT, "quit");
}

#[test]
fn sigint_lands_the_drone_and_closes_the_session() {
    signal_ends_the_flight_with_a_landing(libc::SIGINT, "int");
}

#[test]
fn sigpipe_lands_the_drone_and_closes_the_session() {
    signal_ends_the_flight_with_a_landing(libc::SIGPIPE, "pipe");
}

#[test]
fn a_drone_flight_whose_output_is_closed_lands_and_exits_quietly() {
    let tmp = TempDir::new("drone-closed");
    let model = tiny_model(&tmp.0);
    let emu = emulator();
    let session = tmp.0.join("flight");
    let mut child = fly_drone(&emu, &model, &session, "4")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_airborne(&emu, &mut child, Duration::from_secs(30));
    // The readers go away mid-flight: the "landing" line and the summary fail (EPIPE).
    drop(child.stdout.take());
    drop(child.stderr.take());
    let out = wait(child, Duration::from_secs(40));
    let log = format!("status {:?}", out.status);
    assert!(out.status.success(), "{log}");
    assert_landed_and_closed(&emu, &session, "timeout", &log);
}
