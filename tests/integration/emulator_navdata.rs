//! Emulator navdata and AT handling over loopback UDP (std::net clients only).

use crate::common::emulator as common;

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use common::{start, Client, BASE, EMERGENCY, TAKEOFF};
use sudav::emulator::state::Major;

#[test]
fn wake_up_gives_bootstrap_navdata_like_the_real_capture() {
    let emu = start(false);
    let mut c = Client::new(emu.ports());
    c.nav.send_to(&[1], c.drone_nav).expect("1-byte wake-up");
    let p = c.recv().expect("bootstrap packet");
    assert_eq!(
        p.header.state, 0x4F80_0C10,
        "bits 4, 10, 11, 23-27 and 30 before any AT command"
    );
    assert_eq!(p.header.sequence, 1, "sequence starts at 1");
    assert!(
        p.tags.is_empty() && p.demo.is_none(),
        "bootstrap: header + checksum only"
    );
    assert_eq!(
        p.checksum, 678,
        "§9.2: the real bootstrap packet's checksum"
    );
    for _ in 0..5 {
        assert!(c.recv().is_some());
    }
    // Another client's "Init\0" wake-up takes the stream over.
    let other = UdpSocket::bind("127.0.0.1:0").expect("bind");
    other
        .set_read_timeout(Some(Duration::from_millis(300)))
        .expect("timeout");
    other.send_to(b"Init\0", c.drone_nav).expect("wake");
    let mut buf = [0u8; 2048];
    let (n, src) = other
        .recv_from(&mut buf)
        .expect("stream moves to the new source");
    assert_eq!((n, src), (24, c.drone_nav));
}

#[test]
fn config_demo_acks_with_bit_6_and_ctrl_5_clears_it() {
    let emu = start(false);
    let mut c = Client::new(emu.ports());
    c.wake();
    assert!(c.recv().is_some_and(|p| p.has(1 << 11)));
    let p = c.until(
        "AT*CONFIG={},\"general:navdata_demo\",\"TRUE\"\r",
        3.0,
        "ACK",
        |p| p.has(1 << 6),
    );
    assert!(
        !p.has(1 << 11) && p.has(1 << 10),
        "left bootstrap, demo bit set"
    );
    assert_eq!(
        p.tags,
        vec![0, 16],
        "default navdata_options: demo + vision_detect"
    );
    let d = p.demo.expect("demo option");
    assert_eq!(d.major(), Major::Landed as u16);
    assert_eq!(d.battery_percent, 100);
    let p = c.until("AT*CTRL={},5,0\r", 3.0, "ACK cleared", |p| !p.has(1 << 6));
    assert!(p.has(1 << 10) && !p.has(1 << 0));
    // Full mode: demo + time at least, at 200 Hz.
    c.until(
        "AT*CONFIG={},\"general:navdata_demo\",\"FALSE\"\r",
        3.0,
        "full mode",
        |p| !p.has(1 << 10) && p.time.is_some() && p.demo.is_some(),
    );
    let t0 = Instant::now();
    let first = c.last_nav_seq;
    while t0.elapsed() < Duration::from_millis(500) {
        c.recv();
    }
    let rate = f64::from(c.last_nav_seq - first) / t0.elapsed().as_secs_f64();
    // 200 Hz nominal; well above demo's 15 Hz even on a loaded machine.
    assert!(rate > 40.0, "full navdata rate {rate:.0} Hz");
}

