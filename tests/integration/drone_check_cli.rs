//! `sudav check` against the in-test fake drone on 127.0.0.1, and its failures.

use crate::common::drone_fake;

use drone_fake::Fake;
use std::process::Command;

fn check(fake_ports: (u16, u16, u16), seconds: &str) -> std::process::Output {
    let (at, nav, video) = fake_ports;
    Command::new(env!("CARGO_BIN_EXE_sudav"))
        .args(["check", "--drone", "127.0.0.1", "--seconds", seconds])
        .args([
            "--at-port",
            &at.to_string(),
            "--navdata-port",
            &nav.to_string(),
            "--video-port",
            &video.to_string(),
        ])
        .output()
        .unwrap()
}

#[test]
fn check_reports_battery_state_navdata_and_video() {
    let fake = Fake::start(true);
    let out = check((fake.at_port, fake.navdata_port, fake.video_port), "1.5");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("battery: 87 %"), "{stdout}");
    assert!(stdout.contains("control state: LANDED"), "{stdout}");
    assert!(stdout.contains("NAVDATA_DEMO"), "{stdout}");
    assert!(
        stdout.contains("video: 640x360 shown, 320x240 gray frames"),
        "{stdout}"
    );
    assert!(stdout.contains("decode latency mean"), "{stdout}");
    assert!(stdout.trim_end().ends_with("ok"));
}

#[test]
fn check_fails_naming_video_when_only_video_is_missing() {
    let fake = Fake::start(false);
    // The fake has no video thread: its video port is bound but never accepts; use a closed one.
    let closed = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let out = check((fake.at_port, fake.navdata_port, closed), "1");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success());
    assert!(
        stdout.contains("video: no TCP connection to 127.0.0.1"),
        "{stdout}"
    );
    assert!(
        stdout.contains("FAILED video: no H.264 frame decoded"),
        "{stdout}"
    );
    assert!(stderr.contains("not ready to fly: video"), "{stderr}");
}

#[test]
fn check_fails_naming_navdata_when_nothing_answers() {
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = sock.local_addr().unwrap().port();
    drop(sock);
    let out = check((port, port, port), "1");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("no navdata from 127.0.0.1"), "{stderr}");
    assert!(
        stderr.contains("nothing answers at 127.0.0.1: is `sudav emulate` running"),
        "a hint when nothing answers: {stderr}"
    );
}

#[test]
#[ignore = "prints a sample `sudav check` output for the report"]
fn show_check_output() {
    let fake = Fake::start(true);
    let out = check((fake.at_port, fake.navdata_port, fake.video_port), "3");
    println!("{}", String::from_utf8_lossy(&out.stdout));
}
