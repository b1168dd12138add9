//! What real flights do, rehearsed against the in-process emulator on loopback (issue 11): a
//! drone left in emergency after a crash (fly clears it and flies), a drone whose video codec is
//! not H.264 and one with a low battery (the pre-flight gate refuses the take-off, and `sudav
//! check` fails naming the same rule), Wi-Fi stalls of navdata of 1 s (hover, then fly on) and
//! 3 s (land), and `q` during the take-off (a landing asked for, exit 0).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::common::emulator::drone_args;
use crate::common::sim::{open_forest, TempDir};
use sudav::emulator::state::{EmulatedDroneSettings, Major};
use sudav::emulator::{Emulator, EmulatorConfig, EmulatorHandle, Impairments, Ports, Silence};
use sudav::session::Session;
use sudav::sim::SimSettings;

/// State bit 31 (ARDRONE_EMERGENCY_MASK) and bit 22 (ARDRONE_CUTOUT_MASK) of the SDK's
/// `ardrone_api.h`, written here independently of the crate's constants.
const SDK_EMERGENCY: u32 = 1 << 31;
const SDK_CUTOUT: u32 = 1 << 22;

fn tiny_model(dir: &Path) -> PathBuf {
    let mdir = dir.join("model");
    crate::common::sim::tiny_model().save(&mdir).unwrap();
    mdir
}

fn start(config: EmulatorConfig) -> EmulatorHandle {
    let settings = SimSettings::default();
    Emulator::start(EmulatorConfig {
        ports: Ports::ephemeral(),
        forest: Some(Arc::new(open_forest(&settings))),
        sim: settings,
        ..config
    })
    .unwrap()
}

/// `sudav fly --drone 127.0.0.1 --model M -o OUT --start-now EXTRA` against `emu`.
fn fly(emu: &EmulatorHandle, model: &Path, out: &Path, extra: &[&str]) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_sudav"))
        .arg("fly")
        .args(drone_args(&emu.ports()))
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
    wait_with_limit(child, Duration::from_secs(60))
}

