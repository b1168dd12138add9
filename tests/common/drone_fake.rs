//! A tiny fake AR.Drone 2.0 on 127.0.0.1 built from sudav's own codecs, for client tests: it
//! answers the wake-up, does the demo handshake, follows REF/PCMD with a toy state machine, and
//! streams openh264-encoded PaVE video. Switches stop navdata or video to trigger safety rules.

use std::io::Write;
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use sudav::drone::at::{parse_datagram, AtCommand};
use sudav::drone::client::DroneConfig;
use sudav::drone::h264::H264Encoder;
use sudav::drone::navdata::{ctrl, state, Demo, NavdataBuilder};
use sudav::drone::pave::{build_record, PaveHeader, FRAME_IDR, FRAME_P};

#[derive(Default)]
pub struct Sim {
    pub demo_mode: bool,
    pub ack: bool,
    pub major: u16,
    pub fly: bool,
    pub emergency: bool,
    pub last_ref: u32,
    pub since: Option<Instant>,
    pub battery: u32,
    pub client: Option<SocketAddr>,
    pub seq: u32,
    pub last_at_seq: u32,
}

#[derive(Default)]
pub struct Ctl {
    pub stop: AtomicBool,
    pub navdata_on: AtomicBool,
    pub video_on: AtomicBool,
    pub low_battery: AtomicBool,
    pub drop_video: AtomicBool,
    /// Never acknowledge a CONFIG (state bit 6 stays clear), as a drone dropping them does.
    pub ignore_config: AtomicBool,
    pub wakeups: AtomicU64,
    pub video_connections: AtomicU64,
    /// Every accepted command with its arrival time.
    pub log: Mutex<Vec<(Instant, u32, AtCommand)>>,
    /// Arrival time of every AT datagram.
    pub datagrams: Mutex<Vec<Instant>>,
    pub sim: Mutex<Sim>,
}

pub struct Fake {
    pub ctl: Arc<Ctl>,
    pub at_port: u16,
    pub navdata_port: u16,
    pub video_port: u16,
    nav: Arc<UdpSocket>,
    threads: Vec<JoinHandle<()>>,
}

impl Fake {
    pub fn start(video: bool) -> Fake {
        let at = UdpSocket::bind("127.0.0.1:0").unwrap();
        let nav = Arc::new(UdpSocket::bind("127.0.0.1:0").unwrap());
        let tcp = TcpListener::bind("127.0.0.1:0").unwrap();
        let ctl = Arc::new(Ctl::default());
        ctl.navdata_on.store(true, Ordering::SeqCst);
        ctl.video_on.store(true, Ordering::SeqCst);
        {
            let mut s = ctl.sim.lock().unwrap();
            s.major = ctrl::LANDED;
            s.battery = 87;
        }
        let (at_port, navdata_port, video_port) = (
            at.local_addr().unwrap().port(),
            nav.local_addr().unwrap().port(),
            tcp.local_addr().unwrap().port(),
        );
        let mut threads = Vec::new();
        let c = Arc::clone(&ctl);
        threads.push(std::thread::spawn(move || at_thread(&c, at)));
        let c = Arc::clone(&ctl);
        let n = Arc::clone(&nav);
        threads.push(std::thread::spawn(move || nav_thread(&c, &n)));
        if video {
            let c = Arc::clone(&ctl);
            threads.push(std::thread::spawn(move || video_thread(&c, tcp)));
        }
        Fake {
            ctl,
            at_port,
            navdata_port,
            video_port,
            nav,
            threads,
        }
    }

    pub fn config(&self, video: bool) -> DroneConfig {
        DroneConfig {
            address: "127.0.0.1".parse().unwrap(),
            at_port: self.at_port,
            navdata_port: self.navdata_port,
            video_port: self.video_port,
            video,
            takeoff_timeout: Duration::from_secs(5),
            land_timeout: Duration::from_secs(5),
            ..DroneConfig::default()
        }
    }

