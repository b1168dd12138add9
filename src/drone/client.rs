//! The AR.Drone 2.0 client: an AT sender thread (every 30 ms, REF + PCMD + queued commands), a
//! navdata thread (wake-up, demo-mode handshake, latest state, counted warnings) and a video
//! thread (TCP, PaVE, H.264, newest frame wins, reconnect), with the safety rules of
//! [`super::safety`] applied on every period. Dropping a [`Drone`] lands it.

use super::at::{AtCommand, AtSequencer, CTRL_ACK};
use super::h264::H264Decoder;
use super::navdata::{self, ctrl, state, Navdata, NavdataError};
use super::pave::{PaveReader, CODEC_H264};
use super::safety::{
    self, GateFailure, GateInputs, HoverReason, Inputs, LandReason, Limits, Motion,
};
use super::setup::{self, Setup};
use crate::image::GrayFrame;
use crate::{Error, Result};
use std::collections::VecDeque;
use std::io::Read;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpStream, UdpSocket};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Where the drone is and how the client behaves.
#[derive(Clone, Debug)]
pub struct DroneConfig {
    /// The drone's address (192.168.1.1 on its own Wi-Fi; 127.0.0.1 for the emulator).
    pub address: IpAddr,
    /// UDP port of AT commands.
    pub at_port: u16,
    /// UDP port of navdata.
    pub navdata_port: u16,
    /// TCP port of video.
    pub video_port: u16,
    /// Period of the AT sender (30 ms).
    pub at_period: Duration,
    /// Safety limits.
    pub limits: Limits,
    /// Size of the gray frames handed out (320 x 240).
    pub frame_size: (usize, usize),
    /// Connect to the video stream.
    pub video: bool,
    /// How long to wait for the drone to reach the air, then land.
    pub takeoff_timeout: Duration,
    /// How long landing (and the landing on drop) keeps commanding before giving up.
    pub land_timeout: Duration,
    /// What is configured at connect, key by key with the ACK handshake (§4.2), each `CONFIG`
    /// right after a `CONFIG_IDS` with [`Setup::ids`] (§4.3).
    pub setup: Setup,
}

impl Default for DroneConfig {
    fn default() -> Self {
        DroneConfig {
            address: IpAddr::V4(Ipv4Addr::new(192, 168, 1, 1)),
            at_port: super::AT_PORT,
            navdata_port: super::NAVDATA_PORT,
            video_port: super::VIDEO_PORT,
            at_period: Duration::from_millis(30),
            limits: Limits::default(),
            frame_size: (320, 240),
            video: true,
            takeoff_timeout: Duration::from_secs(10),
            land_timeout: Duration::from_secs(10),
            setup: Setup::default(),
        }
    }
}

/// How long REF bit 8 stays set, then clear, while [`Drone::clear_emergency`] toggles it.
pub const EMERGENCY_TOGGLE: Duration = Duration::from_millis(200);

/// The default multiconfig id of a session, profile or application (§4.3).
pub const DEFAULT_CONFIG_ID: &str = setup::DEFAULT_ID;

/// Longest wait for the whole configuration of [`DroneConfig::setup`] (about 0.2 s a key).
pub const CONFIGURE_TIMEOUT: Duration = Duration::from_secs(15);

/// Tries of one key whose ACK does not come (500 ms each) before the configuration fails.
pub const CONFIG_TRIES: u32 = 3;

/// `CONFIG_IDS` with `ids` immediately followed by `CONFIG key value`, as §4.2 step 2 sends them
/// (a drone with a custom configuration active drops a `CONFIG` without its `CONFIG_IDS`).
pub fn config_with_ids(ids: &[String; 3], key: &str, value: &str) -> Result<[AtCommand; 2]> {
    for id in ids {
        if id.len() != 8 || !id.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(Error::invalid(
                "config id",
                format!("{id:?} (must be exactly 8 hex digits)"),
            ));
        }
    }
    let [session, profile, application] = ids.clone();
    Ok([
        AtCommand::ConfigIds {
            session,
            profile,
            application,
        },
        AtCommand::config(key, value)?,
    ])
}

/// One decoded camera frame with its timing.
#[derive(Clone, Debug)]
pub struct VideoFrame {
    /// The gray frame at [`DroneConfig::frame_size`].
    pub gray: GrayFrame,
    /// PaVE frame number.
    pub frame_number: u32,
    /// PaVE timestamp, ms.
    pub timestamp_ms: u32,
    /// Displayed size from the PaVE header (width, height).
    pub display: (usize, usize),
    /// When the last byte of the frame's record arrived on the socket.
    pub arrived: Instant,
    /// When decoding and scaling finished.
    pub decoded: Instant,
    /// Counter of published frames, from 1.
    pub serial: u64,
}

/// Running latency statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Latency {
    /// Samples.
    pub count: u64,
    /// Sum, seconds.
    pub sum_s: f64,
    /// Largest, seconds.
    pub max_s: f64,
}

impl Latency {
    /// Adds one sample.
    pub fn add(&mut self, d: Duration) {
        let s = d.as_secs_f64();
        self.count += 1;
        self.sum_s += s;
        self.max_s = self.max_s.max(s);
    }

    /// Mean, seconds (0 without samples).
    pub fn mean_s(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum_s / self.count as f64
        }
    }
}