/// `sudav check --drone 127.0.0.1 --seconds S` against `emu`.
fn check(emu: &EmulatorHandle, seconds: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
        .arg("check")
        .args(drone_args(&emu.ports()))
        .args(["--seconds", seconds])
        .output()
        .unwrap()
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
            panic!("sudav did not finish within {limit:?}\n{}", text(&out));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn text(out: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Samples the emulator's (seconds, major state, state bits) every 20 ms while `f` runs.
fn sampling<T>(emu: &EmulatorHandle, f: impl FnOnce() -> T) -> (T, Vec<(f64, Major, u32)>) {
    let done = AtomicBool::new(false);
    std::thread::scope(|s| {
        let watcher = s.spawn(|| {
            let t0 = Instant::now();
            let mut samples = Vec::new();
            while !done.load(Ordering::SeqCst) {
                let st = emu.status();
                samples.push((t0.elapsed().as_secs_f64(), st.major, st.state_bits));
                std::thread::sleep(Duration::from_millis(20));
            }
            samples
        });
        let out = f();
        done.store(true, Ordering::SeqCst);
        (out, watcher.join().unwrap())
    })
}

fn airborne(samples: &[(f64, Major, u32)]) -> bool {
    samples
        .iter()
        .any(|s| matches!(s.1, Major::Flying | Major::Hovering))
}

#[test]
fn fly_clears_an_emergency_left_by_a_crash_then_flies() {
    let tmp = TempDir::new("recovery-emergency");
    let model = tiny_model(&tmp.0);
    let emu = start(EmulatorConfig {
        drone: EmulatedDroneSettings {
            start_in_emergency: true,
            ..EmulatedDroneSettings::default()
        },
        ..EmulatorConfig::default()
    });
    // The emulator keeps the emergency while nobody clears it (AT traffic without bit 8 too).
    let bits = emu.status().state_bits;
    assert_eq!(
        bits & (SDK_EMERGENCY | SDK_CUTOUT),
        SDK_EMERGENCY | SDK_CUTOUT
    );
    let (out, samples) = sampling(&emu, || {
        fly(
            &emu,
            &model,
            &tmp.0.join("flight"),
            &["--max-seconds", "2", "--altitude", "0.5"],
        )
    });
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("the drone was in emergency"), "{log}");
    assert!(
        stderr.contains("CUTOUT EMERGENCY"),
        "fault bits named\n{log}"
    );
    assert!(stderr.contains("cleared it on the ground"), "{log}");
    // Cleared on the ground: bit 31 dropped before any take-off, then the drone flew.
    let first_clear = samples
        .iter()
        .position(|s| s.2 & SDK_EMERGENCY == 0)
        .expect("the emergency was never cleared");
    assert!(
        samples[..first_clear]
            .iter()
            .all(|s| s.1 == Major::Default && s.2 & 1 == 0),
        "on the ground and in emergency until cleared"
    );
    assert!(airborne(&samples[first_clear..]), "flew after\n{log}");
    let st = emu.status();
    assert_eq!(st.major, Major::Landed, "{log}");
    assert_eq!(st.state_bits & SDK_EMERGENCY, 0);
}

#[test]
fn the_emulator_keeps_the_emergency_of_a_collision_until_ref_bit_8_clears_it() {
    use sudav::drone::client::{Drone, DroneConfig};
    let emu = start(EmulatorConfig {
        drone: EmulatedDroneSettings {
            start_in_emergency: true,
            ..EmulatedDroneSettings::default()
        },
        video: false,
        ..EmulatorConfig::default()
    });
    let p = emu.ports();
    let drone = Drone::connect(DroneConfig {
        address: p.ip,
        at_port: p.at,
        navdata_port: p.navdata,
        video_port: p.video,
        video: false,
        ..DroneConfig::default()
    })
    .unwrap();
    drone.wait_navdata(Duration::from_secs(5)).unwrap();
    // A second of REF without bit 8: still in emergency.
    std::thread::sleep(Duration::from_secs(1));
    assert_ne!(drone.status().state() & SDK_EMERGENCY, 0);
    assert_eq!(emu.status().major, Major::Default);
    let before = drone
        .clear_emergency(Duration::from_secs(5))
        .unwrap()
        .expect("it was in emergency");
    assert_eq!(
        before & (SDK_EMERGENCY | SDK_CUTOUT),
        SDK_EMERGENCY | SDK_CUTOUT
    );
    assert_eq!(emu.status().major, Major::Landed);
    assert_eq!(emu.status().state_bits & (SDK_EMERGENCY | SDK_CUTOUT), 0);
    // And on a drone that is not in emergency, clearing does nothing.
    assert_eq!(drone.clear_emergency(Duration::from_secs(1)).unwrap(), None);
    drone.shutdown().unwrap();
}

#[test]
fn a_video_codec_other_than_h264_refuses_the_take_off_and_fails_check() {
    let tmp = TempDir::new("recovery-codec");
    let model = tiny_model(&tmp.0);
    // Codec byte 1 is not H.264 (4, parrot_video_encapsulation_t's CODEC_MPEG4_AVC).
    let emu = start(EmulatorConfig {
        pave_codec: 1,
        ..EmulatorConfig::default()
    });
    let (out, samples) = sampling(&emu, || {
        fly(&emu, &model, &tmp.0.join("flight"), &["--max-seconds", "2"])
    });
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("refusing take-off"), "{log}");
    assert!(stderr.contains("video: no H.264 frame decoded"), "{log}");
    assert!(stderr.contains("codec byte 1"), "{log}");
    assert!(
        samples.iter().all(|s| s.1 == Major::Landed && s.2 & 1 == 0),
        "never left the ground\n{log}"
    );
    assert!(emu.status().video_records > 0, "the video did stream");

    let out = check(&emu, "1.5");
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stdout.contains("FAILED video: no H.264 frame decoded"),
        "{log}"
    );
    assert!(!stdout.contains("FAILED battery"), "{log}");
    assert!(stderr.contains("not ready to fly: video"), "{log}");
    assert!(!stdout.trim_end().ends_with("ok"), "{log}");
}