#[test]
fn takeoff_hovers_and_pcmd_forward_flies_along_plus_x() {
    let emu = start(false);
    let mut c = Client::new(emu.ports());
    c.demo_mode();
    let takeoff = format!("AT*REF={{}},{TAKEOFF}\rAT*PCMD={{}},0,0,0,0,0\r");
    let p = c.until(&takeoff, 3.0, "TRANS_TAKEOFF", |p| {
        Client::major(p) == Major::TransTakeoff as u16
    });
    assert!(p.has(1 << 0), "bit 0 from take-off on");
    let p = c.until(&takeoff, 4.0, "HOVERING", |p| {
        Client::major(p) == Major::Hovering as u16
    });
    assert!(p.has(1 << 0));
    let alt = p.demo.map_or(0, |d| d.altitude_mm);
    assert!(
        (900..=1100).contains(&alt),
        "about 1 m after take-off: {alt} mm"
    );
    let x0 = emu.status().pose.x_m;
    // Forward 0.5: pitch -0.5 = -1090519040.
    let forward = format!("AT*REF={{}},{TAKEOFF}\rAT*PCMD={{}},1,0,-1090519040,0,0\r");
    let p = c.until(&forward, 3.0, "FLYING", |p| {
        Client::major(p) == Major::Flying as u16
    });
    assert!(p.demo.is_some_and(|d| d.theta_mdeg < 0.0), "nose down");
    c.until(&forward, 4.0, "forward speed", |p| {
        p.demo.is_some_and(|d| d.vx > 1000.0)
    });
    c.until(&forward, 4.0, "1 m along +x", |_| {
        emu.status().pose.x_m > x0 + 1.0
    });
    let s = emu.status();
    assert!((s.pose.y_m - 50.0).abs() < 1e-6, "no sideways drift");
    // Hover, then land.
    c.until(&takeoff, 3.0, "HOVERING again", |p| {
        Client::major(p) == Major::Hovering as u16
    });
    let land = format!("AT*REF={{}},{BASE}\rAT*PCMD={{}},0,0,0,0,0\r");
    c.until(&land, 3.0, "TRANS_LANDING", |p| {
        Client::major(p) == Major::TransLanding as u16
    });
    let p = c.until(&land, 4.0, "LANDED", |p| {
        Client::major(p) == Major::Landed as u16
    });
    assert!(!p.has(1 << 0));
}

#[test]
fn held_emergency_bit_toggles_bit_31_once_per_edge() {
    let emu = start(false);
    let mut c = Client::new(emu.ports());
    c.demo_mode();
    let toggle = format!("AT*REF={{}},{EMERGENCY}\r");
    c.until(&toggle, 3.0, "emergency", |p| p.has(1 << 31));
    // NAD repeats 256 until the state changes; it must stay in emergency meanwhile.
    for _ in 0..10 {
        c.send(&toggle);
        std::thread::sleep(Duration::from_millis(30));
    }
    let p = c.until("", 1.0, "a packet", |_| true);
    assert!(p.has(1 << 31), "level bit 8 does not toggle back");
    assert_eq!(Client::major(&p), Major::Default as u16);
    c.until(&format!("AT*REF={{}},{BASE}\r"), 2.0, "bit 8 low", |p| {
        p.has(1 << 31)
    });
    let p = c.until(&toggle, 3.0, "emergency cleared", |p| !p.has(1 << 31));
    assert_eq!(Client::major(&p), Major::Landed as u16);
}

#[test]
fn watchdog_bit_30_after_at_silence_and_comwdg_clears_it() {
    let emu = start(false);
    let mut c = Client::new(emu.ports());
    c.demo_mode();
    c.until("AT*COMWDG={}\r", 2.0, "watchdog clear", |p| !p.has(1 << 30));
    // Only navdata wake-ups for 0.5 s: no AT command.
    let p = c.until("", 2.0, "watchdog set", |p| p.has(1 << 30));
    assert!(!p.has(1 << 13), "not yet a lost link");
    c.until("AT*COMWDG={}\r", 2.0, "watchdog cleared", |p| {
        !p.has(1 << 30)
    });
}

#[test]
fn at_commands_from_any_source_port_follow_the_sequence_rule() {
    let emu = start(false);
    let ports = emu.ports();
    let mut c = Client::new(ports);
    c.demo_mode();
    let before = emu.status().at_accepted;
    // A fresh socket per command (PYA) with a stale sequence number, then a fresh one.
    let s1 = UdpSocket::bind("127.0.0.1:0").expect("bind");
    s1.send_to(b"AT*COMWDG=1\r", c.drone_at).expect("send");
    let s2 = UdpSocket::bind("127.0.0.1:0").expect("bind");
    s2.send_to(b"AT*COMWDG=1\rAT*FTRIM=2,\rAT*COMWDG=2\r\0", c.drone_at)
        .expect("send");
    s2.send_to(b"garbage\rAT*PCMD=x\r", c.drone_at)
        .expect("send");
    std::thread::sleep(Duration::from_millis(200));
    let s = emu.status();
    assert_eq!(
        s.at_accepted - before,
        3,
        "both seq-1 commands (1 always resets) and FTRIM 2 accepted; COMWDG 2 dropped"
    );
    assert_eq!(s.flat_trims, 1, "FTRIM with a trailing comma on the ground");
    assert!(s.at_dropped >= 3);
}