/// Counted navdata warnings (malformed or rejected packets).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NavdataWarnings {
    /// Too short, or options running past the end / no checksum.
    pub truncated: u64,
    /// Wrong magic.
    pub bad_magic: u64,
    /// Checksum mismatch.
    pub bad_checksum: u64,
    /// Option size below 4 or a known option of the wrong size.
    pub bad_option: u64,
    /// From an address other than the drone's navdata port.
    pub foreign_source: u64,
    /// Sequence not greater than the last one.
    pub stale_sequence: u64,
    /// Config handshakes that timed out.
    pub config_timeouts: u64,
}

impl NavdataWarnings {
    /// All warnings together.
    pub fn total(&self) -> u64 {
        self.truncated
            + self.bad_magic
            + self.bad_checksum
            + self.bad_option
            + self.foreign_source
            + self.stale_sequence
            + self.config_timeouts
    }
}

/// Video statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VideoStats {
    /// TCP connections made.
    pub connections: u64,
    /// PaVE records read.
    pub records: u64,
    /// Pictures decoded.
    pub decoded: u64,
    /// Frames published (stale ones are dropped before scaling).
    pub published: u64,
    /// Decoded pictures replaced by a newer one before publication.
    pub dropped_stale: u64,
    /// Bytes skipped while resynchronising on `PaVE`.
    pub skipped_bytes: u64,
    /// Decoding errors.
    pub decode_errors: u64,
    /// Record arrival -> decoded frame.
    pub decode_latency: Latency,
    /// Displayed size of the last record.
    pub display: (usize, usize),
    /// PaVE records whose codec byte is not H.264 (4): not decoded.
    pub other_codec_records: u64,
    /// The codec byte of the last such record.
    pub other_codec: Option<u8>,
}

/// A snapshot of what the client knows.
#[derive(Clone, Debug, Default)]
pub struct Status {
    /// Latest valid navdata.
    pub navdata: Option<Navdata>,
    /// Valid navdata packets received.
    pub navdata_packets: u64,
    /// Time since the last valid navdata.
    pub navdata_age: Option<Duration>,
    /// Every key of [`DroneConfig::setup`] has been acknowledged.
    pub configured: bool,
    /// Keys acknowledged so far, of how many.
    pub config_progress: (usize, usize),
    /// The `key = value` whose ACK never came in [`CONFIG_TRIES`] tries, if one did not.
    pub config_failed: Option<String>,
    /// Navdata warnings.
    pub warnings: NavdataWarnings,
    /// Video statistics.
    pub video: VideoStats,
    /// Time since the last published frame.
    pub video_age: Option<Duration>,
    /// AT datagrams sent.
    pub at_datagrams: u64,
    /// Next AT sequence number.
    pub at_next_seq: u32,
    /// Frame arrival on the socket -> the PCMD it caused leaving the AT socket.
    pub frame_to_pcmd: Latency,
    /// Whether the client wants the drone in the air.
    pub want_air: bool,
    /// The last landing the safety rules started, if any.
    pub safety_landing: Option<LandReason>,
    /// Why the last PCMD was a hover, if it was.
    pub hover: Option<HoverReason>,
    /// Wake-ups sent.
    pub wakeups: u64,
    /// The longest interval between valid navdata packets since the last
    /// [`Drone::reset_gaps`] (or the connection).
    pub navdata_gap_max: Duration,
    /// The longest interval between published frames since the last [`Drone::reset_gaps`].
    pub video_gap_max: Duration,
    /// An emergency clear (REF bit 8 toggles) is running.
    pub clearing_emergency: bool,
}

impl Status {
    /// The latest major control state.
    pub fn major(&self) -> Option<u16> {
        self.navdata
            .as_ref()
            .and_then(|n| n.demo)
            .map(|d| d.major())
    }

    /// The latest state bits (0 without navdata).
    pub fn state(&self) -> u32 {
        self.navdata.as_ref().map_or(0, |n| n.header.state)
    }

    /// The pre-flight gate's inputs: gaps since the last [`Drone::reset_gaps`] up to now.
    pub fn gate_inputs(&self) -> GateInputs {
        let demo = self.navdata.as_ref().and_then(|n| n.demo);
        let up_to_now = |max: Duration, age: Option<Duration>| age.map(|a| a.max(max));
        GateInputs {
            demo_navdata: demo.is_some(),
            navdata_gap: up_to_now(self.navdata_gap_max, self.navdata_age),
            h264_frames: self.video.decoded,
            other_codec_records: self.video.other_codec_records,
            other_codec: self.video.other_codec,
            video_gap: up_to_now(self.video_gap_max, self.video_age),
            battery: demo.map(|d| d.battery_percent),
            state: self.state(),
        }
    }

    /// Whether navdata says the drone is landed (bit 0 clear and, with demo, major LANDED).
    pub fn landed(&self) -> bool {
        match &self.navdata {
            None => false,
            Some(n) => {
                n.header.state & state::FLY == 0
                    && n.demo.is_none_or(|d| {
                        matches!(d.major(), ctrl::LANDED | ctrl::DEFAULT | ctrl::INIT)
                    })
            }
        }
    }
}