    /// Sends raw bytes to the client from the navdata socket.
    pub fn send_raw(&self, bytes: &[u8]) {
        let to = self.ctl.sim.lock().unwrap().client;
        if let Some(to) = to {
            self.nav.send_to(bytes, to).unwrap();
        }
    }

    pub fn client(&self) -> Option<SocketAddr> {
        self.ctl.sim.lock().unwrap().client
    }

    pub fn set(&self, flag: &AtomicBool, on: bool) {
        flag.store(on, Ordering::SeqCst);
    }

    /// Commands received after `t`.
    pub fn since(&self, t: Instant) -> Vec<AtCommand> {
        self.ctl
            .log
            .lock()
            .unwrap()
            .iter()
            .filter(|(at, _, _)| *at >= t)
            .map(|(_, _, c)| c.clone())
            .collect()
    }

    pub fn refs_since(&self, t: Instant) -> Vec<u32> {
        self.since(t)
            .into_iter()
            .filter_map(|c| {
                if let AtCommand::Ref { input } = c {
                    Some(input)
                } else {
                    None
                }
            })
            .collect()
    }

    pub fn pcmd_flags_since(&self, t: Instant) -> Vec<i32> {
        self.since(t)
            .into_iter()
            .filter_map(|c| {
                if let AtCommand::Pcmd { flag, .. } = c {
                    Some(flag)
                } else {
                    None
                }
            })
            .collect()
    }

    pub fn major(&self) -> u16 {
        self.ctl.sim.lock().unwrap().major
    }

    pub fn flying(&self) -> bool {
        self.ctl.sim.lock().unwrap().fly
    }
}

