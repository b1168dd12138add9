//! The emulator flying in a forest: collisions, battery, control dump and FTP over loopback.

use crate::common::emulator as common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{start_with, Client, TAKEOFF};
use sudav::emulator::state::Major;
use sudav::emulator::{EmulatorConfig, Ports};
use sudav::sim::{Forest, SimSettings, Trunk};

#[test]
fn hitting_a_trunk_is_an_emergency() {
    let settings = SimSettings::default();
    // A trunk 6 m ahead of the start (2, 50).
    let forest = Forest::from_trunks(vec![Trunk::new(8.0, 50.0, 0.25)], &settings).expect("forest");
    let emu = start_with(EmulatorConfig {
        ports: Ports::ephemeral(),
        video: false,
        forest: Some(Arc::new(forest)),
        ..EmulatorConfig::default()
    });
    let mut c = Client::new(emu.ports());
    c.demo_mode();
    let takeoff = format!("AT*REF={{}},{TAKEOFF}\rAT*PCMD={{}},0,0,0,0,0\r");
    c.until(&takeoff, 4.0, "HOVERING", |p| {
        Client::major(p) == Major::Hovering as u16
    });
    // Full forward: pitch -1.0 = -1082130432.
    let forward = format!("AT*REF={{}},{TAKEOFF}\rAT*PCMD={{}},1,0,-1082130432,0,0\r");
    let p = c.until(&forward, 8.0, "emergency", |p| p.has(1 << 31));
    assert_eq!(Client::major(&p), Major::Default as u16);
    let s = emu.status();
    assert!(s.collided, "the status says why");
    let gap = 8.0 - 0.25 - 0.30;
    assert!(
        s.pose.x_m <= gap && s.pose.x_m > gap - 0.1,
        "stopped at the trunk: x {}",
        s.pose.x_m
    );
    // It falls and does not fly on, whatever is commanded.
    c.until(&forward, 3.0, "on the ground", |p| {
        p.demo.is_some_and(|d| d.altitude_mm == 0)
    });
    assert!(emu.status().pose.x_m <= gap);
}

#[test]
fn battery_drains_to_the_low_bit_and_refuses_take_off() {
    let mut config = EmulatorConfig {
        ports: Ports::ephemeral(),
        video: false,
        ..EmulatorConfig::default()
    };
    config.drone.battery.start_pct = 22.0;
    config.drone.battery.drain_pct_per_s = 2.0;
    let emu = start_with(config);
    let mut c = Client::new(emu.ports());
    c.demo_mode();
    let takeoff = format!("AT*REF={{}},{TAKEOFF}\rAT*PCMD={{}},0,0,0,0,0\r");
    c.until(&takeoff, 3.0, "take-off", |p| p.has(1 << 0));
    let p = c.until(&takeoff, 4.0, "VBAT_LOW", |p| p.has(1 << 15));
    assert!(p.demo.is_some_and(|d| d.battery_percent <= 20));
    let land = format!("AT*REF={{}},{}\r", common::BASE);
    c.until(&land, 4.0, "landed", |p| {
        Client::major(p) == Major::Landed as u16
    });
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(700) {
        let p = c.until(&takeoff, 1.0, "a packet", |_| true);
        assert_eq!(
            Client::major(&p),
            Major::Landed as u16,
            "take-off refused on low battery"
        );
    }
}

/// Reads a control-port reply up to its 0x00.
fn read_until_nul(s: &mut TcpStream) -> String {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline {
        match s.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                out.extend_from_slice(&buf[..n]);
                if out.last() == Some(&0) {
                    break;
                }
            }
            Err(_) => {}
        }
    }
    assert_eq!(out.last(), Some(&0), "reply ends with 0x00");
    out.pop();
    String::from_utf8_lossy(&out).into_owned()
}

