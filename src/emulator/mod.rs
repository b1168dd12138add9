//! A loopback AR.Drone 2.0 that flies in the simulated forest (see `docs/emulator.md`).
//!
//! [`Emulator::start`] binds the drone's ports (UDP 5554 navdata, UDP 5556 AT, TCP 5555 video,
//! TCP 5559 control, optionally TCP 5551 FTP; port 0 picks a free one), runs the state machine,
//! the flight and the camera in threads, and returns an [`EmulatorHandle`] that reports the
//! bound ports and the drone's status, silences navdata or video for safety tests, and stops.

pub mod at_apply;
pub mod codec;
pub mod config;
pub mod ftp;
mod sockets;
pub mod state;
pub mod video;
pub mod world;

use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::{Error, Result};

use crate::sim::{Forest, SimSettings};
use state::{DroneState, EmulatedDroneSettings, Major};
use video::{EncoderFactory, ForestCamera};
use world::Pose;

/// The drone's ports (0 = pick a free port).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ports {
    /// UDP AT commands (5556).
    pub at: u16,
    /// UDP navdata (5554).
    pub navdata: u16,
    /// TCP video (5555).
    pub video: u16,
    /// TCP control: config dump (5559).
    pub control: u16,
    /// TCP FTP serving `version.txt` (5551), or none.
    pub ftp: Option<u16>,
}

impl Default for Ports {
    fn default() -> Self {
        Ports {
            at: 5556,
            navdata: 5554,
            video: 5555,
            control: 5559,
            ftp: Some(5551),
        }
    }
}

impl Ports {
    /// All ports 0 (free ports chosen by the system), FTP off: what parallel tests use.
    pub fn ephemeral() -> Self {
        Ports {
            at: 0,
            navdata: 0,
            video: 0,
            control: 0,
            ftp: None,
        }
    }
}

/// A window during which the emulator stops sending navdata or video (the link stays open),
/// timed from the first take-off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Silence {
    /// Seconds after the first take-off command at which the silence starts.
    pub after_takeoff_s: f64,
    /// How long it lasts; `None` = until the emulator stops.
    pub duration_s: Option<f64>,
}

impl Silence {
    fn active(&self, since_takeoff_s: Option<f64>) -> bool {
        since_takeoff_s.is_some_and(|t| {
            t >= self.after_takeoff_s
                && self.duration_s.is_none_or(|d| t < self.after_takeoff_s + d)
        })
    }
}

/// Link impairments for a rehearsal of a real Wi-Fi link (a laptop's background scans stall
/// navdata for seconds: ardrone_autonomy issue 118).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Impairments {
    /// Navdata stalls (nothing sent, the drone keeps flying), timed from the first take-off.
    pub navdata_stalls: Vec<Silence>,
    /// Fraction of navdata packets and of received AT datagrams dropped, in [0, 1).
    pub loss: f64,
    /// Latency added to every navdata packet.
    pub navdata_latency: Duration,
    /// Seed of the loss draws.
    pub seed: u64,
}

/// A small deterministic generator for the loss draws (xorshift64*).
pub(crate) struct LossDraw(u64);