#[derive(Default)]
struct Inner {
    // Pilot wishes.
    want_air: bool,
    motion: Option<Motion>,
    needs_video: bool,
    motion_cause: Option<Instant>,
    emergency_from: Option<(bool, Instant)>,
    clearing_emergency: Option<Instant>,
    took_off: bool,
    navdata_gap_max: Duration,
    video_gap_max: Duration,
    queue: VecDeque<AtCommand>,
    interrupted: bool,
    // Link state.
    navdata: Option<Navdata>,
    navdata_at: Option<Instant>,
    navdata_packets: u64,
    configured: bool,
    config_progress: (usize, usize),
    config_failed: Option<String>,
    warnings: NavdataWarnings,
    wakeups: u64,
    video: VideoStats,
    frame: Option<VideoFrame>,
    frame_at: Option<Instant>,
    serial: u64,
    // Sender state.
    at_datagrams: u64,
    at_next_seq: u32,
    frame_to_pcmd: Latency,
    safety_landing: Option<LandReason>,
    hover: Option<HoverReason>,
    stop: bool,
}

struct Shared {
    inner: Mutex<Inner>,
    frames: Condvar,
    config: DroneConfig,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panicking thread must not stop the others from landing: ignore poisoning.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Asks every drone of this process to land now (what a terminating signal and a panic do); the
/// AT threads see it within one period. It stays set: nothing takes off again in this process.
pub fn request_interrupt() {
    crate::stop::raise_process_stop();
}

/// Whether an interrupt (a terminating signal, a panic) has been requested in this process.
pub fn interrupt_requested() -> bool {
    crate::stop::signalled()
}

/// Installs the terminating-signal handlers of [`crate::stop`] and a panic hook that make every
/// live drone land. Idempotent; called by [`Drone::connect`].
pub fn install_safety_hooks() -> Result<()> {
    static ONCE: std::sync::Once = std::sync::Once::new();
    crate::stop::install_signal_handlers()
        .map_err(|e| Error::Signal(format!("cannot install the signal handlers: {e}")))?;
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            request_interrupt();
            previous(info);
        }));
    });
    Ok(())
}

/// Reads what a flight view shows of a connected drone ([`Drone::status_handle`]); cheap to
/// clone, and reading it allocates nothing.
#[derive(Clone)]
pub struct StatusHandle(Arc<Shared>);

impl StatusHandle {
    /// The drone's control state, battery, altitude and the age of its navdata and video now.
    pub fn glance(&self) -> Glance {
        let g = self.0.lock();
        let now = Instant::now();
        let demo = g.navdata.as_ref().and_then(|n| n.demo);
        Glance {
            ctrl_state: demo.map(|d| ctrl::name(d.major())),
            battery_percent: demo.map(|d| d.battery_percent),
            altitude_m: demo.map(|d| d.altitude_mm as f32 / 1000.0),
            navdata_age: g.navdata_at.map(|t| now.duration_since(t)),
            video_age: g.frame_at.map(|t| now.duration_since(t)),
            hover: g.hover,
        }
    }
}

/// What a flight view shows of the drone (see [`StatusHandle::glance`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Glance {
    /// The navdata's major control state by its SDK name (`FLYING`, `HOVERING`, ...).
    pub ctrl_state: Option<&'static str>,
    /// Battery charge, percent.
    pub battery_percent: Option<u32>,
    /// Altitude above the ground, metres.
    pub altitude_m: Option<f32>,
    /// Time since the last navdata packet.
    pub navdata_age: Option<Duration>,
    /// Time since the last decoded video frame.
    pub video_age: Option<Duration>,
    /// Why the client holds the drone in a hover, if it does.
    pub hover: Option<HoverReason>,
}

/// A connected drone. Commands go through the AT thread; drop lands it.
pub struct Drone {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

fn bind_for(addr: IpAddr) -> Result<UdpSocket> {
    let local: SocketAddr = if addr.is_loopback() {
        (Ipv4Addr::LOCALHOST, 0).into()
    } else {
        (Ipv4Addr::UNSPECIFIED, 0).into()
    };
    UdpSocket::bind(local)
        .map_err(|e| Error::Link(format!("cannot bind a UDP socket ({local}): {e}")))
}

impl Drone {
    /// Checks the multiconfig ids, opens the sockets and starts the AT, navdata and video
    /// threads (the configuration runs in the navdata thread).
    pub fn connect(config: DroneConfig) -> Result<Drone> {
        // Ids the drone could not parse would make every CONFIG fail: refuse them here.
        config.setup.ids.checked()?;
        install_safety_hooks()?;
        let at = bind_for(config.address)?;
        let nav = bind_for(config.address)?;
        let shared = Arc::new(Shared {
            inner: Mutex::new(Inner {
                at_next_seq: 1,
                ..Inner::default()
            }),
            frames: Condvar::new(),
            config: config.clone(),
        });
        // Start-up: CTRL 5 before the config handshake (§4.2).
        shared.lock().queue.push_back(AtCommand::Ctrl {
            mode: CTRL_ACK,
            arg: 0,
        });
        let mut threads = Vec::new();
        let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
            std::thread::Builder::new()
                .name(name.to_string())
                .spawn(f)
                .map_err(|e| Error::Link(format!("cannot start the {name} thread: {e}")))
        };
        let s = Arc::clone(&shared);
        threads.push(spawn("drone-at", Box::new(move || at_loop(&s, at)))?);
        let s = Arc::clone(&shared);
        threads.push(spawn(
            "drone-navdata",
            Box::new(move || navdata_loop(&s, nav)),
        )?);
        if config.video {
            let s = Arc::clone(&shared);
            threads.push(spawn("drone-video", Box::new(move || video_loop(&s)))?);
        }
        Ok(Drone { shared, threads })
    }