#[test]
fn a_low_battery_fails_check_and_refuses_the_take_off() {
    let tmp = TempDir::new("recovery-battery");
    let model = tiny_model(&tmp.0);
    let mut config = EmulatorConfig::default();
    config.drone.battery.start_pct = 15.0;
    let emu = start(config);
    let out = check(&emu, "1.5");
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("battery: 15 % (LOW)"), "{log}");
    assert!(
        stdout.contains("FAILED battery: 15 % below the 20 % limit"),
        "{log}"
    );
    assert!(!stdout.contains("FAILED video"), "{log}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("not ready to fly: battery"));

    let out = fly(&emu, &model, &tmp.0.join("flight"), &["--max-seconds", "2"]);
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("refusing take-off: battery: 15 %"),
        "{log}"
    );
    assert_eq!(emu.status().flat_trims, 0, "nothing was sent to fly\n{log}");
}

#[test]
fn check_passes_a_ready_emulator_and_fails_when_navdata_dies_mid_window() {
    let emu = start(EmulatorConfig::default());
    let out = check(&emu, "1.5");
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(String::from_utf8_lossy(&out.stdout)
        .trim_end()
        .ends_with("ok"));
    // Navdata goes silent about 1 s into a 2.5 s window: the window is judged whole. The
    // silence is timed from the navdata the new client gets (a slow process start must not
    // put it before the window).
    let before = emu.status().navdata_to;
    let child = Command::new(env!("CARGO_BIN_EXE_sudav"))
        .arg("check")
        .args(drone_args(&emu.ports()))
        .args(["--seconds", "2.5"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    // The new client's wake-up moves the navdata to its socket.
    while emu.status().navdata_to == before && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(1000));
    emu.silence_navdata(true);
    let out = wait_with_limit(child, Duration::from_secs(30));
    let log = text(&out);
    assert!(!out.status.success(), "{log}");
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("FAILED navdata: not flowing"),
        "{log}"
    );
}

/// The longest run of HOVERING after the first FLYING, and whether FLYING came back after it.
fn hover_gap(samples: &[(f64, Major, u32)]) -> (f64, bool) {
    let Some(first) = samples.iter().position(|s| s.1 == Major::Flying) else {
        return (0.0, false);
    };
    let (mut longest, mut start, mut flew_after) = (0.0f64, None, false);
    for &(t, major, _) in &samples[first..] {
        match (major, start) {
            (Major::Hovering, None) => start = Some(t),
            (Major::Hovering, Some(_)) => {}
            (m, Some(t0)) => {
                if m == Major::Flying && t - t0 > longest {
                    longest = t - t0;
                    flew_after = true;
                }
                start = None;
            }
            (_, None) => {}
        }
    }
    (longest, flew_after)
}

fn stalled(stall_s: f64) -> EmulatorHandle {
    start(EmulatorConfig {
        impairments: Impairments {
            // 4 s after the take-off command: climbed and flying forward.
            navdata_stalls: vec![Silence {
                after_takeoff_s: 4.0,
                duration_s: Some(stall_s),
            }],
            ..Impairments::default()
        },
        ..EmulatorConfig::default()
    })
}

#[test]
fn a_one_second_navdata_stall_hovers_then_flies_on() {
    let tmp = TempDir::new("recovery-stall-1");
    let model = tiny_model(&tmp.0);
    let emu = stalled(1.0);
    let dir = tmp.0.join("flight");
    let (out, samples) = sampling(&emu, || {
        fly(
            &emu,
            &model,
            &dir,
            &["--max-seconds", "8", "--altitude", "0.5", "--pitch", "0.2"],
        )
    });
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("ending: timeout, landed"), "{log}");
    assert!(!stdout.contains("safety landing"), "{log}");
    // Hover from 0.5 s of silence to its end (about 0.5 s), then forward flight again.
    let (hover_s, flew_after) = hover_gap(&samples);
    assert!(
        hover_s >= 0.3,
        "hovered during the stall: {hover_s:.2} s\n{log}"
    );
    assert!(hover_s < 2.0, "hovered too long: {hover_s:.2} s\n{log}");
    assert!(flew_after, "flew on after the stall\n{log}");
    assert_eq!(emu.status().major, Major::Landed);
}

