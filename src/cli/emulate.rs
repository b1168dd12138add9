//! `sudav emulate`: an AR.Drone 2.0 on loopback that flies in the simulated forest.

use crate::cli::out::{outln, warnln};
use std::net::IpAddr;
use std::time::{Duration, Instant};

use anyhow::Context;

use sudav::emulator::state::{bits, Major};
use sudav::emulator::{Emulator, EmulatorConfig, EmulatorStatus, Impairments, Ports, Silence};

/// Emulate an AR.Drone 2.0 on this machine (default 127.0.0.1) until Ctrl-C: navdata, AT
/// commands, H.264 video of the simulated forest, config dump and FTP, on the drone's ports.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Address to bind (the drone's address as clients see it).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: IpAddr,
    /// Forest seed: the same seed gives the same forest as `sudav fly --sim --seed`.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Randomise textures, light and trunk radii of the forest (as `--variation` of the simulator).
    #[arg(long)]
    pub variation: bool,
    /// UDP port for AT commands (0 = any free port, printed at start).
    #[arg(long, default_value_t = 5556)]
    pub at_port: u16,
    /// UDP port for navdata.
    #[arg(long, default_value_t = 5554)]
    pub navdata_port: u16,
    /// TCP port for the PaVE/H.264 video stream.
    #[arg(long, default_value_t = 5555)]
    pub video_port: u16,
    /// TCP port for the control channel (config dump on `AT*CTRL=..,4,0`).
    #[arg(long, default_value_t = 5559)]
    pub control_port: u16,
    /// TCP port of the FTP server that serves `version.txt` (needed by the Parrot SDK and ardrone_autonomy).
    #[arg(long, default_value_t = 5551)]
    pub ftp_port: u16,
    /// Do not serve FTP.
    #[arg(long)]
    pub no_ftp: bool,
    /// Video frame rate, 1-30 (default: the drone's `video:codec_fps`, 30).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=30))]
    pub fps: Option<u32>,
    /// Do not stream video (the video port accepts connections but sends nothing; saves CPU).
    #[arg(long)]
    pub no_video: bool,
    /// Longest interval between IDR frames, seconds (1-2 s on a real drone).
    #[arg(long, default_value_t = 1.0)]
    pub idr_interval: f64,
    /// Navdata period in demo mode, milliseconds (66 = 15 Hz as on the drone).
    #[arg(long, default_value_t = 66)]
    pub demo_period_ms: u64,
    /// Navdata period in full mode, milliseconds (5 = 200 Hz as on the drone).
    #[arg(long, default_value_t = 5)]
    pub full_period_ms: u64,
    /// AT silence after which state bit 30 (communication watchdog) is set, milliseconds.
    #[arg(long, default_value_t = 250)]
    pub watchdog_ms: u64,
    /// Battery charge at start, percent.
    #[arg(long, default_value_t = 100.0)]
    pub battery: f64,
    /// Battery drain while the motors run, percent per second (0.12: about 12 minutes of flight).
    #[arg(long, default_value_t = 0.12)]
    pub battery_drain: f64,
    /// Send 68-byte PaVE headers (4 extra zero bytes), as some 2.0 firmware does.
    #[arg(long)]
    pub pave_68: bool,
    /// Restart the navdata sequence at 1 after each link loss (exercises client recovery).
    #[arg(long)]
    pub restart_navdata_seq: bool,
    /// Start with another application's configuration session active (session, profile and
    /// application ids d2e081a3, be27e2e4, d87f7e0c): CONFIG without those ids is dropped
    /// until a client opens a session of its own, as on a drone another app flew last.
    #[arg(long)]
    pub foreign_session: bool,
    /// A configuration key the drone holds at start, as the app that ran last left it
    /// (repeatable), e.g. `--set control:altitude_max=3000 --set video:video_codec=128`.
    #[arg(long = "set", value_name = "SECTION:KEY=VALUE", value_parser = parse_key_value)]
    pub preset: Vec<(String, String)>,
    /// Stop sending navdata this many seconds after the first take-off (client safety tests).
    #[arg(long, value_name = "SECS")]
    pub stop_navdata_after: Option<f64>,
    /// With --stop-navdata-after: resume navdata after this many seconds of silence (default: never).
    #[arg(long, value_name = "SECS", requires = "stop_navdata_after")]
    pub navdata_silence_for: Option<f64>,
    /// Stop sending video records this many seconds after the first take-off (connections stay open).
    #[arg(long, value_name = "SECS")]
    pub stop_video_after: Option<f64>,
    /// With --stop-video-after: resume video after this many seconds of silence (default: never).
    #[arg(long, value_name = "SECS", requires = "stop_video_after")]
    pub video_silence_for: Option<f64>,
    /// Start in emergency (state bit 31, with the cut-out bit 22), as a drone left after a crash:
    /// it stays so until a client clears it with REF bit 8.
    #[arg(long)]
    pub start_in_emergency: bool,
    /// The PaVE codec byte of every video record (4 = H.264; e.g. 1 rehearses a drone left on a
    /// codec the client cannot decode).
    #[arg(long, value_name = "BYTE", default_value_t = sudav::drone::pave::CODEC_H264)]
    pub pave_codec: u8,
    /// Stall navdata for SECONDS starting T seconds after the first take-off, as a laptop's
    /// Wi-Fi scan does (repeatable; e.g. `1@5`).
    #[arg(long, value_name = "SECONDS@T", value_parser = parse_stall)]
    pub stall_navdata: Vec<Silence>,
    /// Drop this fraction of navdata packets and of AT datagrams, in [0, 1).
    #[arg(long, value_name = "FRACTION", default_value_t = 0.0)]
    pub packet_loss: f64,
    /// Add this latency to every navdata packet, milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 0)]
    pub navdata_latency_ms: u64,
    /// Exit after this many seconds instead of waiting for Ctrl-C.
    #[arg(long, value_name = "SECS")]
    pub exit_after: Option<f64>,
    /// Do not print the status line every second.
    #[arg(long)]
    pub quiet: bool,
}

