//! `sudav fly --drone 127.0.0.1 --model M` end to end against the in-process emulator on
//! loopback ports: take-off, forward flight with a real (tiny) model steering, landing, the
//! session with decoded frames and navdata.csv; a landing when navdata goes silent, and a hover
//! while the video is silent.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::common::emulator::drone_args;
use crate::common::sim::{open_forest, TempDir};
use sudav::emulator::state::Major;
use sudav::emulator::{Emulator, EmulatorConfig, EmulatorHandle, Ports, Silence};
use sudav::session::{Session, Source};
use sudav::sim::SimSettings;

fn tiny_model(dir: &Path) -> PathBuf {
    let mdir = dir.join("model");
    crate::common::sim::tiny_model().save(&mdir).unwrap();
    mdir
}

fn emulator(navdata_silence: Option<Silence>) -> EmulatorHandle {
    emulator_silent(navdata_silence, None)
}

fn emulator_silent(
    navdata_silence: Option<Silence>,
    video_silence: Option<Silence>,
) -> EmulatorHandle {
    let settings = SimSettings::default();
    Emulator::start(EmulatorConfig {
        ports: Ports::ephemeral(),
        forest: Some(Arc::new(open_forest(&settings))),
        sim: settings,
        navdata_silence,
        video_silence,
        ..EmulatorConfig::default()
    })
    .unwrap()
}

/// `sudav fly --drone 127.0.0.1 ...` against `emu`; kills it after `limit`.
fn fly(emu: &EmulatorHandle, model: &Path, out: &Path, extra: &[&str], limit: Duration) -> Output {
    let p = emu.ports();
    let child = Command::new(env!("CARGO_BIN_EXE_sudav"))
        .arg("fly")
        .args(drone_args(&p))
        .arg("--model")
        .arg(model)
        .arg("-o")
        .arg(out)
        .arg("--start-now")
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_with_limit(child, limit)
}