#[test]
fn silenced_navdata_stops_and_resumes() {
    let emu = start(false);
    let mut c = Client::new(emu.ports());
    c.demo_mode();
    emu.silence_navdata(true);
    std::thread::sleep(Duration::from_millis(150));
    while c.recv().is_some() {}
    c.wake();
    c.send("AT*COMWDG={}\r");
    assert!(c.recv().is_none(), "no navdata while silenced");
    emu.silence_navdata(false);
    c.last_nav_seq = 0;
    assert!(c
        .until("AT*COMWDG={}\r", 2.0, "navdata again", |_| true)
        .has(1 << 10));
}

#[test]
fn link_loss_stops_navdata_after_two_seconds() {
    let emu = start(false);
    let mut c = Client::new(emu.ports());
    c.demo_mode();
    let t0 = Instant::now();
    let mut last = Instant::now();
    while t0.elapsed() < Duration::from_secs(4) {
        if c.recv().is_some() {
            last = Instant::now();
        }
    }
    let quiet_after = last.duration_since(t0).as_secs_f64();
    assert!(
        (1.5..2.7).contains(&quiet_after),
        "stream stops about 2 s after the last datagram: {quiet_after:.2}"
    );
    // A new wake-up restarts it; the sequence keeps counting by default.
    let seq = c.last_nav_seq;
    c.last_nav_seq = 0;
    let p = c.until("", 1.0, "restart", |_| true);
    assert!(p.header.sequence > seq);
}

#[test]
fn lost_link_in_flight_hovers_with_bit_13() {
    let emu = start(false);
    let mut c = Client::new(emu.ports());
    c.demo_mode();
    let forward = format!("AT*REF={{}},{TAKEOFF}\rAT*PCMD={{}},1,0,-1090519040,0,0\r");
    c.until(&forward, 5.0, "FLYING", |p| {
        Client::major(p) == Major::Flying as u16
    });
    // Wake-ups keep navdata coming, but no AT command for 2 s: link lost.
    let p = c.until("", 4.0, "COM_LOST", |p| p.has(1 << 13));
    let d = p.demo.expect("demo");
    assert_eq!(
        (d.major(), d.minor()),
        (Major::Hovering as u16, 8),
        "HOVERING / LOST_COM"
    );
    assert!(p.has(1 << 0) && p.has(1 << 30));
    // Commands again: the sequence counter was reset, so a low number is accepted.
    c.seq = 2;
    c.until(&forward, 2.0, "link back", |p| {
        !p.has(1 << 13) && Client::major(p) == Major::Flying as u16
    });
}

#[test]
fn configured_navdata_silence_window_after_takeoff() {
    use sudav::emulator::{EmulatorConfig, Ports, Silence};
    let emu = common::start_with(EmulatorConfig {
        ports: Ports::ephemeral(),
        video: false,
        navdata_silence: Some(Silence {
            after_takeoff_s: 0.5,
            duration_s: Some(1.0),
        }),
        ..EmulatorConfig::default()
    });
    let mut c = Client::new(emu.ports());
    c.demo_mode();
    let takeoff = format!("AT*REF={{}},{TAKEOFF}\r");
    c.until(&takeoff, 3.0, "take-off", |p| p.has(1 << 0));
    let t0 = Instant::now();
    let mut gap_start = None;
    let mut gap = 0.0;
    let mut last = Instant::now();
    let mut next_send = Instant::now();
    while t0.elapsed() < Duration::from_millis(2500) {
        if Instant::now() >= next_send {
            c.send(&takeoff);
            c.wake();
            next_send += Duration::from_millis(30);
        }
        let seq = c.last_nav_seq;
        c.last_nav_seq = 0;
        let got = c.recv().is_some();
        if !got {
            c.last_nav_seq = seq;
        }
        if got {
            let quiet = last.elapsed().as_secs_f64();
            if quiet > gap {
                gap = quiet;
                gap_start = Some(last.duration_since(t0).as_secs_f64());
            }
            last = Instant::now();
        }
    }
    let start = gap_start.unwrap_or(-1.0);
    assert!(
        (0.8..1.3).contains(&gap),
        "about 1 s without navdata: {gap:.2} s"
    );
    assert!(
        (0.2..0.7).contains(&start),
        "starting about 0.5 s after take-off: {start:.2} s"
    );
    assert_eq!(
        Client::major(&c.until(&takeoff, 1.0, "back", |_| true)),
        Major::Hovering as u16
    );
}