/// `section:key=value` as a (key, value) pair.
fn parse_key_value(text: &str) -> Result<(String, String), String> {
    let (key, value) = text
        .split_once('=')
        .ok_or_else(|| format!("{text:?} is not SECTION:KEY=VALUE"))?;
    let bad = |t: &str| t.chars().any(|c| matches!(c, '"' | '\r' | '\n' | '\0'));
    if !key.contains(':') || key.starts_with(':') || key.ends_with(':') || bad(key) || bad(value) {
        return Err(format!(
            "{text:?}: the key must be SECTION:KEY and neither may hold a quote, CR, LF or NUL"
        ));
    }
    Ok((key.to_string(), value.to_string()))
}

fn silence(
    after: Option<f64>,
    duration: Option<f64>,
    what: &str,
) -> anyhow::Result<Option<Silence>> {
    match after {
        None => Ok(None),
        Some(a)
            if a.is_finite() && a >= 0.0 && duration.is_none_or(|d| d.is_finite() && d > 0.0) =>
        {
            Ok(Some(Silence {
                after_takeoff_s: a,
                duration_s: duration,
            }))
        }
        Some(a) => {
            anyhow::bail!("invalid --stop-{what}-after / --{what}-silence-for ({a}, {duration:?})")
        }
    }
}

/// `SECONDS@T` of `--stall-navdata`: a stall of SECONDS starting T seconds after the take-off.
fn parse_stall(text: &str) -> Result<Silence, String> {
    let (secs, at) = text
        .split_once('@')
        .ok_or_else(|| format!("{text:?}: expected SECONDS@T, e.g. 1@5"))?;
    let number = |what: &str, v: &str| -> Result<f64, String> {
        match v.trim().parse::<f64>() {
            Ok(x) if x.is_finite() && x >= 0.0 => Ok(x),
            _ => Err(format!(
                "{text:?}: {what} {v:?} is not a number of seconds >= 0"
            )),
        }
    };
    let duration = number("SECONDS", secs)?;
    if duration <= 0.0 {
        return Err(format!("{text:?}: SECONDS must be > 0"));
    }
    Ok(Silence {
        after_takeoff_s: number("T", at)?,
        duration_s: Some(duration),
    })
}

fn state_name(s: &EmulatorStatus) -> String {
    let major = match s.major {
        Major::Default => "EMERGENCY",
        Major::Landed => "LANDED",
        Major::Flying => "FLYING",
        Major::Hovering => "HOVERING",
        Major::TransTakeoff => "TAKEOFF",
        Major::TransLanding => "LANDING",
    };
    if s.major == Major::Hovering && s.minor == 8 {
        format!("{major}/LOST_COM")
    } else {
        major.to_string()
    }
}

/// One status line: time, state, battery, position.
fn status_line(s: &EmulatorStatus) -> String {
    let mut flags = String::new();
    for (bit, name) in [
        (bits::NAVDATA_BOOTSTRAP, " bootstrap"),
        (bits::COM_WATCHDOG, " watchdog"),
        (bits::COM_LOST, " com-lost"),
        (bits::VBAT_LOW, " battery-low"),
        (bits::EMERGENCY, " emergency"),
    ] {
        if s.state_bits & bit != 0 {
            flags.push_str(name);
        }
    }
    if s.collided {
        flags.push_str(" collided");
    }
    let nav = s
        .navdata_to
        .map_or_else(|| "-".to_string(), |a| a.to_string());
    format!(
        "{:7.1} s  {:<17} battery {:5.1} %  x {:7.2} y {:7.2} z {:4.2} m  heading {:6.1} deg  navdata -> {} ({} sent)  video clients {}{}",
        s.t_s,
        state_name(s),
        s.battery_pct,
        s.pose.x_m,
        s.pose.y_m,
        s.pose.z_m,
        s.pose.heading_rad.to_degrees(),
        nav,
        s.navdata_sent,
        s.video_clients,
        flags
    )
}