impl Drop for Fake {
    fn drop(&mut self) {
        self.ctl.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Waits until `f` holds, up to `secs`.
pub fn wait_until(secs: f64, mut f: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < end {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    f()
}

fn at_thread(ctl: &Ctl, sock: UdpSocket) {
    sock.set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let mut buf = [0u8; 2048];
    while !ctl.stop.load(Ordering::SeqCst) {
        let Ok((n, _)) = sock.recv_from(&mut buf) else {
            continue;
        };
        let now = Instant::now();
        ctl.datagrams.lock().unwrap().push(now);
        let mut s = ctl.sim.lock().unwrap();
        for (seq, cmd) in parse_datagram(&buf[..n]).into_iter().flatten() {
            if !(seq == 1 || seq > s.last_at_seq) {
                continue;
            }
            s.last_at_seq = seq;
            ctl.log.lock().unwrap().push((now, seq, cmd.clone()));
            match cmd {
                AtCommand::Config { key, value } => {
                    if key == "general:navdata_demo" {
                        s.demo_mode = value == "TRUE";
                    }
                    s.ack = !ctl.ignore_config.load(Ordering::SeqCst);
                }
                AtCommand::Ctrl { mode: 5, .. } => s.ack = false,
                AtCommand::Ref { input } => {
                    let rising8 = input & 256 != 0 && s.last_ref & 256 == 0;
                    s.last_ref = input;
                    if rising8 {
                        s.emergency = !s.emergency;
                        s.fly = false;
                        s.major = ctrl::LANDED;
                        s.since = None;
                    } else if input & 512 != 0 && !s.fly && !s.emergency && s.battery >= 20 {
                        s.fly = true;
                        s.major = ctrl::TRANS_TAKEOFF;
                        s.since = Some(now);
                    } else if input & 512 == 0 && s.fly && s.major != ctrl::TRANS_LANDING {
                        s.major = ctrl::TRANS_LANDING;
                        s.since = Some(now);
                    }
                }
                AtCommand::Pcmd { flag, .. }
                    if s.fly && matches!(s.major, ctrl::FLYING | ctrl::HOVERING) =>
                {
                    s.major = if flag & 1 != 0 {
                        ctrl::FLYING
                    } else {
                        ctrl::HOVERING
                    };
                }
                _ => {}
            }
        }
    }
}

fn nav_thread(ctl: &Ctl, sock: &UdpSocket) {
    sock.set_read_timeout(Some(Duration::from_millis(5)))
        .unwrap();
    let mut buf = [0u8; 64];
    let mut next = Instant::now();
    while !ctl.stop.load(Ordering::SeqCst) {
        if let Ok((_, from)) = sock.recv_from(&mut buf) {
            ctl.wakeups.fetch_add(1, Ordering::SeqCst);
            ctl.sim.lock().unwrap().client = Some(from);
        }
        let now = Instant::now();
        if now < next {
            continue;
        }
        next = now + Duration::from_millis(25);
        let mut s = ctl.sim.lock().unwrap();
        if let Some(t) = s.since {
            if now.duration_since(t) > Duration::from_millis(200) {
                if s.major == ctrl::TRANS_TAKEOFF {
                    s.major = ctrl::HOVERING;
                    s.since = None;
                } else if s.major == ctrl::TRANS_LANDING {
                    s.major = ctrl::LANDED;
                    s.fly = false;
                    s.since = None;
                }
            }
        }
        let (Some(to), true) = (s.client, ctl.navdata_on.load(Ordering::SeqCst)) else {
            continue;
        };
        let low = ctl.low_battery.load(Ordering::SeqCst);
        let mut bits = state::CAMERA
            | state::PIC_VERSION
            | state::ATCODEC_THREAD_ON
            | state::NAVDATA_THREAD_ON;
        bits |= if s.demo_mode {
            state::NAVDATA_DEMO
        } else {
            state::NAVDATA_BOOTSTRAP
        };
        for (on, bit) in [
            (s.ack, state::COMMAND),
            (s.fly, state::FLY),
            (low, state::VBAT_LOW),
            (s.emergency, state::EMERGENCY),
        ] {
            if on {
                bits |= bit;
            }
        }
        s.seq += 1;
        let packet = if s.demo_mode {
            let d = Demo {
                battery_percent: if low { 10 } else { s.battery },
                altitude_mm: if s.fly { 1000 } else { 0 },
                ..Demo::new(s.major, 0)
            };
            NavdataBuilder::new(bits, s.seq).demo(&d).build()
        } else {
            NavdataBuilder::bootstrap(bits, s.seq)
        };
        drop(s);
        let _ = sock.send_to(&packet, to);
    }
}

fn frame(t: u32) -> Vec<u8> {
    (0..640 * 360)
        .map(|i| ((i % 640) as u32 / 4 + t * 3 + (i / 640) as u32 / 8) as u8)
        .collect()
}

fn video_thread(ctl: &Ctl, tcp: TcpListener) {
    tcp.set_nonblocking(true).unwrap();
    let mut client: Option<TcpStream> = None;
    let mut enc = H264Encoder::new(640, 360, 15.0, 1_000_000, 15).unwrap();
    let mut n = 0u32;
    let start = Instant::now();
    let mut next = Instant::now();
    while !ctl.stop.load(Ordering::SeqCst) {
        if let Ok((s, _)) = tcp.accept() {
            s.set_nonblocking(false).unwrap();
            client = Some(s);
            enc.force_idr();
            ctl.video_connections.fetch_add(1, Ordering::SeqCst);
        }
        if ctl.drop_video.swap(false, Ordering::SeqCst) {
            client = None;
        }
        let now = Instant::now();
        if now < next {
            std::thread::sleep(Duration::from_millis(5));
            continue;
        }
        next = now + Duration::from_millis(66);
        let Some(stream) = client.as_mut() else {
            continue;
        };
        if !ctl.video_on.load(Ordering::SeqCst) {
            continue;
        }
        n += 1;
        let e = enc.encode_gray(&frame(n)).unwrap();
        let h = PaveHeader {
            frame_number: n,
            timestamp_ms: start.elapsed().as_millis() as u32,
            frame_type: if e.is_idr { FRAME_IDR } else { FRAME_P },
            header1_size: e.sps_size as u8,
            header2_size: e.pps_size as u8,
            ..PaveHeader::default()
        };
        if stream.write_all(&build_record(&h, &e.data)).is_err() {
            client = None;
        }
    }
}