    /// The configuration.
    pub fn config(&self) -> &DroneConfig {
        &self.shared.config
    }

    /// A snapshot of the link and drone state.
    pub fn status(&self) -> Status {
        let g = self.shared.lock();
        let now = Instant::now();
        Status {
            navdata: g.navdata.clone(),
            navdata_packets: g.navdata_packets,
            navdata_age: g.navdata_at.map(|t| now.duration_since(t)),
            configured: g.configured,
            config_progress: g.config_progress,
            config_failed: g.config_failed.clone(),
            warnings: g.warnings,
            video: g.video,
            video_age: g.frame_at.map(|t| now.duration_since(t)),
            at_datagrams: g.at_datagrams,
            at_next_seq: g.at_next_seq,
            frame_to_pcmd: g.frame_to_pcmd,
            want_air: g.want_air,
            safety_landing: g.safety_landing,
            hover: g.hover,
            wakeups: g.wakeups,
            navdata_gap_max: g.navdata_gap_max,
            video_gap_max: g.video_gap_max,
            clearing_emergency: g.clearing_emergency.is_some(),
        }
    }

    /// A handle that reads the drone's state for a view from elsewhere while it flies.
    pub fn status_handle(&self) -> StatusHandle {
        StatusHandle(Arc::clone(&self.shared))
    }

    /// Starts a new window for [`Status::navdata_gap_max`] and [`Status::video_gap_max`].
    pub fn reset_gaps(&self) {
        let mut g = self.shared.lock();
        g.navdata_gap_max = Duration::ZERO;
        g.video_gap_max = Duration::ZERO;
    }

    /// The pre-flight gate over a window: resets the gaps, waits `window`, and returns the
    /// status at its end with every rule of [`safety::gate`] that failed (empty = ready).
    pub fn preflight(&self, window: Duration) -> (Status, Vec<GateFailure>) {
        self.reset_gaps();
        std::thread::sleep(window);
        let st = self.status();
        let failed = safety::gate(&st.gate_inputs(), &self.shared.config.limits);
        (st, failed)
    }

    /// Clears a latched emergency on the ground (state bit 31 set after a crash or a motor
    /// cut): REF with bit 8 toggled (on for [`EMERGENCY_TOGGLE`], off as long) until bit 31
    /// drops, as node-ar-drone and cvdrone do at start. Returns the state bits seen before
    /// (`None`: no emergency); fails when the drone is flying or the bit stays for `timeout`.
    pub fn clear_emergency(&self, timeout: Duration) -> Result<Option<u32>> {
        let st = self.wait_navdata(Duration::from_secs(3))?;
        let before = st.state();
        if before & state::EMERGENCY == 0 {
            return Ok(None);
        }
        if before & state::FLY != 0 {
            return Err(Error::Link(
                "the drone reports emergency (state bit 31) while flying (bit 0): not clearing it in the air".into(),
            ));
        }
        let since = Instant::now();
        {
            let mut g = self.shared.lock();
            g.want_air = false;
            g.motion = None;
            g.clearing_emergency = Some(since);
        }
        let end = since + timeout;
        loop {
            std::thread::sleep(Duration::from_millis(10));
            let mut g = self.shared.lock();
            let fresh = g.navdata_at.is_some_and(|t| t > since);
            let bit = g
                .navdata
                .as_ref()
                .is_some_and(|n| n.header.state & state::EMERGENCY != 0);
            if fresh && !bit {
                g.clearing_emergency = None;
                return Ok(Some(before));
            }
            if Instant::now() >= end {
                g.clearing_emergency = None;
                return Err(Error::Link(format!(
                    "the drone stays in emergency (navdata state bit 31) after {:.1} s of REF bit 8 toggles (state bits: {})",
                    timeout.as_secs_f64(),
                    state::names(before).join(" ")
                )));
            }
        }
    }