impl LossDraw {
    /// A generator from `seed`.
    pub(crate) fn new(seed: u64) -> Self {
        LossDraw(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }

    /// Whether to drop the next packet, with probability `loss`.
    pub(crate) fn drop(&mut self, loss: f64) -> bool {
        if loss <= 0.0 {
            return false;
        }
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        let u = (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        u < loss
    }
}

/// Everything [`Emulator::start`] needs.
pub struct EmulatorConfig {
    /// Address to bind (127.0.0.1 by default).
    pub bind: IpAddr,
    /// Ports to bind.
    pub ports: Ports,
    /// Forest seed (also seeds the bottom camera's ground texture).
    pub seed: u64,
    /// Simulator settings: forest size and density, camera, `variation`.
    pub sim: SimSettings,
    /// A ready-made forest (hand-made trunks in tests); `None` = generated from `seed` and `sim`.
    pub forest: Option<Arc<Forest>>,
    /// H.264 encoders; `None` = the drone codecs' openh264 encoder.
    pub encoders: Option<EncoderFactory>,
    /// State machine timings, battery, body, start pose.
    pub drone: EmulatedDroneSettings,
    /// Navdata period in demo mode and bootstrap (66 ms: about 15 Hz).
    pub demo_period: Duration,
    /// Navdata period in full mode (5 ms: 200 Hz).
    pub full_period: Duration,
    /// Stream video on TCP (off: the video port accepts connections but sends nothing).
    pub video: bool,
    /// Video frame rate; `None` = `video:codec_fps` (30).
    pub fps: Option<u32>,
    /// Longest time between IDR frames.
    pub idr_interval: Duration,
    /// Emit 68-byte PaVE headers (4 zero bytes after the 64) as some 2.0 firmware does.
    pub pave_header_68: bool,
    /// Restart the navdata sequence at 1 whenever the stream restarts after a link loss.
    pub restart_navdata_seq: bool,
    /// Stop navdata for a while (client safety tests).
    pub navdata_silence: Option<Silence>,
    /// Stop video for a while (client safety tests).
    pub video_silence: Option<Silence>,
    /// Start with another application's session, profile and application active
    /// ([`config::FOREIGN_IDS`]), as a drone last flown by that application: every CONFIG
    /// without those ids is dropped until a client opens a session of its own.
    pub foreign_session: bool,
    /// Keys the drone holds at start (`section:key`, value), as left by the application that ran
    /// last (e.g. `control:altitude_max` 3000, `video:video_codec` 128); they stay until changed.
    pub config_preset: Vec<(String, String)>,
    /// The PaVE codec byte of every video record (4 = H.264; another value rehearses a drone
    /// left on a codec the client cannot use).
    pub pave_codec: u8,
    /// Navdata stalls, packet loss, added latency.
    pub impairments: Impairments,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        EmulatorConfig {
            bind: IpAddr::V4(Ipv4Addr::LOCALHOST),
            ports: Ports::default(),
            seed: 0,
            sim: SimSettings::default(),
            forest: None,
            encoders: None,
            drone: EmulatedDroneSettings::default(),
            demo_period: Duration::from_millis(66),
            full_period: Duration::from_millis(5),
            video: true,
            fps: None,
            idr_interval: Duration::from_secs(1),
            pave_header_68: false,
            restart_navdata_seq: false,
            navdata_silence: None,
            video_silence: None,
            foreign_session: false,
            config_preset: Vec::new(),
            pave_codec: crate::drone::pave::CODEC_H264,
            impairments: Impairments::default(),
        }
    }
}

/// The ports actually bound.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoundPorts {
    /// Address bound.
    pub ip: IpAddr,
    /// UDP AT port.
    pub at: u16,
    /// UDP navdata port.
    pub navdata: u16,
    /// TCP video port.
    pub video: u16,
    /// TCP control port.
    pub control: u16,
    /// TCP FTP port, if served.
    pub ftp: Option<u16>,
}

/// A snapshot of the emulated drone.
#[derive(Clone, Debug, PartialEq)]
pub struct EmulatorStatus {
    /// Seconds since start.
    pub t_s: f64,
    /// Major control state.
    pub major: Major,
    /// Minor control state.
    pub minor: u16,
    /// State bits as navdata reports them now.
    pub state_bits: u32,
    /// Battery, percent.
    pub battery_pct: f64,
    /// Where the drone is.
    pub pose: Pose,
    /// Whether it hit a trunk (until the emergency is reset).
    pub collided: bool,
    /// Flat trims received on the ground.
    pub flat_trims: u32,
    /// Landings a client commanded while airborne (not the emulator's automatic ones).
    pub land_commands: u32,
    /// Where navdata goes, if a client woke it up.
    pub navdata_to: Option<SocketAddr>,
    /// Last navdata sequence number sent.
    pub navdata_seq: u32,
    /// Navdata packets sent.
    pub navdata_sent: u64,
    /// AT commands accepted.
    pub at_accepted: u64,
    /// AT commands dropped (sequence rule, malformed, oversized datagrams).
    pub at_dropped: u64,
    /// CONFIG commands dropped by the multiconfig rule (no or wrong CONFIG_IDS).
    pub config_dropped: u64,
    /// Video records sent (all clients).
    pub video_records: u64,
    /// Video clients connected.
    pub video_clients: u64,
    /// The last error of a worker thread (socket or encoder), if any.
    pub last_error: Option<String>,
}