#[test]
fn ctrl_4_writes_the_config_dump_with_echoed_ids() {
    let emu = start_with(EmulatorConfig {
        ports: Ports::ephemeral(),
        video: false,
        ..EmulatorConfig::default()
    });
    let p = emu.ports();
    let mut control = TcpStream::connect((p.ip, p.control)).expect("control port");
    control
        .set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    let mut c = Client::new(p);
    c.demo_mode();
    c.until("AT*CONFIG_IDS={},\"d2e081a3\",\"be27e2e4\",\"d87f7e0c\"\rAT*CONFIG={},\"custom:session_id\",\"d2e081a3\"\r", 3.0, "ACK", |p| p.has(1 << 6));
    c.until("AT*CTRL={},5,0\r", 3.0, "ACK cleared", |p| !p.has(1 << 6));
    c.send("AT*CTRL={},4,0\r");
    let dump = read_until_nul(&mut control);
    for line in [
        "general:num_version_soft = 2.4.8",
        "general:navdata_demo = TRUE",
        "general:navdata_options = 65537",
        "custom:session_id = d2e081a3",
        "video:video_codec = 129",
        "control:euler_angle_max = 0.209440",
    ] {
        assert!(
            dump.lines().any(|l| l == line),
            "dump lacks {line:?}:\n{dump}"
        );
    }
    c.until("AT*COMWDG={}\r", 2.0, "ACK after the dump", |p| {
        p.has(1 << 6)
    });
    c.until("AT*CTRL={},5,0\r", 3.0, "ACK cleared", |p| !p.has(1 << 6));
    c.send("AT*CTRL={},6,0\r");
    let list = read_until_nul(&mut control);
    assert!(list.starts_with("[common]\r[applis]\r"), "{list:?}");
    assert!(list.contains("[sessions]\rd2e081a3,"), "{list:?}");
}

#[test]
fn ftp_serves_version_txt() {
    let emu = start_with(EmulatorConfig {
        ports: Ports {
            ftp: Some(0),
            ..Ports::ephemeral()
        },
        video: false,
        ..EmulatorConfig::default()
    });
    let p = emu.ports();
    let ftp_port = p.ftp.expect("ftp bound");
    let stream = TcpStream::connect((p.ip, ftp_port)).expect("ftp");
    stream
        .set_read_timeout(Some(Duration::from_secs(3)))
        .expect("timeout");
    let mut w = stream.try_clone().expect("clone");
    let mut r = BufReader::new(stream);
    let mut line = String::new();
    let mut reply = |w: &mut TcpStream, cmd: &str, r: &mut BufReader<TcpStream>| -> String {
        if !cmd.is_empty() {
            w.write_all(cmd.as_bytes()).expect("write");
        }
        line.clear();
        r.read_line(&mut line).expect("reply");
        line.clone()
    };
    assert!(reply(&mut w, "", &mut r).starts_with("220"));
    assert!(reply(&mut w, "USER anonymous\r\n", &mut r).starts_with("230"));
    assert!(reply(&mut w, "TYPE I\r\n", &mut r).starts_with("200"));
    assert_eq!(reply(&mut w, "SIZE version.txt\r\n", &mut r), "213 6\n");
    let pasv = reply(&mut w, "PASV\r\n", &mut r);
    let nums: Vec<u16> = pasv
        .split(['(', ')'])
        .nth(1)
        .expect("227 (h1,h2,h3,h4,p1,p2)")
        .split(',')
        .map(|n| n.trim().parse().expect("number"))
        .collect();
    let port = nums[4] * 256 + nums[5];
    assert_eq!(&nums[..4], &[127, 0, 0, 1]);
    let mut data = TcpStream::connect(("127.0.0.1", port)).expect("passive socket");
    assert!(reply(&mut w, "RETR version.txt\r\n", &mut r).starts_with("150"));
    let mut body = String::new();
    data.read_to_string(&mut body).expect("file");
    assert_eq!(body, "2.4.8\n");
    assert!(reply(&mut w, "", &mut r).starts_with("226"));
    assert!(reply(&mut w, "QUIT\r\n", &mut r).starts_with("221"));
}