    /// Waits until demo navdata with a valid checksum has arrived.
    pub fn wait_navdata(&self, timeout: Duration) -> Result<Status> {
        let end = Instant::now() + timeout;
        loop {
            let st = self.status();
            if st.navdata.as_ref().is_some_and(|n| n.demo.is_some()) {
                return Ok(st);
            }
            if let Some(key) = &st.config_failed {
                return Err(self.config_error(key));
            }
            if Instant::now() >= end {
                let c = &self.shared.config;
                let why = if st.navdata_packets > 0 {
                    "navdata arrives but never in demo mode (config handshake failed)"
                } else {
                    "no navdata"
                };
                return Err(Error::Link(format!(
                    "{why} from {}:{} within {:.1} s ({} warnings)",
                    c.address,
                    c.navdata_port,
                    timeout.as_secs_f64(),
                    st.warnings.total()
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits until every key of [`DroneConfig::setup`] has been acknowledged; an error names the
    /// key whose ACK never came, or says how far the configuration got within `timeout`.
    pub fn wait_configured(&self, timeout: Duration) -> Result<Status> {
        let end = Instant::now() + timeout;
        loop {
            let st = self.status();
            if st.configured {
                return Ok(st);
            }
            if let Some(key) = &st.config_failed {
                return Err(self.config_error(key));
            }
            if Instant::now() >= end {
                let (done, total) = st.config_progress;
                return Err(Error::Link(format!(
                    "the drone's configuration did not finish within {:.1} s: {done} of {total} \
                     keys acknowledged (state bit 6){}",
                    timeout.as_secs_f64(),
                    if st.navdata_packets == 0 {
                        ", no navdata"
                    } else {
                        ""
                    }
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn config_error(&self, key: &str) -> Error {
        let ids = &self.shared.config.setup.ids;
        Error::Link(format!(
            "the drone never acknowledged CONFIG {key} (state bit 6 stayed clear in {CONFIG_TRIES} \
             tries of 500 ms, sent with CONFIG_IDS session {} profile {} application {}): \
             another application may hold the drone's configuration; close it (or restart the \
             drone) and connect again",
            ids.session, ids.profile, ids.application
        ))
    }

    /// Waits for a frame newer than `after` (a [`VideoFrame::serial`], 0 for any).
    pub fn next_frame(&self, after: u64, timeout: Duration) -> Option<VideoFrame> {
        let end = Instant::now() + timeout;
        let mut g = self.shared.lock();
        loop {
            if let Some(f) = g.frame.as_ref().filter(|f| f.serial > after) {
                return Some(f.clone());
            }
            let now = Instant::now();
            if now >= end || g.stop {
                return None;
            }
            g = match self.shared.frames.wait_timeout(g, end - now) {
                Ok((g, _)) => g,
                Err(e) => e.into_inner().0,
            };
        }
    }

    /// Queues a one-shot command for the next AT datagram.
    pub fn send(&self, cmd: AtCommand) {
        self.shared.lock().queue.push_back(cmd);
    }

    /// Sets the movement wish (None = hover); `caused_by` is the arrival time of the frame it
    /// answers, for the frame -> PCMD latency.
    pub fn set_motion(&self, motion: Option<Motion>, caused_by: Option<Instant>) {
        let mut g = self.shared.lock();
        g.motion = motion;
        g.motion_cause = caused_by;
    }

    /// Whether motion needs live video (hover when video is silent).
    pub fn set_needs_video(&self, needs: bool) {
        self.shared.lock().needs_video = needs;
    }

    /// Takes off: waits for the configuration ([`Drone::wait_configured`]), checks the drone is
    /// landed, not in emergency and charged, sends FTRIM on the ground, then REF take-off until
    /// navdata says FLYING or HOVERING; lands on timeout. A stop (a signal, or one asked before)
    /// is an error here; [`Drone::takeoff_until`] reports it.
    pub fn takeoff(&self) -> Result<()> {
        if self.takeoff_until(&mut || false)? {
            Ok(())
        } else {
            Err(Error::Link(
                "take-off stopped: a stop was requested (the drone lands)".into(),
            ))
        }
    }

    /// [`Drone::takeoff`], asking `stop` every 10 ms whether a stop was requested: then (or
    /// when a stop reached the AT thread, a signal) it returns `Ok(false)` and the drone lands;
    /// `Ok(true)` once airborne.
    pub fn takeoff_until(&self, stop: &mut dyn FnMut() -> bool) -> Result<bool> {
        if interrupt_requested() {
            return Err(Error::Link(
                "refusing take-off: this process was asked to stop (a signal or a panic)".into(),
            ));
        }
        // Never in the air with another application's ceiling, limits or camera.
        self.wait_configured(CONFIGURE_TIMEOUT)?;
        let st = self.wait_navdata(Duration::from_secs(3))?;
        let s = st.state();
        let limits = self.shared.config.limits;
        let battery = st
            .navdata
            .as_ref()
            .and_then(|n| n.demo)
            .map_or(0, |d| d.battery_percent);
        if s & state::EMERGENCY != 0 {
            return Err(Error::Link(
                "refusing take-off: the drone is in emergency (state bit 31)".into(),
            ));
        }
        if s & state::VBAT_LOW != 0 || battery < limits.min_battery_percent {
            return Err(Error::Link(format!(
                "refusing take-off: battery low ({battery} %, minimum {} %)",
                limits.min_battery_percent
            )));
        }
        if s & state::FLY == 0 {
            for _ in 0..10 {
                self.send(AtCommand::Ftrim);
                std::thread::sleep(self.shared.config.at_period);
            }
        }
        {
            let mut g = self.shared.lock();
            g.interrupted = false;
            g.safety_landing = None;
            g.motion = None;
            g.want_air = true;
            g.took_off = true;
        }
        let end = Instant::now() + self.shared.config.takeoff_timeout;
        loop {
            if stop() {
                self.interrupt();
                return Ok(false);
            }
            let st = self.status();
            match st.safety_landing {
                Some(LandReason::Interrupted) => return Ok(false),
                Some(reason) => {
                    return Err(Error::Link(format!(
                        "take-off aborted, landing: {reason:?}"
                    )))
                }
                None => {}
            }
            if st.state() & state::FLY != 0 && safety::is_airborne_steady(st.major()) {
                return Ok(true);
            }
            if Instant::now() >= end {
                self.shared.lock().want_air = false;
                return Err(Error::Link(format!(
                    "take-off timed out after {:.0} s (control state {}); landing",
                    self.shared.config.takeoff_timeout.as_secs_f64(),
                    st.major().map_or("none", ctrl::name)
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Lands: hover PCMD and REF land every period until navdata says LANDED, or the timeout.
    pub fn land(&self) -> Result<()> {
        {
            let mut g = self.shared.lock();
            g.want_air = false;
            g.motion = None;
        }
        self.wait_landed(self.shared.config.land_timeout)
    }

    fn wait_landed(&self, timeout: Duration) -> Result<()> {
        let since = Instant::now();
        let end = since + timeout;
        // Only navdata sent after the drone had the land REF counts: a packet older than that
        // says LANDED during the first moments of a take-off (q right after the take-off REF).
        let settle = self.shared.config.at_period * 3;
        loop {
            let st = self.status();
            let waited = since.elapsed();
            let after_land = st
                .navdata_age
                .is_some_and(|a| waited > settle && a < waited - settle);
            if st.landed()
                && after_land
                && st
                    .navdata_age
                    .is_some_and(|a| a < Duration::from_millis(500))
            {
                return Ok(());
            }
            if Instant::now() >= end {
                return Err(Error::Link(format!(
                    "the drone did not report LANDED within {:.0} s",
                    timeout.as_secs_f64()
                )));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Emergency cut-off: REF with bit 8 until state bit 31 changes. Motors stop at once.
    pub fn emergency(&self) {
        let mut g = self.shared.lock();
        let was = g
            .navdata
            .as_ref()
            .is_some_and(|n| n.header.state & state::EMERGENCY != 0);
        g.emergency_from = Some((was, Instant::now()));
        g.want_air = false;
        g.motion = None;
    }

    /// Asks this drone to land now (as Ctrl-C would); returns at once.
    pub fn interrupt(&self) {
        self.shared.lock().interrupted = true;
    }

    /// Lands if needed, then stops the threads.
    pub fn shutdown(mut self) -> Result<()> {
        let r = self.finish();
        self.threads.clear();
        r
    }

    fn finish(&mut self) -> Result<()> {
        let result = {
            let st = self.status();
            let flying = st.want_air || st.state() & state::FLY != 0 || self.shared.lock().took_off;
            if flying {
                self.land()
            } else {
                Ok(())
            }
        };
        self.shared.lock().stop = true;
        self.shared.frames.notify_all();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        result
    }
}

impl Drop for Drone {
    fn drop(&mut self) {
        if !self.threads.is_empty() {
            let _ = self.finish();
        }
    }
}

fn at_loop(shared: &Shared, socket: UdpSocket) {
    let c = &shared.config;
    let dest = SocketAddr::new(c.address, c.at_port);
    let mut seq = AtSequencer::new();
    let mut next = Instant::now();
    let mut cmds = Vec::with_capacity(8);
    loop {
        let now = Instant::now();
        let cause;
        {
            let mut g = shared.lock();
            if g.stop {
                return;
            }
            if crate::stop::signalled() {
                g.interrupted = true;
            }
            let nav_state = g.navdata.as_ref().map_or(0, |n| n.header.state);
            let emergency = match g.emergency_from {
                Some((was, since)) => {
                    let now_bit = nav_state & state::EMERGENCY != 0;
                    if (g.navdata_at.is_some_and(|t| t > since) && now_bit != was)
                        || now.duration_since(since) > Duration::from_secs(3)
                    {
                        g.emergency_from = None;
                        false
                    } else {
                        true
                    }
                }
                None => match g.clearing_emergency {
                    // Toggle bit 8: on for one toggle time, off for the next, until cleared.
                    Some(since) => {
                        let n =
                            now.duration_since(since).as_millis() / EMERGENCY_TOGGLE.as_millis();
                        n.is_multiple_of(2)
                    }
                    None => false,
                },
            };
            let demo = g.navdata.as_ref().and_then(|n| n.demo);
            let inputs = Inputs {
                want_air: g.want_air,
                motion: g.motion,
                needs_video: g.needs_video,
                navdata_age: g.navdata_at.map(|t| now.duration_since(t)),
                video_age: g.frame_at.map(|t| now.duration_since(t)),
                state: nav_state,
                major: demo.map(|d| d.major()),
                battery: demo.map(|d| d.battery_percent),
                interrupted: g.interrupted,
                emergency,
            };
            let d = safety::decide(&inputs, &c.limits);
            if let Some(reason) = d.land {
                g.want_air = false;
                g.motion = None;
                g.safety_landing = Some(reason);
            }
            g.hover = d.hover;
            cmds.clear();
            cmds.push(AtCommand::Ref { input: d.ref_input });
            let progressive = d.hover.is_none();
            cmds.push(d.pcmd);
            cmds.extend(g.queue.drain(..));
            if nav_state & state::COM_WATCHDOG != 0 {
                cmds.push(AtCommand::Comwdg);
            }
            cause = if progressive {
                g.motion_cause.take()
            } else {
                None
            };
        }
        let grams = seq.pack(&cmds);
        let mut sent = 0;
        for g in &grams {
            if socket.send_to(g, dest).is_ok() {
                sent += 1;
            }
        }
        {
            let mut g = shared.lock();
            g.at_datagrams += sent;
            g.at_next_seq = seq.next_seq();
            if let Some(t) = cause {
                g.frame_to_pcmd.add(Instant::now().duration_since(t));
            }
        }
        next += c.at_period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
}

/// The configuration handshake of §4.2, one key at a time: clear ACK, CONFIG_IDS + CONFIG, wait
/// ACK, clear ACK, next key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Handshake {
    Idle,
    ClearBefore(Instant),
    WaitAck(Instant),
    ClearAfter(Instant),
    Done,
    Failed,
}

fn navdata_loop(shared: &Shared, socket: UdpSocket) {
    let c = &shared.config;
    let drone = SocketAddr::new(c.address, c.navdata_port);
    let _ = socket.set_read_timeout(Some(Duration::from_millis(20)));
    let mut buf = vec![0u8; navdata::MAX_PACKET];
    let mut last_wakeup: Option<Instant> = None;
    let mut last_valid: Option<Instant> = None;
    let mut last_seq: Option<u32> = None;
    let mut hs = Handshake::Idle;
    let mut last_ctrl = Instant::now();
    let keys = c.setup.keys();
    let mut key = 0usize;
    let mut tries = 0u32;
    let ids = match c.setup.ids.checked() {
        Ok(ids) => ids,
        Err(e) => {
            // Refused by Drone::connect already; nothing can be configured with such ids.
            shared.lock().config_failed = Some(format!("(no key: {e})"));
            hs = Handshake::Failed;
            Default::default()
        }
    };
    loop {
        if shared.lock().stop {
            return;
        }
        let now = Instant::now();
        let silent = last_valid.is_none_or(|t| now.duration_since(t) > Duration::from_millis(100));
        if silent && last_wakeup.is_none_or(|t| now.duration_since(t) >= Duration::from_millis(100))
        {
            let _ = socket.send_to(&[1, 0, 0, 0], drone);
            last_wakeup = Some(now);
            shared.lock().wakeups += 1;
        }
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(r) => r,
            Err(_) => continue,
        };
        if from != drone {
            shared.lock().warnings.foreign_source += 1;
            continue;
        }
        let nav = match navdata::parse(&buf[..n]) {
            Ok(nav) => nav,
            Err(e) => {
                let mut g = shared.lock();
                let w = &mut g.warnings;
                match e {
                    NavdataError::Truncated { .. }
                    | NavdataError::OptionPastEnd { .. }
                    | NavdataError::NoChecksum => w.truncated += 1,
                    NavdataError::BadMagic(_) => w.bad_magic += 1,
                    NavdataError::BadChecksum { .. } => w.bad_checksum += 1,
                    NavdataError::OptionTooSmall { .. } | NavdataError::OptionSize { .. } => {
                        w.bad_option += 1
                    }
                }
                continue;
            }
        };
        let now = Instant::now();
        let s = nav.header.state;
        // Reset the expected sequence after a timeout or when the com watchdog is set (§5.1).
        let reset = s & state::COM_WATCHDOG != 0
            || last_valid.is_none_or(|t| now.duration_since(t) > c.limits.navdata_hover_after);
        if !reset && last_seq.is_some_and(|q| nav.header.sequence <= q) {
            shared.lock().warnings.stale_sequence += 1;
            continue;
        }
        last_seq = Some(nav.header.sequence);
        last_valid = Some(now);
        let ack = s & state::COMMAND != 0;
        // Bootstrap or full navdata after the configuration: the drone rebooted (its keys are
        // back to what it stored), so everything is sent again.
        let needs_config = s & state::NAVDATA_BOOTSTRAP != 0 || s & state::NAVDATA_DEMO == 0;
        let mut queue = Vec::new();
        let resend = now.duration_since(last_ctrl) >= Duration::from_millis(50);
        let clear = || AtCommand::Ctrl {
            mode: CTRL_ACK,
            arg: 0,
        };
        let mut failed = None;
        hs = match hs {
            Handshake::Idle => Handshake::ClearBefore(now),
            Handshake::Done if needs_config => {
                key = 0;
                tries = 0;
                Handshake::ClearBefore(now)
            }
            Handshake::ClearBefore(t) => {
                if !ack {
                    // CONFIG_IDS then CONFIG, adjacent in one datagram (the queue keeps order).
                    match keys.get(key).map(|(k, v)| config_with_ids(&ids, k, v)) {
                        Some(Ok(cmds)) => {
                            queue.extend(cmds);
                            Handshake::WaitAck(now)
                        }
                        Some(Err(e)) => {
                            failed = Some(e.to_string());
                            Handshake::Failed
                        }
                        None => Handshake::Done,
                    }
                } else {
                    if resend {
                        queue.push(clear());
                    }
                    Handshake::ClearBefore(t)
                }
            }
            Handshake::WaitAck(t) => {
                if ack {
                    queue.push(clear());
                    Handshake::ClearAfter(now)
                } else if now.duration_since(t) > Duration::from_millis(500) {
                    shared.lock().warnings.config_timeouts += 1;
                    tries += 1;
                    if tries >= CONFIG_TRIES {
                        failed = keys.get(key).map(|(k, v)| format!("{k} = {v}"));
                        Handshake::Failed
                    } else {
                        Handshake::ClearBefore(now)
                    }
                } else {
                    Handshake::WaitAck(t)
                }
            }
            Handshake::ClearAfter(t) => {
                if !ack {
                    key += 1;
                    tries = 0;
                    if key >= keys.len() {
                        Handshake::Done
                    } else {
                        Handshake::ClearBefore(now)
                    }
                } else {
                    if resend {
                        queue.push(clear());
                    }
                    if now.duration_since(t) > Duration::from_millis(500) {
                        shared.lock().warnings.config_timeouts += 1;
                        Handshake::ClearBefore(now)
                    } else {
                        Handshake::ClearAfter(t)
                    }
                }
            }
            other => other,
        };
        if !queue.is_empty() {
            last_ctrl = now;
        }
        let mut g = shared.lock();
        g.queue.extend(queue);
        g.configured = hs == Handshake::Done;
        g.config_progress = (key.min(keys.len()), keys.len());
        if failed.is_some() {
            g.config_failed = failed;
        }
        g.navdata = Some(nav);
        if let Some(prev) = g.navdata_at {
            g.navdata_gap_max = g.navdata_gap_max.max(now.duration_since(prev));
        }
        g.navdata_at = Some(now);
        g.navdata_packets += 1;
    }
}

fn video_loop(shared: &Shared) {
    let c = &shared.config;
    let addr = SocketAddr::new(c.address, c.video_port);
    let mut buf = vec![0u8; 64 * 1024];
    let (fw, fh) = c.frame_size;
    loop {
        if shared.lock().stop {
            return;
        }
        let Ok(mut stream) = TcpStream::connect_timeout(&addr, Duration::from_secs(1)) else {
            std::thread::sleep(Duration::from_millis(300));
            continue;
        };
        let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
        let _ = stream.set_nodelay(true);
        let Ok(mut decoder) = H264Decoder::new() else {
            std::thread::sleep(Duration::from_secs(1));
            continue;
        };
        shared.lock().video.connections += 1;
        let mut reader = PaveReader::new();
        let mut last_data = Instant::now();
        let mut skipped_before = 0;
        loop {
            if shared.lock().stop {
                return;
            }
            match stream.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    let arrived = Instant::now();
                    last_data = arrived;
                    reader.push(&buf[..n]);
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    // NAD: 1 s without data is a failure; reconnect.
                    if last_data.elapsed() > Duration::from_secs(1) {
                        break;
                    }
                    continue;
                }
                Err(_) => break,
            }
            let arrived = last_data;
            // Decode every complete record (P frames need their references), publish the newest.
            let mut newest = None;
            let mut records = 0;
            let mut decoded = 0;
            let mut errors = 0;
            let (mut other_records, mut other_codec) = (0, None);
            while let Some((h, payload)) = reader.next_record() {
                records += 1;
                if h.video_codec != CODEC_H264 {
                    // Not H.264 (MJPEG or another codec a previous app set): not decodable here.
                    other_records += 1;
                    other_codec = Some(h.video_codec);
                    continue;
                }
                let display = (usize::from(h.display_width), usize::from(h.display_height));
                match decoder.decode(&payload, h.is_idr(), display) {
                    Ok(true) => {
                        decoded += 1;
                        newest = Some((h, display));
                    }
                    Ok(false) => {}
                    Err(_) => errors += 1,
                }
            }
            let skipped = reader.skipped_bytes();
            let published = newest.map(|(h, display)| {
                let mut gray = GrayFrame::new(fw, fh);
                decoder.gray_into(&mut gray);
                VideoFrame {
                    gray,
                    frame_number: h.frame_number,
                    timestamp_ms: h.timestamp_ms,
                    display,
                    arrived,
                    decoded: Instant::now(),
                    serial: 0,
                }
            });
            let mut g = shared.lock();
            let v = &mut g.video;
            v.records += records;
            v.decoded += decoded;
            v.decode_errors += errors;
            v.other_codec_records += other_records;
            if other_codec.is_some() {
                v.other_codec = other_codec;
            }
            v.skipped_bytes += skipped - skipped_before;
            skipped_before = skipped;
            if decoded > 1 {
                v.dropped_stale += decoded - 1;
            }
            if let Some(mut f) = published {
                v.published += 1;
                v.display = f.display;
                v.decode_latency.add(f.decoded.duration_since(f.arrived));
                g.serial += 1;
                f.serial = g.serial;
                if let Some(prev) = g.frame_at {
                    g.video_gap_max = g.video_gap_max.max(f.decoded.duration_since(prev));
                }
                g.frame_at = Some(f.decoded);
                g.frame = Some(f);
                drop(g);
                shared.frames.notify_all();
            }
        }
        std::thread::sleep(Duration::from_millis(300));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_ids_precede_config_and_are_checked() {
        let ids = ["d2e081a3", "be27e2e4", "d87f7e0c"].map(String::from);
        let [a, b] = config_with_ids(&ids, "general:navdata_demo", "TRUE").unwrap();
        let mut seq = AtSequencer::new();
        let grams = seq.pack(&[a, b]);
        assert_eq!(grams.len(), 1, "one datagram");
        assert_eq!(
            String::from_utf8(grams[0].clone()).unwrap(),
            "AT*CONFIG_IDS=1,\"d2e081a3\",\"be27e2e4\",\"d87f7e0c\"\r\
             AT*CONFIG=2,\"general:navdata_demo\",\"TRUE\"\r"
        );
        let bad = ["0000000", "00000000", "00000000"].map(String::from);
        assert!(config_with_ids(&bad, "general:navdata_demo", "TRUE").is_err());
        let bad = ["0000000g", "00000000", "00000000"].map(String::from);
        assert!(config_with_ids(&bad, "general:navdata_demo", "TRUE").is_err());
        // By default sudav opens its own session (setup.rs), never the default one.
        assert_eq!(DroneConfig::default().setup.ids, setup::ConfigIds::sudav());
    }
}
