//! `sudav check --drone IP`: connects to an AR.Drone 2.0 (or `sudav emulate`) and reports
//! battery, control state, state bits, navdata rate and video size, frame rate and decode latency,
//! then applies the pre-flight gate of the take-off ([`sudav::drone::safety::gate`]) to the whole
//! measurement window and fails naming each rule that failed.

use crate::cli::out::outln;
use anyhow::{bail, Context};
use std::net::IpAddr;
use std::time::{Duration, Instant};
use sudav::drone::client::{Drone, DroneConfig};
use sudav::drone::navdata::{ctrl, state};

/// The drone's ports: shared by `check`, `fly --drone` and `record --drone`.
#[derive(clap::Args, Clone, Debug)]
pub struct PortArgs {
    /// UDP port the drone receives AT commands on.
    #[arg(long, default_value_t = sudav::drone::AT_PORT)]
    pub at_port: u16,
    /// UDP port the drone sends navdata from (the wake-up goes there).
    #[arg(long, default_value_t = sudav::drone::NAVDATA_PORT)]
    pub navdata_port: u16,
    /// TCP port of the drone's H.264 video stream.
    #[arg(long, default_value_t = sudav::drone::VIDEO_PORT)]
    pub video_port: u16,
}

impl PortArgs {
    /// The client configuration for the drone at `address`.
    pub fn config(&self, address: IpAddr) -> DroneConfig {
        DroneConfig {
            address,
            at_port: self.at_port,
            navdata_port: self.navdata_port,
            video_port: self.video_port,
            ..DroneConfig::default()
        }
    }
}

/// Arguments of `sudav check`.
#[derive(clap::Args)]
pub struct Args {
    /// The drone's IP address (192.168.1.1 on its own Wi-Fi, 127.0.0.1 for `sudav emulate`).
    #[arg(long, value_name = "IP", default_value = sudav::drone::DEFAULT_ADDRESS)]
    pub drone: IpAddr,
    /// The drone's ports.
    #[command(flatten)]
    pub ports: PortArgs,
    /// How long to measure the navdata and video rates, seconds.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
}

/// Connects, measures, prints; fails naming the part that does not answer.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.seconds > 0.0 && args.seconds <= 600.0) {
        bail!("invalid --seconds: {} (0 < s <= 600)", args.seconds);
    }
    let config = args.ports.config(args.drone);
    let (ip, p) = (args.drone, &args.ports);
    outln!(
        "drone {ip}: AT udp/{}, navdata udp/{}, video tcp/{}",
        p.at_port,
        p.navdata_port,
        p.video_port
    );
    let limits = config.limits;
    let drone = Drone::connect(config).context("cannot start the drone client")?;
    let first = match drone.wait_navdata(Duration::from_secs(3)) {
        Ok(st) => st,
        Err(e) if drone.status().navdata_packets == 0 => {
            return Err(anyhow::Error::new(e).context(no_answer_hint(ip)))
        }
        Err(e) => return Err(e.into()),
    };
    let window = Duration::from_secs_f64(args.seconds);
    let t0 = Instant::now();
    let (n0, v0) = (first.navdata_packets, first.video.published);
    // The same gate as the take-off of `fly --drone` and `record --drone`, over the whole window.
    let (st, failed) = drone.preflight(window);
    let secs = t0.elapsed().as_secs_f64();
    let frame_size = drone.config().frame_size;
    drone.shutdown()?;
    let nav_rate = (st.navdata_packets - n0) as f64 / secs;
    if let Some(demo) = st.navdata.as_ref().and_then(|n| n.demo) {
        let s = st.state();
        outln!(
            "battery: {} %{}",
            demo.battery_percent,
            if s & state::VBAT_LOW != 0 {
                " (LOW)"
            } else {
                ""
            }
        );
        outln!(
            "control state: {} (major {}, minor {})",
            ctrl::name(demo.major()),
            demo.major(),
            demo.minor()
        );
        outln!("state bits: 0x{s:08X} {}", state::names(s).join(" "));
        outln!(
            "altitude {:.2} m, attitude theta {:.1} phi {:.1} psi {:.1} deg",
            f64::from(demo.altitude_mm) / 1000.0,
            demo.theta_mdeg / 1000.0,
            demo.phi_mdeg / 1000.0,
            demo.psi_mdeg / 1000.0
        );
    }
    let w = st.warnings;
    outln!(
        "navdata: {:.1} Hz ({} packets in {secs:.1} s, longest gap {:.2} s), demo handshake {}, {} warnings \
         (truncated {}, magic {}, checksum {}, option {}, foreign {}, stale {}, config timeouts {})",
        nav_rate,
        st.navdata_packets - n0,
        st.gate_inputs().navdata_gap.unwrap_or_default().as_secs_f64(),
        if st.configured { "done" } else { "not done" },
        w.total(),
        w.truncated,
        w.bad_magic,
        w.bad_checksum,
        w.bad_option,
        w.foreign_source,
        w.stale_sequence,
        w.config_timeouts
    );
    let v = st.video;
    let fps = (v.published - v0) as f64 / secs;
    if v.published > 0 {
        let f = frame_size;
        outln!(
            "video: {}x{} shown, {}x{} gray frames, {fps:.1} fps, decode latency mean {:.1} ms max {:.1} ms \
             (socket arrival -> decoded frame), {} records, {} stale dropped, {} bytes skipped, {} decode errors, {} connections",
            v.display.0,
            v.display.1,
            f.0,
            f.1,
            v.decode_latency.mean_s() * 1e3,
            v.decode_latency.max_s * 1e3,
            v.records,
            v.dropped_stale,
            v.skipped_bytes,
            v.decode_errors,
            v.connections
        );
    } else if v.connections == 0 {
        outln!("video: no TCP connection to {ip}:{}", p.video_port);
    } else {
        outln!(
            "video: connected to {ip}:{} but no frame decoded in {secs:.1} s ({} records, {} not H.264, {} decode errors)",
            p.video_port,
            v.records,
            v.other_codec_records,
            v.decode_errors
        );
    }
    if failed.is_empty() {
        outln!("ok");
        return Ok(());
    }
    for f in &failed {
        outln!("FAILED {}", f.describe(&limits));
    }
    let rules: Vec<&str> = failed.iter().map(|f| f.rule()).collect();
    bail!(
        "the drone is not ready to fly: {} (the same rules refuse the take-off of fly --drone and record --drone)",
        rules.join(", ")
    )
}

/// The hint when nothing answers at `ip`.
pub fn no_answer_hint(ip: IpAddr) -> String {
    if ip.is_loopback() {
        format!("nothing answers at {ip}: is `sudav emulate` running (with these ports)?")
    } else {
        format!(
            "nothing answers at {ip}: is this computer on the drone's Wi-Fi (ardrone2_...), \
             with no other app connected to the drone? (for the emulator: `sudav emulate`, \
             then --drone 127.0.0.1)"
        )
    }
}
