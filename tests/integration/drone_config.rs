//! The drone's configuration on loopback (issue 11): an emulator left by another application
//! (its session active, MPEG-4 video, the bottom camera, the default 3 m ceiling) that
//! `sudav fly --drone` still configures and flies to --altitude 4; a persisted 3 m ceiling; and a
//! minimal raw-UDP client written from the public documentation (no CONFIG_IDS), which the
//! emulator accepts only while no other session is active, with the keys kept across clients and
//! the codec visible in the PaVE header.

use std::io::Read;
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::common::emulator::drone_args;
use crate::common::sim::{open_forest, TempDir};
use sudav::emulator::config::FOREIGN_IDS;
use sudav::emulator::state::Major;
use sudav::emulator::{Emulator, EmulatorConfig, EmulatorHandle, Ports};
use sudav::session::Session;
use sudav::sim::SimSettings;

/// An emulator of the open forest on ephemeral loopback ports, as another app left it.
fn emulator(foreign_session: bool, preset: &[(&str, &str)], video: bool) -> EmulatorHandle {
    let settings = SimSettings::default();
    let emu = Emulator::start(EmulatorConfig {
        ports: Ports::ephemeral(),
        forest: Some(Arc::new(open_forest(&settings))),
        sim: settings,
        video,
        foreign_session,
        config_preset: preset
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
        ..EmulatorConfig::default()
    })
    .unwrap();
    assert!(emu.ports().ip.is_loopback(), "loopback only");
    emu
}