fn wait_with_limit(mut child: Child, limit: Duration) -> Output {
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "sudav fly did not finish within {limit:?}\nstdout:\n{}\nstderr:\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Watches the emulator while `f` runs: (whether it was airborne, the furthest x reached).
fn watching<T>(emu: &EmulatorHandle, f: impl FnOnce() -> T) -> (T, bool, f64) {
    let done = AtomicBool::new(false);
    std::thread::scope(|s| {
        let watcher = s.spawn(|| {
            let (mut airborne, mut max_x) = (false, f64::MIN);
            while !done.load(Ordering::SeqCst) {
                let st = emu.status();
                airborne |= matches!(st.major, Major::Flying | Major::Hovering);
                max_x = max_x.max(st.pose.x_m);
                std::thread::sleep(Duration::from_millis(20));
            }
            (airborne, max_x)
        });
        let out = f();
        done.store(true, Ordering::SeqCst);
        let (airborne, max_x) = watcher.join().unwrap();
        (out, airborne, max_x)
    })
}

fn text(out: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

#[test]
fn fly_drone_takes_off_flies_the_model_forward_and_lands() {
    let tmp = TempDir::new("fly-e2e");
    let model = tiny_model(&tmp.0);
    let emu = emulator(None);
    let x0 = emu.status().pose.x_m;
    let session_dir = tmp.0.join("flight");
    let (out, airborne, max_x) = watching(&emu, || {
        fly(
            &emu,
            &model,
            &session_dir,
            &["--max-seconds", "4", "--altitude", "1.0", "--pitch", "0.2"],
            Duration::from_secs(40),
        )
    });
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    let st = emu.status();
    assert!(airborne, "the emulator never flew\n{log}");
    assert_eq!(st.major, Major::Landed, "landed again at the end\n{log}");
    assert!(st.flat_trims > 0, "flat trim on the ground\n{log}");
    assert!(
        max_x > x0 + 0.3,
        "flew forward: x {x0:.2} -> {max_x:.2}\n{log}"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("ending: timeout, landed"), "{log}");
    assert!(stdout.contains("frame -> PCMD latency: mean"), "{log}");
    // Not a terminal: no view, the progress lines as they were.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stdout.contains("\x1b[?1049h") && !stderr.contains("\x1b[?1049h"),
        "{log}"
    );
    assert!(!stdout.contains('\u{2580}'), "no camera view in a pipe");
    assert!(
        stderr.contains("forward: q or Esc lands, ! cuts the motors"),
        "{log}"
    );

    let s = Session::open(&session_dir).unwrap();
    assert_eq!(s.meta.source, Source::Drone);
    assert!(s.frame_count() >= 10, "{} frames\n{log}", s.frame_count());
    let f = s.load_frame(s.frame_count() - 1).unwrap();
    assert_eq!((f.width, f.height), (320, 240));
    assert!(
        f.data.iter().any(|&p| p != f.data[0]),
        "a decoded camera view, not a blank frame"
    );
    let yaws: Vec<f32> = s.flown().iter().map(|r| r.yaw_flown).collect();
    assert!(yaws.iter().all(|y| (-1.0..=1.0).contains(y)));
    assert!(
        yaws.iter().any(|&y| y != 0.0),
        "the model steered: {yaws:?}"
    );
    // navdata.csv: a row per recorded frame, numbered like flown.csv, flying while recorded.
    let nav = std::fs::read_to_string(session_dir.join("navdata.csv")).unwrap();
    let rows: Vec<Vec<&str>> = nav
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), s.frame_count(), "{nav}");
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0], i.to_string());
        assert_eq!(r.len(), 15, "{nav}");
        assert_eq!(r[14], "forward", "flight phase of row {i}");
        let alt: f64 = r[4].parse().unwrap();
        assert!(alt > 0.3, "airborne in row {i}: {alt} m\n{nav}");
        assert!(
            matches!(r[5], "FLYING" | "HOVERING"),
            "control state in row {i}: {}",
            r[5]
        );
    }
}

#[test]
fn fly_drone_lands_when_navdata_goes_silent() {
    let tmp = TempDir::new("fly-e2e-silent");
    let model = tiny_model(&tmp.0);
    // Navdata stops 4 s after the take-off command (climb done, flying forward) for 4 s: the
    // client hovers after 0.5 s, lands after 2 s; the emulator keeps obeying AT commands.
    let emu = emulator(Some(Silence {
        after_takeoff_s: 4.0,
        duration_s: Some(4.0),
    }));
    let session_dir = tmp.0.join("flight");
    let (out, airborne, _) = watching(&emu, || {
        fly(
            &emu,
            &model,
            &session_dir,
            &["--max-seconds", "20", "--altitude", "0.5"],
            Duration::from_secs(40),
        )
    });
    let log = text(&out);
    assert!(airborne, "{log}");
    assert!(
        !out.status.success(),
        "a lost link is a failed flight\n{log}"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stdout.contains("ending: link lost"), "{log}");
    assert!(stdout.contains("safety landing: navdata lost"), "{log}");
    assert!(stderr.contains("link to the drone failed"), "{log}");
    assert_eq!(emu.status().major, Major::Landed, "{log}");
    let s = Session::open(&session_dir).unwrap();
    assert!(s.frame_count() >= 1, "{log}");
    let meta = std::fs::read_to_string(session_dir.join("session.json")).unwrap();
    assert!(meta.contains("\"link_lost\""), "{meta}");
}

