//! `sudav fly --drone 127.0.0.1 --model M` in a real pseudo-terminal against the in-process
//! emulator on loopback ports: while the model flies forward the screen shows the camera in
//! half-blocks, the yaw bar and the drone's status (control state, battery, altitude, frame
//! rate, navdata and video age); q still lands, and the alternate screen is left before the
//! summary. And `fly --sim --model --view`: the same view of the simulator, in real time.

use crate::common::emulator::drone_args;
use expectrl::{Eof, Regex};
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;
use sudav::emulator::state::{Battery, EmulatedDroneSettings, Major};
use sudav::emulator::{Emulator, EmulatorConfig, EmulatorHandle, Ports};
use sudav::sim::SimSettings;

use crate::common::sim::{open_forest, TempDir};

/// The emulator with a battery that stays at 77 %, so the view's value is known.
fn emulator() -> EmulatorHandle {
    let settings = SimSettings::default();
    Emulator::start(EmulatorConfig {
        ports: Ports::ephemeral(),
        forest: Some(Arc::new(open_forest(&settings))),
        sim: settings,
        drone: EmulatedDroneSettings {
            battery: Battery {
                start_pct: 77.0,
                drain_pct_per_s: 0.0,
                ..Battery::default()
            },
            ..EmulatedDroneSettings::default()
        },
        ..EmulatorConfig::default()
    })
    .unwrap()
}

fn group(c: &expectrl::Captures, i: usize) -> String {
    String::from_utf8_lossy(c.get(i).expect("a capture group")).to_string()
}

#[test]
fn fly_drone_shows_the_camera_and_the_drone_status_while_flying_and_q_lands() {
    let tmp = TempDir::new("fly-view");
    let model = tmp.0.join("model");
    crate::common::sim::tiny_model().save(&model).unwrap();
    let emu = emulator();
    let p = emu.ports();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sudav"));
    cmd.arg("fly")
        .args(drone_args(&p))
        .arg("--model")
        .arg(&model)
        .args(["--start-now", "--altitude", "0.5", "--pitch", "0.1"])
        .args(["--max-seconds", "60"]);
    let mut s = expectrl::Session::spawn(cmd).unwrap();
    s.get_process_mut().set_window_size(100, 40).unwrap();
    s.set_expect_timeout(Some(Duration::from_secs(40)));
    s.expect("forward: q or Esc lands, ! cuts the motors")
        .unwrap();
    // The view: the alternate screen, the camera, the yaw bar, the flight's line.
    s.expect("\x1b[?1049h").unwrap();
    s.expect("\u{2580}").unwrap();
    s.expect(Regex(r"yaw [+-][01]\.[0-9]{2} \[[-#]*\|[-#]*\]"))
        .unwrap();
    s.expect(Regex(
        "FORWARD  frame [1-9][0-9]*  t [0-9]+\\.[0-9] s  pilot model",
    ))
    .unwrap();
    // The drone's line, once the frame rate of a full second is known.
    let line = s
        .expect(Regex(
            r"(FLYING|HOVERING)  battery 77 %  altitude ([0-9]+\.[0-9]{2}) m  ([0-9]+\.[0-9]) fps  navdata ([0-9]+\.[0-9]{2}) s  video ([0-9]+\.[0-9]{2}) s",
        ))
        .unwrap();
    let altitude: f64 = group(&line, 2).parse().unwrap();
    let fps: f64 = group(&line, 3).parse().unwrap();
    let navdata_age: f64 = group(&line, 4).parse().unwrap();
    let video_age: f64 = group(&line, 5).parse().unwrap();
    // The emulator takes off to 1 m and holds its height (0.5 m was asked: no descent).
    let z = emu.status().pose.z_m;
    assert!(
        (altitude - z).abs() < 0.1 && altitude > 0.5,
        "the drone's altitude {z:.2} m shown as {altitude} m"
    );
    assert!(fps > 3.0 && fps < 100.0, "frames flown per second: {fps}");
    assert!(navdata_age < 0.5, "navdata flowing: {navdata_age} s");
    assert!(video_age < 1.0, "video flowing: {video_age} s");
    // The camera in half-blocks: a full row of cells (a 320-wide frame fits 100 columns).
    let frame = s.expect(Regex("(\u{2580}[^\r\n]*){50}")).unwrap();
    assert!(!frame.is_empty());
    assert!(
        matches!(emu.status().major, Major::Flying | Major::Hovering),
        "still in the air"
    );
    s.send("q").unwrap();
    let out = s.expect(Eof).unwrap();
    let mut bytes = out.before().to_vec();
    for m in out.matches() {
        bytes.extend_from_slice(m);
    }
    let tail = String::from_utf8_lossy(&bytes).to_string();
    let end: String = {
        let chars: Vec<char> = tail.chars().collect();
        chars[chars.len().saturating_sub(1500)..].iter().collect()
    };
    assert_eq!(emu.status().major, Major::Landed, "q landed: {end}");
    let left = tail
        .rfind("\x1b[?1049l")
        .expect("left the alternate screen");
    let summary = tail.find("flight: ").expect("the summary");
    assert!(left < summary, "the view ended before the summary: {end}");
    assert!(tail.contains("ending: stopped, landed"), "{end}");
}

