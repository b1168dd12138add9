//! The emulator's threads: navdata on UDP 5554 (to the last wake-up source, from the 5554
//! socket), AT commands on UDP 5556 (from any source port), the config dump on TCP 5559, and the
//! video stream on TCP 5555 (several clients, each starting at an IDR record).

use std::io::{ErrorKind, Write};
use std::net::{TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::at_apply::Effect;
use super::codec::{self, NavdataOut, PaveOut};
use super::video::{CameraView, EncodedPicture, EncoderFactory, VideoPipeline};
use super::{SharedState, Silence};

/// Largest AT datagram the drone accepts.
const MAX_AT_DATAGRAM: usize = 1024;

/// Navdata timing fixed at start.
pub(super) struct NavdataTiming {
    pub demo_period: Duration,
    pub full_period: Duration,
    pub restart_seq: bool,
    pub silence: Option<Silence>,
    pub impairments: super::Impairments,
}

/// Time since the first take-off, if any.
fn since_takeoff(first: Option<f64>, now: f64) -> Option<f64> {
    first.map(|t| now - t)
}

/// Receives wake-ups, ticks the drone, and sends navdata at the demo or full rate.
pub(super) fn navdata_loop(shared: &SharedState, sock: &UdpSocket, timing: &NavdataTiming) {
    let mut buf = [0u8; 2048];
    let mut next_send = shared.now();
    let mut was_alive = false;
    let imp = &timing.impairments;
    let mut loss = super::LossDraw::new(imp.seed);
    let mut delayed: std::collections::VecDeque<(f64, Vec<u8>, std::net::SocketAddr)> =
        std::collections::VecDeque::new();
    while !shared.stopped() {
        // Packets held back by the added latency leave when due.
        while delayed.front().is_some_and(|d| d.0 <= shared.now()) {
            if let Some((_, packet, dest)) = delayed.pop_front() {
                send_navdata(shared, sock, &packet, dest);
            }
        }
        let now = shared.now();
        let wait = (next_send - now).clamp(0.001, 0.01);
        let _ = sock.set_read_timeout(Some(Duration::from_secs_f64(wait)));
        if let Ok((_, src)) = sock.recv_from(&mut buf) {
            let now = shared.now();
            let mut core = shared.lock();
            core.nav_dest = Some(src);
            core.last_rx_s = Some(now);
        }
        let now = shared.now();
        if now < next_send {
            shared.lock().drone.tick(now);
            continue;
        }
        let mut core = shared.lock();
        core.drone.tick(now);
        if core.first_takeoff_s.is_none() && core.drone.motors_on() {
            core.first_takeoff_s = Some(now);
        }
        let period = if core.drone.bootstrap || core.drone.demo() {
            timing.demo_period
        } else {
            timing.full_period
        };
        next_send = if now - next_send > period.as_secs_f64() {
            now
        } else {
            next_send
        } + period.as_secs_f64();
        let alive = core
            .last_rx_s
            .is_some_and(|t| now - t <= core.drone.settings.timing.link_timeout_s);
        if !alive {
            if was_alive && timing.restart_seq {
                core.nav_seq = 0;
            }
            was_alive = false;
            continue;
        }
        was_alive = true;
        let since = since_takeoff(core.first_takeoff_s, now);
        let silenced = shared.navdata_silenced.load(Ordering::Relaxed)
            || timing.silence.is_some_and(|s| s.active(since))
            || imp.navdata_stalls.iter().any(|s| s.active(since));
        let Some(dest) = core.nav_dest else { continue };
        if silenced {
            continue;
        }
        core.nav_seq = core.nav_seq.wrapping_add(1);
        let out = navdata_packet(&core.drone, core.nav_seq, now);
        drop(core);
        let packet = codec::encode_navdata(&out);
        if loss.drop(imp.loss) {
            continue;
        }
        if imp.navdata_latency.is_zero() {
            send_navdata(shared, sock, &packet, dest);
        } else {
            delayed.push_back((now + imp.navdata_latency.as_secs_f64(), packet, dest));
        }
    }
}

fn send_navdata(shared: &SharedState, sock: &UdpSocket, packet: &[u8], dest: std::net::SocketAddr) {
    match sock.send_to(packet, dest) {
        Ok(_) => {
            shared.navdata_sent.fetch_add(1, Ordering::Relaxed);
        }
        Err(e) => shared.note_error(format!("navdata to {dest}: {e}")),
    }
}

/// The packet the drone sends at `now`: bootstrap = header + checksum; demo = the options of
/// `general:navdata_options`; full = those plus demo and time.
fn navdata_packet(drone: &super::state::DroneState, seq: u32, now: f64) -> NavdataOut {
    let mut out = NavdataOut {
        state: drone.state_bits(now),
        seq,
        ..NavdataOut::default()
    };
    if drone.bootstrap {
        return out;
    }
    let mut mask = drone.config.get_u32("general:navdata_options", 65537) & 0x0FFF_FFFF;
    if !drone.demo() {
        mask |= 0b11;
    }
    if mask & 1 != 0 {
        out.demo = Some(drone.demo_values(now));
    }
    if mask & 2 != 0 {
        let secs = (now.floor() as u32) & 0x7FF;
        let usecs = ((now.fract() * 1e6) as u32).min(999_999);
        out.time = Some((secs << 21) | usecs);
    }
    out.zero_options = mask & !0b11;
    out
}

/// Receives AT datagrams from any source and applies them; writes config dumps on 5559.
pub(super) fn at_loop(
    shared: &SharedState,
    sock: &UdpSocket,
    control: &Mutex<Vec<TcpStream>>,
    loss: f64,
    seed: u64,
) {
    let mut buf = [0u8; 4096];
    let mut draws = super::LossDraw::new(seed ^ 0xA7);
    let _ = sock.set_read_timeout(Some(Duration::from_millis(50)));
    while !shared.stopped() {
        let Ok((n, _src)) = sock.recv_from(&mut buf) else {
            continue;
        };
        if draws.drop(loss) {
            // Lost on the link: the drone never sees it.
            continue;
        }
        let now = shared.now();
        if n > MAX_AT_DATAGRAM {
            shared.at_dropped.fetch_add(1, Ordering::Relaxed);
            shared.lock().last_rx_s = Some(now);
            continue;
        }
        let (commands, malformed) = codec::parse_at(&buf[..n]);
        shared
            .at_dropped
            .fetch_add(malformed as u64, Ordering::Relaxed);
        let mut effects = Vec::new();
        {
            let mut core = shared.lock();
            core.last_rx_s = Some(now);
            for c in &commands {
                let (accepted, effect) = core.drone.apply(c, now);
                let counter = if accepted {
                    &shared.at_accepted
                } else {
                    &shared.at_dropped
                };
                counter.fetch_add(1, Ordering::Relaxed);
                if effect != Effect::None {
                    let text = match effect {
                        Effect::ConfigDump => core.drone.config.dump(),
                        _ => core.drone.config.custom_list(),
                    };
                    effects.push(text);
                }
            }
            if core.first_takeoff_s.is_none() && core.drone.motors_on() {
                core.first_takeoff_s = Some(now);
            }
        }
        for text in effects {
            let mut bytes = text.into_bytes();
            bytes.push(0);
            let mut clients = control.lock().unwrap_or_else(|e| e.into_inner());
            clients.retain_mut(|c| c.write_all(&bytes).and_then(|_| c.flush()).is_ok());
            drop(clients);
            shared.lock().drone.acknowledge();
        }
    }
}

/// Accepts control (5559) connections; dumps are written to all of them.
pub(super) fn control_accept(
    shared: &SharedState,
    listener: &TcpListener,
    clients: &Mutex<Vec<TcpStream>>,
) {
    let _ = listener.set_nonblocking(true);
    while !shared.stopped() {
        match listener.accept() {
            Ok((stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let _ = stream.set_nodelay(true);
                let _ = stream.set_write_timeout(Some(Duration::from_secs(1)));
                clients
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(stream);
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// Video options fixed at start.
pub(super) struct VideoSettingsFixed {
    pub enabled: bool,
    pub fps: Option<u32>,
    pub idr_interval: Duration,
    pub header_68: bool,
    pub silence: Option<Silence>,
    /// PaVE codec byte written in every record.
    pub codec: u8,
}

/// One connected video client as the encoder sees it.
struct VideoClient {
    tx: SyncSender<Arc<EncodedPicture>>,
    alive: Arc<AtomicBool>,
    /// Skip P frames until the next IDR (at connect, and after a dropped frame).
    wait_idr: bool,
}

/// Writes records to one client: its own frame numbers, timestamps and stream position.
fn video_writer(
    mut stream: TcpStream,
    rx: Receiver<Arc<EncodedPicture>>,
    alive: Arc<AtomicBool>,
    header_68: bool,
    codec: u8,
) {
    let start = Instant::now();
    let mut frame_number = 0u32;
    let mut position = 0u64;
    let _ = stream.set_nodelay(true);
    let _ = stream.set_write_timeout(Some(Duration::from_secs(2)));
    while alive.load(Ordering::Relaxed) {
        let frame = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(f) => f,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        frame_number = frame_number.wrapping_add(1);
        let p = PaveOut {
            header_size: if header_68 { 68 } else { 64 },
            payload_size: u32::try_from(frame.payload.len()).unwrap_or(u32::MAX),
            width: frame.width,
            height: frame.height,
            frame_number,
            timestamp_ms: u32::try_from(start.elapsed().as_millis()).unwrap_or(u32::MAX),
            idr: frame.idr,
            sps_size: frame.sps_size,
            pps_size: frame.pps_size,
            stream_position: position,
            mpeg4: frame.mpeg4,
        };
        let mut header = codec::encode_pave(&p);
        // Byte 5 of the PaVE header is video_codec (parrot_video_encapsulation_t). The
        // rehearsal override (`--pave-codec`) wins; by default the byte is what the configured
        // `video:video_codec` streams (H.264, or MPEG-4 for the MPEG-4 codecs).
        if codec != crate::drone::pave::CODEC_H264 {
            header[5] = codec;
        }
        position += frame.payload.len() as u64;
        if stream
            .write_all(&header)
            .and_then(|_| stream.write_all(&frame.payload))
            .is_err()
        {
            break;
        }
    }
    alive.store(false, Ordering::Relaxed);
}

/// Accepts video clients, renders and encodes at the frame rate, and fans records out.
pub(super) fn video_loop(
    shared: &SharedState,
    listener: TcpListener,
    camera: Box<dyn CameraView>,
    seed: u64,
    encoders: EncoderFactory,
    cfg: &VideoSettingsFixed,
) {
    let _ = listener.set_nonblocking(true);
    let mut clients: Vec<VideoClient> = Vec::new();
    let mut pipeline = VideoPipeline::new(camera, seed, encoders, 30);
    let mut frame = EncodedPicture::default();
    let mut generation = u64::MAX;
    let mut force_idr = true;
    let mut next = Instant::now();
    let mut last_idr = Instant::now();
    let mut failing = false;
    let mut mpeg4_frames = 0u32;
    while !shared.stopped() {
        loop {
            match listener.accept() {
                Ok((stream, _)) => {
                    let _ = stream.set_nonblocking(false);
                    let (tx, rx) = mpsc::sync_channel(3);
                    let alive = Arc::new(AtomicBool::new(true));
                    let a = alive.clone();
                    let (h68, pave_codec) = (cfg.header_68, cfg.codec);
                    let spawned = std::thread::Builder::new()
                        .name("emulator-video-client".into())
                        .spawn(move || video_writer(stream, rx, a, h68, pave_codec));
                    if spawned.is_ok() {
                        clients.push(VideoClient {
                            tx,
                            alive,
                            wait_idr: true,
                        });
                        force_idr = true;
                    }
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(_) => break,
            }
        }
        clients.retain(|c| c.alive.load(Ordering::Relaxed));
        shared
            .video_clients
            .store(clients.len() as u64, Ordering::Relaxed);
        let now_s = shared.now();
        let (pose, settings, gen, silenced) = {
            let core = shared.lock();
            let silenced = cfg
                .silence
                .is_some_and(|s| s.active(since_takeoff(core.first_takeoff_s, now_s)));
            (
                core.drone.body.pose,
                core.drone.config.video(),
                core.drone.video_generation,
                silenced,
            )
        };
        let silenced = silenced || shared.video_silenced.load(Ordering::Relaxed);
        let fps = cfg.fps.unwrap_or(settings.fps).clamp(1, 60);
        let period = Duration::from_secs_f64(1.0 / f64::from(fps));
        if !cfg.enabled || clients.is_empty() || silenced {
            // Nothing encoded without viewers; the stream resumes with an IDR.
            force_idr = true;
            std::thread::sleep(Duration::from_millis(10).min(period));
            next = Instant::now();
            continue;
        }
        if gen != generation {
            generation = gen;
            force_idr = true;
            for c in &mut clients {
                c.wait_idr = true;
            }
        }
        if last_idr.elapsed() >= cfg.idr_interval {
            force_idr = true;
        }
        match pipeline.next_frame(
            &pose,
            settings.channel,
            settings.display_size(),
            fps,
            force_idr,
            &mut frame,
        ) {
            Ok(()) if frame.payload.is_empty() => {}
            Ok(()) => {
                failing = false;
                if frame.idr {
                    force_idr = false;
                    last_idr = Instant::now();
                }
                frame.mpeg4 = settings.mpeg4_live();
                if frame.mpeg4 {
                    mpeg4_frames = mpeg4_frames.wrapping_add(1);
                    frame.payload = codec::mpeg4_visual_payload(frame.idr, mpeg4_frames);
                    (frame.sps_size, frame.pps_size) = (0, 0);
                }
                let shared_frame = Arc::new(std::mem::take(&mut frame));
                for c in &mut clients {
                    if c.wait_idr && !shared_frame.idr {
                        continue;
                    }
                    match c.tx.try_send(shared_frame.clone()) {
                        Ok(()) => {
                            c.wait_idr = false;
                            shared.video_records.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(TrySendError::Full(_)) => {
                            c.wait_idr = true;
                            force_idr = true;
                        }
                        Err(TrySendError::Disconnected(_)) => {
                            c.alive.store(false, Ordering::Relaxed)
                        }
                    }
                }
                frame.payload = Arc::try_unwrap(shared_frame)
                    .map(|f| f.payload)
                    .unwrap_or_default();
            }
            Err(e) => {
                if !failing {
                    shared.note_error(format!("video: {e}"));
                }
                failing = true;
            }
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
    for c in &clients {
        c.alive.store(false, Ordering::Relaxed);
    }
}