#[test]
fn a_three_second_navdata_stall_lands_unless_land_after_is_longer() {
    let tmp = TempDir::new("recovery-stall-3");
    let model = tiny_model(&tmp.0);
    let emu = stalled(3.0);
    let (out, samples) = sampling(&emu, || {
        fly(
            &emu,
            &model,
            &tmp.0.join("flight"),
            &["--max-seconds", "12", "--altitude", "0.5"],
        )
    });
    let log = text(&out);
    assert!(airborne(&samples), "{log}");
    assert!(
        !out.status.success(),
        "a lost link is a failed flight\n{log}"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("ending: link lost"), "{log}");
    assert!(stdout.contains("safety landing: navdata lost"), "{log}");
    // The landing started during the stall (2 s into it), not after the stall or the timeout.
    let landing = samples
        .iter()
        .find(|s| s.1 == Major::TransLanding)
        .expect("landed by command")
        .0;
    let takeoff = samples
        .iter()
        .find(|s| s.1 == Major::TransTakeoff)
        .expect("took off")
        .0;
    let after_s = landing - takeoff;
    assert!(
        (5.4..7.3).contains(&after_s),
        "landing {after_s:.2} s after the take-off (stall 4-7 s, land at 2 s of it)\n{log}"
    );
    assert_eq!(emu.status().major, Major::Landed);

    // The same stall with --land-after 4: the drone hovers through it and the flight goes on.
    let emu = stalled(3.0);
    let out = fly(
        &emu,
        &model,
        &tmp.0.join("flight2"),
        &[
            "--max-seconds",
            "8",
            "--altitude",
            "0.5",
            "--land-after",
            "4",
        ],
    );
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("ending: timeout, landed"),
        "{log}"
    );
    let s = Session::open(tmp.0.join("flight2")).unwrap();
    assert!(s.frame_count() > 10);
}

#[test]
fn q_during_the_take_off_lands_and_exits_0() {
    use expectrl::{Eof, WaitStatus};
    let tmp = TempDir::new("recovery-q");
    let model = tiny_model(&tmp.0);
    let mut drone = EmulatedDroneSettings::default();
    drone.timing.takeoff_s = 4.0;
    let emu = start(EmulatorConfig {
        drone,
        ..EmulatorConfig::default()
    });
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sudav"));
    cmd.arg("fly")
        .args(drone_args(&emu.ports()))
        .arg("--model")
        .arg(&model)
        .args(["--altitude", "1.0"]);
    let mut p = expectrl::Session::spawn(cmd).unwrap();
    p.set_expect_timeout(Some(Duration::from_secs(40)));
    p.expect("flat trim and take-off").unwrap();
    let t0 = Instant::now();
    while emu.status().major != Major::TransTakeoff {
        assert!(t0.elapsed() < Duration::from_secs(20), "never took off");
        std::thread::sleep(Duration::from_millis(20));
    }
    p.send("q").unwrap();
    let out = p.expect(Eof).unwrap();
    let mut bytes = out.before().to_vec();
    for m in out.matches() {
        bytes.extend_from_slice(m);
    }
    let tail = String::from_utf8_lossy(&bytes).to_string();
    let status = p.get_process().wait().unwrap();
    assert!(
        matches!(status, WaitStatus::Exited(_, 0)),
        "{status:?}\n{tail}"
    );
    assert!(
        tail.contains("landing requested during the take-off: landing"),
        "{tail}"
    );
    assert!(!tail.contains("error"), "{tail}");
    assert!(tail.contains("ending: stopped, landed"), "{tail}");
    let st = emu.status();
    assert_eq!(st.major, Major::Landed, "{st:?}\n{tail}");
    assert!(st.land_commands >= 1, "landed by command");
}