/// `sudav fly --sim --model M --view` in a pseudo-terminal: the camera, the yaw bar, the
/// position and the frame rate while it flies in real time; q ends the flight (ending
/// `stopped` in the table) and the alternate screen is left before the table.
#[test]
fn fly_sim_view_shows_the_flight_and_q_ends_it() {
    let tmp = TempDir::new("fly-sim-view");
    let model = tmp.0.join("model");
    crate::common::sim::tiny_model().save(&model).unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sudav"));
    cmd.args(["fly", "--sim", "--view", "--model"]).arg(&model);
    let mut s = expectrl::Session::spawn(cmd).unwrap();
    s.get_process_mut().set_window_size(100, 40).unwrap();
    s.set_expect_timeout(Some(Duration::from_secs(30)));
    s.expect("\x1b[?1049h").unwrap();
    s.expect(Regex("(\u{2580}[^\r\n]*){50}")).unwrap();
    s.expect(Regex(r"yaw [+-][01]\.[0-9]{2} \[[-#]*\|[-#]*\]"))
        .unwrap();
    s.expect(Regex(
        r"FLYING  frame [1-9][0-9]*  t [0-9]+\.[0-9] s  x [0-9]+\.[0-9] m  y -?[0-9]+\.[0-9] m  pilot model",
    ))
    .unwrap();
    // Real time: the control rate of the simulator (15 Hz), not thousands of frames a second.
    let line = s.expect(Regex(r"simulator  ([0-9]+\.[0-9]) fps")).unwrap();
    let fps: f64 = group(&line, 1).parse().unwrap();
    assert!(
        (10.0..=17.0).contains(&fps),
        "paced at the control rate: {fps}"
    );
    s.send("q").unwrap();
    let out = s.expect(Eof).unwrap();
    let mut bytes = out.before().to_vec();
    for m in out.matches() {
        bytes.extend_from_slice(m);
    }
    let tail = String::from_utf8_lossy(&bytes).to_string();
    let left = tail
        .rfind("\x1b[?1049l")
        .expect("left the alternate screen");
    let table = tail.find("total: 1 forests").expect("the table");
    assert!(left < table, "{tail}");
    assert!(tail.contains("stopped"), "the flight ended by q: {tail}");
}

/// `fly --drone --window` with OpenCV's window on Qt's offscreen platform: the window view
/// draws every status line while the model flies (stdout is a pipe), and the flight lands.
/// Without any display the flag is refused before anything connects (no emulator at all).
#[test]
fn fly_drone_window_flies_offscreen_and_without_a_display_is_refused_on_the_ground() {
    let tmp = TempDir::new("fly-window");
    let model = tmp.0.join("model");
    crate::common::sim::tiny_model().save(&model).unwrap();
    let emu = emulator();
    let p = emu.ports();
    let fly = |env: &[(&str, &str)], unset: &[&str]| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_sudav"));
        cmd.arg("fly")
            .args(drone_args(&p))
            .arg("--model")
            .arg(&model)
            .args(["--start-now", "--window", "--max-seconds", "3"])
            .args(["--altitude", "0.5"])
            .stdin(std::process::Stdio::null());
        for v in unset {
            cmd.env_remove(v);
        }
        for (k, v) in env {
            cmd.env(k, v);
        }
        cmd.output().unwrap()
    };
    let out = fly(&[("QT_QPA_PLATFORM", "offscreen")], &[]);
    let log = format!(
        "{:?}\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{log}");
    assert!(log.contains("ending: timeout, landed"), "{log}");
    assert_eq!(emu.status().major, Major::Landed, "{log}");
    let takeoffs = emu.status().flat_trims;

    let out = fly(&[], &["DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--window needs a display"), "{err}");
    assert!(
        !err.contains("connecting"),
        "refused before connecting: {err}"
    );
    assert_eq!(emu.status().flat_trims, takeoffs, "no second flight");
}
