//! A loopback client for the emulator tests: wake-up, AT commands, navdata until a condition.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use sudav::drone::navdata::{self, Navdata};
use sudav::emulator::{BoundPorts, Emulator, EmulatorConfig, EmulatorHandle, Ports};

/// REF base value (bits 18, 20, 22, 24, 28).
pub const BASE: u32 = 290_717_696;
/// REF take-off value.
pub const TAKEOFF: u32 = BASE + 512;
/// REF emergency toggle value.
pub const EMERGENCY: u32 = BASE + 256;

/// The flags that point a drone command at the emulator's `ports` (its IP is 127.0.0.1).
pub fn drone_args(ports: &BoundPorts) -> Vec<String> {
    assert!(ports.ip.is_loopback(), "loopback only");
    [
        ("--drone", ports.ip.to_string()),
        ("--at-port", ports.at.to_string()),
        ("--navdata-port", ports.navdata.to_string()),
        ("--video-port", ports.video.to_string()),
    ]
    .into_iter()
    .flat_map(|(flag, value)| [flag.to_string(), value])
    .collect()
}

/// An emulator on ephemeral 127.0.0.1 ports, without video unless `video`.
pub fn start(video: bool) -> EmulatorHandle {
    start_with(EmulatorConfig {
        ports: Ports::ephemeral(),
        video,
        ..EmulatorConfig::default()
    })
}

/// An emulator with video on ephemeral 127.0.0.1 ports, flying the forest of
/// [`crate::common::sim::open_forest`] (a few trunks well off the flight line).
pub fn in_open_forest() -> EmulatorHandle {
    let settings = sudav::sim::SimSettings::default();
    start_with(EmulatorConfig {
        ports: Ports::ephemeral(),
        forest: Some(std::sync::Arc::new(crate::common::sim::open_forest(
            &settings,
        ))),
        sim: settings,
        ..EmulatorConfig::default()
    })
}

/// An emulator from `config` (its ports should be ephemeral).
pub fn start_with(config: EmulatorConfig) -> EmulatorHandle {
    match Emulator::start(config) {
        Ok(h) => h,
        Err(e) => panic!("emulator did not start: {e}"),
    }
}

/// A raw std::net client: navdata socket, AT socket, sequence counter, packet checks.
pub struct Client {
    /// Socket navdata arrives on.
    pub nav: UdpSocket,
    /// Socket AT commands leave from.
    pub at: UdpSocket,
    /// The drone's navdata address.
    pub drone_nav: SocketAddr,
    /// The drone's AT address.
    pub drone_at: SocketAddr,
    /// Next AT sequence number.
    pub seq: u32,
    /// Last navdata sequence seen.
    pub last_nav_seq: u32,
    /// Packets received and checked.
    pub packets: usize,
}

impl Client {
    /// A client of the emulator at `ports`.
    pub fn new(ports: BoundPorts) -> Client {
        let nav = UdpSocket::bind("127.0.0.1:0").expect("bind navdata client");
        let at = UdpSocket::bind("127.0.0.1:0").expect("bind AT client");
        nav.set_read_timeout(Some(Duration::from_millis(200)))
            .expect("timeout");
        Client {
            nav,
            at,
            drone_nav: SocketAddr::new(ports.ip, ports.navdata),
            drone_at: SocketAddr::new(ports.ip, ports.at),
            seq: 1,
            last_nav_seq: 0,
            packets: 0,
        }
    }

    /// Sends the SDK's 4-byte wake-up to the navdata port.
    pub fn wake(&self) {
        self.nav
            .send_to(&[1, 0, 0, 0], self.drone_nav)
            .expect("wake-up");
    }

    /// Sends AT text whose `{}` placeholders are replaced by increasing sequence numbers.
    pub fn send(&mut self, template: &str) {
        let mut text = String::new();
        let mut parts = template.split("{}");
        if let Some(first) = parts.next() {
            text.push_str(first);
        }
        for p in parts {
            text.push_str(&self.seq.to_string());
            self.seq += 1;
            text.push_str(p);
        }
        self.at
            .send_to(text.as_bytes(), self.drone_at)
            .expect("AT send");
    }

    /// The next navdata packet, checked: from the drone's navdata port, valid checksum and
    /// option sizes (the drone codecs' parser), sequence increasing by one.
    pub fn recv(&mut self) -> Option<Navdata> {
        let mut buf = [0u8; 4096];
        let (n, src) = self.nav.recv_from(&mut buf).ok()?;
        assert_eq!(
            src, self.drone_nav,
            "navdata must come from the navdata port"
        );
        let packet = match navdata::parse(&buf[..n]) {
            Ok(p) => p,
            Err(e) => panic!(
                "emulator sent a bad navdata packet ({e}): {:02x?}",
                &buf[..n]
            ),
        };
        let sum: u32 = buf[..n - 8]
            .iter()
            .map(|b| u32::from(*b))
            .fold(0u32, u32::wrapping_add);
        assert_eq!(
            packet.checksum, sum,
            "checksum = byte sum before the checksum option"
        );
        if self.last_nav_seq != 0 {
            assert_eq!(
                packet.header.sequence,
                self.last_nav_seq + 1,
                "navdata sequence +1 per packet"
            );
        }
        self.last_nav_seq = packet.header.sequence;
        self.packets += 1;
        Some(packet)
    }

    /// Sends `template` every 30 ms (re-waking navdata) until a packet satisfies `done`, or
    /// panics after `timeout_s` naming `what`.
    pub fn until(
        &mut self,
        template: &str,
        timeout_s: f64,
        what: &str,
        done: impl Fn(&Navdata) -> bool,
    ) -> Navdata {
        let start = Instant::now();
        let mut last_send = Instant::now() - Duration::from_secs(1);
        loop {
            if start.elapsed().as_secs_f64() > timeout_s {
                panic!("timed out waiting for {what}");
            }
            if last_send.elapsed() >= Duration::from_millis(30) {
                if !template.is_empty() {
                    self.send(template);
                }
                self.wake();
                last_send = Instant::now();
            }
            if let Some(p) = self.recv() {
                if done(&p) {
                    return p;
                }
            }
        }
    }

    /// Wakes navdata and switches to demo mode with the ACK handshake.
    pub fn demo_mode(&mut self) {
        self.wake();
        self.until(
            "AT*CONFIG={},\"general:navdata_demo\",\"TRUE\"\r",
            3.0,
            "config ACK",
            |p| p.has(1 << 6) && p.demo.is_some(),
        );
        self.until("AT*CTRL={},5,0\r", 3.0, "ACK cleared", |p| !p.has(1 << 6));
    }

    /// Major control state of a demo packet.
    pub fn major(p: &Navdata) -> u16 {
        p.demo.map_or(u16::MAX, |d| d.major())
    }
}