#[test]
fn fly_drone_hovers_while_the_video_is_silent_and_flies_on_when_it_returns() {
    let tmp = TempDir::new("fly-e2e-video-silent");
    let model = tiny_model(&tmp.0);
    // The video stops 4 s after the take-off command (flying forward by then) for 2.5 s: the
    // client hovers from 0.5 s of silence until frames come back, then flies on.
    let emu = emulator_silent(
        None,
        Some(Silence {
            after_takeoff_s: 4.0,
            duration_s: Some(2.5),
        }),
    );
    let session_dir = tmp.0.join("flight");
    let done = AtomicBool::new(false);
    let (out, samples) = std::thread::scope(|s| {
        let watcher = s.spawn(|| {
            let t0 = Instant::now();
            let mut samples = Vec::new();
            while !done.load(Ordering::SeqCst) {
                samples.push((t0.elapsed().as_secs_f64(), emu.status().major));
                std::thread::sleep(Duration::from_millis(20));
            }
            samples
        });
        let out = fly(
            &emu,
            &model,
            &session_dir,
            &["--max-seconds", "10", "--altitude", "0.5", "--pitch", "0.2"],
            Duration::from_secs(40),
        );
        done.store(true, Ordering::SeqCst);
        (out, watcher.join().unwrap())
    });
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert_eq!(emu.status().major, Major::Landed, "{log}");
    // After forward flight began: a hover of at least a second (the silence), then flight again.
    let first_flying = samples
        .iter()
        .position(|s| s.1 == Major::Flying)
        .expect("never flew forward");
    let (mut longest, mut start, mut flying_after) = (0.0f64, None, false);
    for &(t, major) in &samples[first_flying..] {
        match (major, start) {
            (Major::Hovering, None) => start = Some(t),
            (Major::Hovering, Some(_)) => {}
            (m, Some(t0)) => {
                longest = longest.max(t - t0);
                start = None;
                flying_after |= m == Major::Flying && t - t0 >= 1.0;
            }
            (m, None) => flying_after |= m == Major::Flying && longest >= 1.0,
        }
    }
    assert!(
        longest >= 1.0,
        "no hover of a second during the video silence (longest {longest:.2} s)\n{log}"
    );
    assert!(longest < 4.0, "hovered too long: {longest:.2} s\n{log}");
    assert!(flying_after, "flew on when the video returned\n{log}");
}

#[test]
fn drone_observations_carry_the_navdata_heading_from_the_first_frame() {
    use sudav::drone::client::DroneConfig;
    use sudav::drone::vehicle::{DroneSettings, DroneVehicle};
    use sudav::flight::{Step, Vehicle};

    let emu = emulator(None);
    let p = emu.ports();
    assert!(p.ip.is_loopback(), "loopback only");
    let settings = DroneSettings {
        config: DroneConfig {
            address: p.ip,
            at_port: p.at,
            navdata_port: p.navdata,
            video_port: p.video,
            ..DroneConfig::default()
        },
        forward_pitch: 0.05,
        altitude_m: 0.0,
        ..DroneSettings::default()
    };
    let mut v = DroneVehicle::connect(settings).unwrap();
    v.takeoff().unwrap();
    let first = v.observe().unwrap();
    let emu_h0 = emu.status().pose.heading_rad;
    assert_eq!(first.heading_rad, Some(0.0), "heading 0 at the first frame");
    // Turn right at half the yaw rate for about a second: the heading grows, clockwise positive
    // like the simulator's, in radians.
    let t0 = Instant::now();
    let mut last = first;
    while t0.elapsed() < Duration::from_millis(1000) {
        assert_eq!(v.command(0.5).unwrap(), Step::Continue);
        last = v.observe().unwrap();
    }
    let h = last.heading_rad.expect("a heading");
    let turned = sudav::geometry::wrap_pi_keep_minus_pi(emu.status().pose.heading_rad - emu_h0);
    assert!(h > 0.3 && h < 1.5, "heading after a right turn: {h}");
    // navdata lags the emulator's pose by up to a packet (1/15 s of turning at 0.75 rad/s).
    assert!(
        (turned - h).abs() < 0.15,
        "emulator turned {turned}, navdata heading {h}"
    );
    assert!(last.pose.is_none());
    v.land().unwrap();
}