/// `sudav fly --drone 127.0.0.1 --model M -o OUT --start-now EXTRA` against `emu`, while
/// recording the highest altitude the emulated drone reached.
fn fly(emu: &EmulatorHandle, dir: &Path, extra: &[&str]) -> (Output, f64) {
    let model = dir.join("model");
    crate::common::sim::tiny_model().save(&model).unwrap();
    let p = emu.ports();
    let done = AtomicBool::new(false);
    std::thread::scope(|s| {
        let watcher = s.spawn(|| {
            let mut max_z = 0.0f64;
            while !done.load(Ordering::SeqCst) {
                max_z = max_z.max(emu.status().pose.z_m);
                std::thread::sleep(Duration::from_millis(20));
            }
            max_z
        });
        let mut child = Command::new(env!("CARGO_BIN_EXE_sudav"))
            .arg("fly")
            .args(drone_args(&p))
            .arg("--model")
            .arg(&model)
            .arg("-o")
            .arg(dir.join("flight"))
            .arg("--start-now")
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        while child.try_wait().unwrap().is_none() {
            if t0.elapsed() > Duration::from_secs(90) {
                let _ = child.kill();
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let out = child.wait_with_output().unwrap();
        done.store(true, Ordering::SeqCst);
        (out, watcher.join().unwrap())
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
fn another_apps_session_is_replaced_by_sudavs_own_and_the_flight_reaches_4_m() {
    // Left by another application: its session, MPEG-4 video from the bottom camera, outdoor
    // limits and the default 3 m ceiling. A client sending the default ids gets nothing applied.
    let emu = emulator(
        true,
        &[
            ("control:altitude_max", "3000"),
            ("video:video_codec", "128"),
            ("video:video_channel", "1"),
            ("control:outdoor", "TRUE"),
        ],
        true,
    );
    let tmp = TempDir::new("config-foreign");
    let (out, max_z) = fly(&emu, &tmp.0, &["--altitude", "4", "--max-seconds", "2"]);
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(max_z >= 3.85, "climbed to {max_z:.2} m, not 4 m\n{log}");
    let st = emu.status();
    assert_eq!(st.major, Major::Landed, "{log}");
    // What the drone holds now (its own store, not what sudav believes it sent).
    let key = |k: &str| emu.config_value(k).unwrap_or_default();
    assert_eq!(key("custom:session_id"), "b017d598", "sudav's own session");
    assert_eq!(key("custom:application_id"), "94f3c597");
    assert_eq!(key("custom:profile_id"), "aeefd0bf");
    assert_eq!(
        key("video:video_codec"),
        "129",
        "H.264 360p (SDK H264_360P_CODEC)"
    );
    assert_eq!(key("video:video_channel"), "0", "front camera");
    assert_eq!(key("control:altitude_max"), "5000", "1 m above 4 m, in mm");
    assert_eq!(key("control:outdoor"), "FALSE");
    assert_eq!(key("control:euler_angle_max"), "0.209440", "12 deg in rad");
    assert_eq!(key("control:control_vz_max"), "700.000000", "mm/s");
    assert_eq!(key("control:control_yaw"), "1.745329", "100 deg/s in rad/s");
    assert_eq!(key("control:flight_without_shell"), "FALSE");
    assert_eq!(st.config_dropped, 0, "no CONFIG was dropped\n{log}");
    // The camera was H.264 from the front: the flight recorded decoded frames.
    let session = Session::open(tmp.0.join("flight")).unwrap();
    assert!(session.frame_count() > 0, "frames recorded\n{log}");
    assert!(
        log.contains("configured: sudav's own session b017d598"),
        "{log}"
    );
}

#[test]
fn a_persisted_3_m_ceiling_is_raised_above_the_altitude_asked_for() {
    let emu = emulator(false, &[("control:altitude_max", "3000")], true);
    let tmp = TempDir::new("config-ceiling");
    let (out, max_z) = fly(
        &emu,
        &tmp.0,
        &[
            "--altitude",
            "4",
            "--max-seconds",
            "1",
            "--outdoor",
            "--no-hull",
        ],
    );
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(max_z >= 3.85, "climbed to {max_z:.2} m, not 4 m\n{log}");
    assert_eq!(emu.config_value("control:altitude_max").unwrap(), "5000");
    assert_eq!(emu.config_value("control:outdoor").unwrap(), "TRUE");
    assert_eq!(
        emu.config_value("control:flight_without_shell").unwrap(),
        "TRUE"
    );
    // Written after control:outdoor, the SDK's limits are the ones in force outdoors too.
    assert_eq!(
        emu.config_value("control:euler_angle_max").unwrap(),
        "0.209440"
    );
}

/// A client written from the public documentation with std::net alone: no CONFIG_IDS, the
/// header read by hand (§5.1: magic, state, sequence; little-endian).
struct RawClient {
    nav: UdpSocket,
    at: UdpSocket,
    drone_nav: SocketAddr,
    drone_at: SocketAddr,
    seq: u32,
}

impl RawClient {
    fn new(emu: &EmulatorHandle) -> RawClient {
        let p = emu.ports();
        let nav = UdpSocket::bind("127.0.0.1:0").unwrap();
        nav.set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        RawClient {
            nav,
            at: UdpSocket::bind("127.0.0.1:0").unwrap(),
            drone_nav: SocketAddr::new(p.ip, p.navdata),
            drone_at: SocketAddr::new(p.ip, p.at),
            seq: 1,
        }
    }

    /// Sends AT command lines (each `{}` is the next sequence number) and the wake-up.
    fn send(&mut self, lines: &str) {
        let mut parts = lines.split("{}");
        let mut cmd = parts.next().unwrap_or_default().to_string();
        for part in parts {
            cmd.push_str(&self.seq.to_string());
            self.seq += 1;
            cmd.push_str(part);
        }
        self.at.send_to(cmd.as_bytes(), self.drone_at).unwrap();
        self.nav.send_to(&[1, 0, 0, 0], self.drone_nav).unwrap();
    }

    /// The state word of the next navdata packet.
    fn state(&self) -> Option<u32> {
        let mut buf = [0u8; 4096];
        let (n, _) = self.nav.recv_from(&mut buf).ok()?;
        assert!(n >= 16, "a navdata header");
        let magic = u32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]);
        assert!(magic == 0x5566_7788 || magic == 0x5566_7789, "{magic:#x}");
        Some(u32::from_le_bytes([buf[4], buf[5], buf[6], buf[7]]))
    }

    /// Re-sends `line` every 30 ms until a state word satisfies `done` (true) or `secs` pass.
    fn until(&mut self, line: &str, secs: f64, done: impl Fn(u32) -> bool) -> bool {
        let t0 = Instant::now();
        while t0.elapsed().as_secs_f64() < secs {
            self.send(line);
            if self.state().is_some_and(&done) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(30));
        }
        false
    }
}

const ACK: u32 = 1 << 6;
const DEMO: u32 = 1 << 10;
const BOOTSTRAP: u32 = 1 << 11;
const DEMO_CONFIG: &str = "AT*CONFIG={},\"general:navdata_demo\",\"TRUE\"\r";

/// The first PaVE header on the video port: (codec byte at offset 5, display width at 16).
fn first_pave(emu: &EmulatorHandle) -> (u8, u16) {
    let p = emu.ports();
    let mut tcp = TcpStream::connect((p.ip, p.video)).unwrap();
    tcp.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut h = [0u8; 64];
    tcp.read_exact(&mut h).unwrap();
    assert_eq!(&h[..4], b"PaVE");
    (h[5], u16::from_le_bytes([h[16], h[17]]))
}

#[test]
fn a_client_without_config_ids_flies_a_drone_with_no_other_session() {
    let emu = emulator(false, &[], true);
    let mut c = RawClient::new(&emu);
    // §4.2 as the developer guide gives it: CONFIG, wait for bit 6, CTRL 5 until it clears.
    assert!(c.until(DEMO_CONFIG, 3.0, |s| s & ACK != 0
        && s & DEMO != 0
        && s & BOOTSTRAP == 0));
    assert!(c.until("AT*CTRL={},5,0\r", 3.0, |s| s & ACK == 0));
    assert!(
        c.until("AT*CONFIG={},\"video:video_codec\",\"128\"\r", 3.0, |s| s
            & ACK
            != 0)
    );
    assert_eq!(emu.config_value("video:video_codec").unwrap(), "128");
    // MPEG-4 live video: PaVE codec 3 (MPEG4 visual), not 4 (H.264) (§6.2).
    assert_eq!(first_pave(&emu).0, 3);
    assert!(c.until("AT*CTRL={},5,0\r", 3.0, |s| s & ACK == 0));
    assert!(
        c.until("AT*CONFIG={},\"video:video_codec\",\"131\"\r", 3.0, |s| s
            & ACK
            != 0)
    );
    assert_eq!(first_pave(&emu), (4, 1280), "H.264 720p");
    assert_eq!(emu.status().config_dropped, 0);

    // The client goes away; the drone keeps its keys and its demo mode for the next one.
    drop(c);
    std::thread::sleep(Duration::from_millis(2300));
    let next = RawClient::new(&emu);
    next.nav.send_to(&[1, 0, 0, 0], next.drone_nav).unwrap();
    let s = (0..20).find_map(|_| next.state()).expect("navdata again");
    assert_ne!(s & DEMO, 0, "still in demo mode: {s:#x}");
    assert_eq!(s & BOOTSTRAP, 0, "not back in bootstrap: {s:#x}");
    assert_eq!(emu.config_value("video:video_codec").unwrap(), "131");
}

#[test]
fn while_another_session_is_active_config_without_its_ids_is_dropped() {
    let emu = emulator(true, &[], false);
    let mut c = RawClient::new(&emu);
    // No ACK, no demo mode, nothing stored: the drone drops the CONFIG.
    assert!(!c.until(DEMO_CONFIG, 1.0, |s| s & ACK != 0 || s & BOOTSTRAP == 0));
    assert!(!c.until(
        "AT*CONFIG={},\"control:altitude_max\",\"4500\"\r",
        0.5,
        |s| s & ACK != 0
    ));
    assert_eq!(emu.config_value("control:altitude_max").unwrap(), "3000");
    assert!(emu.status().config_dropped >= 2);
    // The default ids are no better than none.
    let ids = |s: &str, p: &str, a: &str| format!("AT*CONFIG_IDS={{}},\"{s}\",\"{p}\",\"{a}\"\r");
    let default = ids("00000000", "00000000", "00000000");
    assert!(!c.until(&(default + DEMO_CONFIG), 0.5, |s| s & ACK != 0));
    // The active session's own ids are accepted (§4.3).
    let foreign = ids(FOREIGN_IDS[0], FOREIGN_IDS[1], FOREIGN_IDS[2]);
    assert!(c.until(&(foreign + DEMO_CONFIG), 3.0, |s| s & ACK != 0
        && s & BOOTSTRAP == 0));
}