#[test]
fn after_a_crash_into_a_trunk_the_next_fly_clears_the_emergency_and_takes_off() {
    let tmp = TempDir::new("recovery-crash");
    let model = tiny_model(&tmp.0);
    let settings = SimSettings::default();
    let emu = Emulator::start(EmulatorConfig {
        ports: Ports::ephemeral(),
        forest: Some(Arc::new(crate::common::sim::crash_forest(&settings))),
        sim: settings,
        ..EmulatorConfig::default()
    })
    .unwrap();
    let args = ["--max-seconds", "6", "--altitude", "0", "--pitch", "0.5"];
    let out = fly(&emu, &model, &tmp.0.join("crash"), &args);
    let log = text(&out);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("ending: collision"),
        "{log}"
    );
    let st = emu.status();
    assert!(st.collided, "{log}");
    assert_eq!(
        st.state_bits & (SDK_EMERGENCY | SDK_CUTOUT),
        SDK_EMERGENCY | SDK_CUTOUT
    );
    // The emergency outlives the flight that crashed; the next one clears it and takes off.
    std::thread::sleep(Duration::from_millis(500));
    assert_ne!(
        emu.status().state_bits & SDK_EMERGENCY,
        0,
        "still in emergency"
    );
    let (out, samples) = sampling(&emu, || {
        fly(
            &emu,
            &model,
            &tmp.0.join("again"),
            &["--max-seconds", "1", "--altitude", "0"],
        )
    });
    let log = text(&out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("the drone was in emergency"), "{log}");
    assert!(stderr.contains("CUTOUT EMERGENCY"), "{log}");
    assert!(
        samples.iter().any(|s| s.1 == Major::TransTakeoff),
        "took off again\n{log}"
    );
}

#[test]
fn packet_loss_and_latency_impair_the_navdata_the_client_sees() {
    use sudav::drone::client::{Drone, DroneConfig};
    let connect = |emu: &EmulatorHandle| {
        let p = emu.ports();
        Drone::connect(DroneConfig {
            address: p.ip,
            at_port: p.at,
            navdata_port: p.navdata,
            video_port: p.video,
            video: false,
            ..DroneConfig::default()
        })
        .unwrap()
    };
    // Half the navdata packets lost: the client receives about half of those generated.
    let emu = start(EmulatorConfig {
        video: false,
        impairments: Impairments {
            loss: 0.5,
            ..Impairments::default()
        },
        ..EmulatorConfig::default()
    });
    let drone = connect(&emu);
    // Any navdata, not demo mode: at this loss the configuration handshake (a CONFIG and its
    // ACK per key) may give up, which is not what is measured here.
    let t0 = Instant::now();
    while drone.status().navdata_packets == 0 {
        assert!(t0.elapsed() < Duration::from_secs(5), "no navdata");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_secs(3));
    let (got, generated) = (drone.status().navdata_packets, emu.status().navdata_seq);
    drone.shutdown().unwrap();
    let share = got as f64 / f64::from(generated);
    assert!((0.3..0.7).contains(&share), "{got} of {generated} received");

    // 400 ms of added latency: the first navdata arrives that long after the wake-up.
    let emu = start(EmulatorConfig {
        video: false,
        impairments: Impairments {
            navdata_latency: Duration::from_millis(400),
            ..Impairments::default()
        },
        ..EmulatorConfig::default()
    });
    let t0 = Instant::now();
    let drone = connect(&emu);
    while drone.status().navdata_packets == 0 {
        assert!(t0.elapsed() < Duration::from_secs(5), "no navdata");
        std::thread::sleep(Duration::from_millis(5));
    }
    let first = t0.elapsed();
    drone.shutdown().unwrap();
    assert!(
        first >= Duration::from_millis(400),
        "first navdata after {first:?}"
    );
}