/// What the threads share.
pub(crate) struct SharedState {
    core: Mutex<Core>,
    stop: Arc<AtomicBool>,
    clock: Instant,
    navdata_silenced: AtomicBool,
    video_silenced: AtomicBool,
    navdata_sent: AtomicU64,
    at_accepted: AtomicU64,
    at_dropped: AtomicU64,
    video_records: AtomicU64,
    video_clients: AtomicU64,
    last_error: Mutex<Option<String>>,
}

/// The state under the lock.
pub(crate) struct Core {
    drone: DroneState,
    nav_dest: Option<SocketAddr>,
    last_rx_s: Option<f64>,
    nav_seq: u32,
    first_takeoff_s: Option<f64>,
}

impl SharedState {
    fn now(&self) -> f64 {
        self.clock.elapsed().as_secs_f64()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Core> {
        self.core.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn note_error(&self, what: String) {
        *self.last_error.lock().unwrap_or_else(|e| e.into_inner()) = Some(what);
    }

    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// Starts emulators.
pub struct Emulator;

/// A running emulator; stops its threads on [`EmulatorHandle::stop`] or when dropped.
pub struct EmulatorHandle {
    shared: Arc<SharedState>,
    threads: Vec<JoinHandle<()>>,
    ports: BoundPorts,
}

fn bind_udp(ip: IpAddr, port: u16, what: &str) -> Result<UdpSocket> {
    UdpSocket::bind(SocketAddr::new(ip, port))
        .map_err(|e| Error::Link(format!("cannot bind {what} UDP {ip}:{port}: {e}")))
}

fn bind_tcp(ip: IpAddr, port: u16, what: &str) -> Result<TcpListener> {
    TcpListener::bind(SocketAddr::new(ip, port))
        .map_err(|e| Error::Link(format!("cannot bind {what} TCP {ip}:{port}: {e}")))
}

fn port_of(addr: std::io::Result<SocketAddr>, what: &str) -> Result<u16> {
    addr.map(|a| a.port())
        .map_err(|e| Error::Link(format!("{what} socket has no address: {e}")))
}

impl Emulator {
    /// Binds the ports and starts the drone; fails when a port is taken or the scene cannot be built.
    pub fn start(config: EmulatorConfig) -> Result<EmulatorHandle> {
        let ip = config.bind;
        let p = config.ports;
        let navdata = bind_udp(ip, p.navdata, "navdata")?;
        let at = bind_udp(ip, p.at, "AT")?;
        let video = bind_tcp(ip, p.video, "video")?;
        let control = bind_tcp(ip, p.control, "control")?;
        let ftp = p.ftp.map(|port| bind_tcp(ip, port, "FTP")).transpose()?;
        let ports = BoundPorts {
            ip,
            at: port_of(at.local_addr(), "AT")?,
            navdata: port_of(navdata.local_addr(), "navdata")?,
            video: port_of(video.local_addr(), "video")?,
            control: port_of(control.local_addr(), "control")?,
            ftp: ftp
                .as_ref()
                .map(|l| port_of(l.local_addr(), "FTP"))
                .transpose()?,
        };
        let forest = match config.forest {
            Some(f) => f,
            None => Arc::new(Forest::generate(config.seed, &config.sim)?),
        };
        let camera = Box::new(ForestCamera::new(forest.clone(), config.sim.clone()));
        let mut drone = DroneState::new(config.drone, forest);
        for (key, value) in &config.config_preset {
            drone.config.apply(key, value);
        }
        if config.foreign_session {
            drone.config.foreign_session();
        }
        let stop = Arc::new(AtomicBool::new(false));
        let shared = Arc::new(SharedState {
            core: Mutex::new(Core {
                drone,
                nav_dest: None,
                last_rx_s: None,
                nav_seq: 0,
                first_takeoff_s: None,
            }),
            stop: stop.clone(),
            clock: Instant::now(),
            navdata_silenced: AtomicBool::new(false),
            video_silenced: AtomicBool::new(false),
            navdata_sent: AtomicU64::new(0),
            at_accepted: AtomicU64::new(0),
            at_dropped: AtomicU64::new(0),
            video_records: AtomicU64::new(0),
            video_clients: AtomicU64::new(0),
            last_error: Mutex::new(None),
        });
        let control_clients = Arc::new(Mutex::new(Vec::new()));
        let mut threads = Vec::new();
        let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
            std::thread::Builder::new()
                .name(format!("emulator-{name}"))
                .spawn(f)
                .map_err(|e| Error::Link(format!("cannot start the emulator's {name} thread: {e}")))
        };
        let nav_cfg = sockets::NavdataTiming {
            demo_period: config.demo_period,
            full_period: config.full_period,
            restart_seq: config.restart_navdata_seq,
            silence: config.navdata_silence,
            impairments: config.impairments.clone(),
        };
        {
            let s = shared.clone();
            threads.push(spawn(
                "navdata",
                Box::new(move || sockets::navdata_loop(&s, &navdata, &nav_cfg)),
            )?);
        }
        {
            let s = shared.clone();
            let c = control_clients.clone();
            let (loss, seed) = (config.impairments.loss, config.impairments.seed);
            threads.push(spawn(
                "at",
                Box::new(move || sockets::at_loop(&s, &at, &c, loss, seed)),
            )?);
        }
        {
            let s = shared.clone();
            let c = control_clients.clone();
            threads.push(spawn(
                "control",
                Box::new(move || sockets::control_accept(&s, &control, &c)),
            )?);
        }
        {
            let s = shared.clone();
            let video_cfg = sockets::VideoSettingsFixed {
                enabled: config.video,
                fps: config.fps,
                idr_interval: config.idr_interval,
                header_68: config.pave_header_68,
                silence: config.video_silence,
                codec: config.pave_codec,
            };
            let encoders = config.encoders.unwrap_or_else(codec::h264_encoders);
            let seed = config.seed;
            threads.push(spawn(
                "video",
                Box::new(move || {
                    sockets::video_loop(&s, video, camera, seed, encoders, &video_cfg)
                }),
            )?);
        }
        if let Some(ftp) = ftp {
            let st = stop.clone();
            threads.push(spawn("ftp", Box::new(move || ftp::serve(ftp, st)))?);
        }
        Ok(EmulatorHandle {
            shared,
            threads,
            ports,
        })
    }
}

impl EmulatorHandle {
    /// The bound address and ports.
    pub fn ports(&self) -> BoundPorts {
        self.ports
    }

    /// A snapshot of the drone now.
    pub fn status(&self) -> EmulatorStatus {
        let s = &self.shared;
        let now = s.now();
        let core = s.lock();
        let (major, minor) = core.drone.control_state(now);
        EmulatorStatus {
            t_s: now,
            major,
            minor,
            state_bits: core.drone.state_bits(now),
            battery_pct: core.drone.battery_pct,
            pose: core.drone.body.pose,
            collided: core.drone.collided,
            flat_trims: core.drone.flat_trims,
            land_commands: core.drone.land_commands,
            navdata_to: core.nav_dest,
            navdata_seq: core.nav_seq,
            navdata_sent: s.navdata_sent.load(Ordering::Relaxed),
            at_accepted: s.at_accepted.load(Ordering::Relaxed),
            at_dropped: s.at_dropped.load(Ordering::Relaxed),
            config_dropped: core.drone.config_dropped,
            video_records: s.video_records.load(Ordering::Relaxed),
            video_clients: s.video_clients.load(Ordering::Relaxed),
            last_error: s
                .last_error
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .clone(),
        }
    }

    /// The text value of a configuration key now.
    pub fn config_value(&self, key: &str) -> Option<String> {
        self.shared.lock().drone.config.get(key).map(str::to_string)
    }

    /// Stops (true) or resumes (false) sending navdata; the drone itself keeps running.
    pub fn silence_navdata(&self, silent: bool) {
        self.shared
            .navdata_silenced
            .store(silent, Ordering::Relaxed);
    }

    /// Stops (true) or resumes (false) sending video records; connections stay open.
    pub fn silence_video(&self, silent: bool) {
        self.shared.video_silenced.store(silent, Ordering::Relaxed);
    }

    /// Whether [`EmulatorHandle::stop`] has been requested.
    pub fn is_stopped(&self) -> bool {
        self.shared.stopped()
    }

    /// Stops every thread and waits for them; the ports are free afterwards.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for EmulatorHandle {
    fn drop(&mut self) {
        self.shutdown();
    }
}

#[cfg(test)]
mod tests {
    use super::LossDraw;

    #[test]
    fn loss_draws_drop_about_the_fraction_asked() {
        let mut d = LossDraw::new(7);
        let dropped = (0..20_000).filter(|_| d.drop(0.25)).count();
        assert!((4_500..5_500).contains(&dropped), "{dropped}");
        assert!((0..1000).all(|_| !d.drop(0.0)));
    }
}
