//! `sudav emulate` as a process: prints its ports, answers a raw client, one status line a second.

use crate::common::emulator as common;

use std::io::{BufRead, BufReader};
use std::net::{IpAddr, Ipv4Addr};
use std::process::{Command, Stdio};

use sudav::emulator::BoundPorts;

/// The number after `label ` in `line`.
fn port_after(line: &str, label: &str) -> u16 {
    let rest = line
        .split(label)
        .nth(1)
        .unwrap_or_else(|| panic!("no {label:?} in {line:?}"));
    rest.trim_start()
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

#[test]
fn emulate_command_runs_and_reports_status() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sudav"))
        .args([
            "emulate",
            "--at-port",
            "0",
            "--navdata-port",
            "0",
            "--video-port",
            "0",
            "--control-port",
            "0",
            "--no-ftp",
            "--no-video",
            "--seed",
            "3",
            "--exit-after",
            "3",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .expect("sudav emulate starts");
    let stdout = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().and_then(|l| l.ok()).expect("first line");
    assert!(
        first.starts_with("sudav emulate: AR.Drone 2.0 on 127.0.0.1"),
        "{first}"
    );
    let ports = BoundPorts {
        ip: IpAddr::V4(Ipv4Addr::LOCALHOST),
        at: port_after(&first, "AT udp"),
        navdata: port_after(&first, "navdata udp"),
        video: port_after(&first, "video tcp"),
        control: port_after(&first, "control tcp"),
        ftp: None,
    };
    assert!(
        ports.at > 0 && ports.navdata > 0 && ports.video > 0 && ports.control > 0,
        "{first}"
    );
    let mut c = common::Client::new(ports);
    c.demo_mode();
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.wait().expect("exits");
    assert!(status.success(), "exit status {status}");
    assert!(rest.len() >= 2, "a status line a second: {rest:?}");
    assert!(
        rest.iter()
            .any(|l| l.contains("LANDED") && l.contains("battery") && l.contains("x ")),
        "{rest:?}"
    );
    assert!(
        rest.last().is_some_and(|l| l.starts_with("stopped:")),
        "{rest:?}"
    );
}

#[test]
fn emulate_starts_with_a_foreign_session_and_held_keys() {
    use std::io::Read;
    let mut child = Command::new(env!("CARGO_BIN_EXE_sudav"))
        .args(["emulate", "--at-port", "0", "--navdata-port", "0"])
        .args([
            "--video-port",
            "0",
            "--control-port",
            "0",
            "--no-ftp",
            "--no-video",
        ])
        .args(["--foreign-session", "--set", "control:altitude_max=2500"])
        .args([
            "--set",
            "video:video_codec=128",
            "--exit-after",
            "3",
            "--quiet",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .expect("sudav emulate starts");
    let stdout = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().and_then(|l| l.ok()).expect("first line");
    let second = lines.next().and_then(|l| l.ok()).expect("second line");
    assert!(
        second.contains("session d2e081a3, profile be27e2e4, application d87f7e0c"),
        "{second}"
    );
    // The config dump of TCP 5559 (§4.4) after CTRL 4 shows what the drone holds.
    let ip = IpAddr::V4(Ipv4Addr::LOCALHOST);
    let mut control =
        std::net::TcpStream::connect((ip, port_after(&first, "control tcp"))).unwrap();
    control
        .set_read_timeout(Some(std::time::Duration::from_secs(2)))
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(100));
    let at = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    at.send_to(b"AT*CTRL=1,4,0\r", (ip, port_after(&first, "AT udp")))
        .unwrap();
    let mut dump = Vec::new();
    let mut byte = [0u8; 1];
    while control.read_exact(&mut byte).is_ok() && byte[0] != 0 {
        dump.push(byte[0]);
    }
    let dump = String::from_utf8_lossy(&dump);
    for line in [
        "custom:session_id = d2e081a3",
        "custom:profile_id = be27e2e4",
        "custom:application_id = d87f7e0c",
        "control:altitude_max = 2500",
        "video:video_codec = 128",
    ] {
        assert!(dump.contains(line), "{line} in the dump:\n{dump}");
    }
    assert!(child.wait().expect("exits").success());
    let bad = Command::new(env!("CARGO_BIN_EXE_sudav"))
        .args(["emulate", "--set", "altitude_max=3000", "--exit-after", "0"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("SECTION:KEY"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}

/// `sudav emulate` with the rehearsal flags of a drone left after a crash on a wrong codec, and
/// `sudav check` against it: both rules fail by name.
#[test]
fn emulate_rehearses_an_emergency_and_a_wrong_codec_that_check_names() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sudav"))
        .args(["emulate", "--at-port", "0", "--navdata-port", "0"])
        .args(["--video-port", "0", "--control-port", "0", "--no-ftp"])
        .args(["--start-in-emergency", "--pave-codec", "1", "--quiet"])
        .args(["--stall-navdata", "1@5", "--packet-loss", "0.01"])
        .args(["--navdata-latency-ms", "20", "--exit-after", "8"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("sudav emulate starts");
    let stdout = child.stdout.take().expect("stdout");
    let mut lines = BufReader::new(stdout).lines();
    let first = lines.next().and_then(|l| l.ok()).expect("first line");
    let port = |label: &str| port_after(&first, label).to_string();
    let out = Command::new(env!("CARGO_BIN_EXE_sudav"))
        .args(["check", "--drone", "127.0.0.1", "--seconds", "1.5"])
        .args([
            "--at-port",
            &port("AT udp"),
            "--navdata-port",
            &port("navdata udp"),
        ])
        .args(["--video-port", &port("video tcp")])
        .output()
        .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!out.status.success(), "{text}");
    assert!(
        text.contains("FAILED video: no H.264 frame decoded"),
        "{text}"
    );
    assert!(text.contains("codec byte 1"), "{text}");
    assert!(
        text.contains("FAILED faults: state bits set: CUTOUT EMERGENCY"),
        "{text}"
    );
    assert!(text.contains("not ready to fly: video, faults"), "{text}");
}

#[test]
fn emulate_refuses_bad_impairments_naming_the_flag() {
    for (args, what) in [
        (["--stall-navdata", "1x5"], "SECONDS@T"),
        (["--stall-navdata", "0@5"], "SECONDS must be > 0"),
        (["--packet-loss", "1.5"], "--packet-loss"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_sudav"))
            .arg("emulate")
            .args(args)
            .args(["--exit-after", "0.1", "--no-ftp", "--at-port", "0"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(err.contains(what), "{args:?}: {err}");
    }
}