/// Runs the emulator until Ctrl-C (or `--exit-after`).
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.battery.is_finite() && (0.0..=100.0).contains(&args.battery)) {
        anyhow::bail!("invalid --battery {} (0-100 %)", args.battery);
    }
    if !(args.battery_drain.is_finite() && args.battery_drain >= 0.0) {
        anyhow::bail!(
            "invalid --battery-drain {} (percent per second, >= 0)",
            args.battery_drain
        );
    }
    if !(args.idr_interval.is_finite() && args.idr_interval > 0.0) {
        anyhow::bail!(
            "invalid --idr-interval {} (seconds, > 0)",
            args.idr_interval
        );
    }
    if !(args.packet_loss.is_finite() && (0.0..1.0).contains(&args.packet_loss)) {
        anyhow::bail!("invalid --packet-loss {} (0 <= F < 1)", args.packet_loss);
    }
    if args.demo_period_ms == 0 || args.full_period_ms == 0 {
        anyhow::bail!("invalid navdata period (milliseconds, > 0)");
    }
    let mut config = EmulatorConfig {
        bind: args.bind,
        ports: Ports {
            at: args.at_port,
            navdata: args.navdata_port,
            video: args.video_port,
            control: args.control_port,
            ftp: (!args.no_ftp).then_some(args.ftp_port),
        },
        seed: args.seed,
        fps: args.fps,
        video: !args.no_video,
        idr_interval: Duration::from_secs_f64(args.idr_interval),
        demo_period: Duration::from_millis(args.demo_period_ms),
        full_period: Duration::from_millis(args.full_period_ms),
        pave_header_68: args.pave_68,
        restart_navdata_seq: args.restart_navdata_seq,
        navdata_silence: silence(args.stop_navdata_after, args.navdata_silence_for, "navdata")?,
        video_silence: silence(args.stop_video_after, args.video_silence_for, "video")?,
        pave_codec: args.pave_codec,
        impairments: Impairments {
            navdata_stalls: args.stall_navdata.clone(),
            loss: args.packet_loss,
            navdata_latency: Duration::from_millis(args.navdata_latency_ms),
            seed: args.seed,
        },
        ..EmulatorConfig::default()
    };
    config.sim.variation = args.variation;
    config.drone.timing.watchdog_s = args.watchdog_ms as f64 / 1000.0;
    config.drone.battery.start_pct = args.battery;
    config.drone.battery.drain_pct_per_s = args.battery_drain;
    config.foreign_session = args.foreign_session;
    config.config_preset = args.preset.clone();
    config.drone.start_in_emergency = args.start_in_emergency;
    let handle = Emulator::start(config).context("cannot start the emulator")?;
    let p = handle.ports();
    let ftp = p
        .ftp
        .map_or_else(|| "off".to_string(), |f| format!("tcp {f}"));
    outln!(
        "sudav emulate: AR.Drone 2.0 on {}: AT udp {}, navdata udp {}, video tcp {}, control tcp {}, ftp {} (forest seed {}); Ctrl-C stops",
        p.ip, p.at, p.navdata, p.video, p.control, ftp, args.seed
    );
    if args.foreign_session {
        let ids = sudav::emulator::config::FOREIGN_IDS;
        outln!(
            "another application's configuration session is active (session {}, profile {}, \
             application {}): CONFIG without these ids is dropped",
            ids[0],
            ids[1],
            ids[2]
        );
    }
    for (key, value) in &args.preset {
        outln!("held from before: {key} = {value}");
    }
    sudav::stop::install_signal_handlers().context("cannot install the Ctrl-C handler")?;
    let start = Instant::now();
    let mut next_line = Duration::from_secs(1);
    let mut last_error = None;
    while !sudav::stop::signalled() {
        if args
            .exit_after
            .is_some_and(|t| start.elapsed().as_secs_f64() >= t)
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
        if start.elapsed() >= next_line {
            next_line += Duration::from_secs(1);
            let s = handle.status();
            if s.last_error.is_some() && s.last_error != last_error {
                warnln!("warning: {}", s.last_error.as_deref().unwrap_or_default());
                last_error = s.last_error.clone();
            }
            if !args.quiet {
                outln!("{}", status_line(&s));
            }
        }
    }
    let s = handle.status();
    handle.stop();
    outln!("stopped: {}", status_line(&s));
    Ok(())
}
