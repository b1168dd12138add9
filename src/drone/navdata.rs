//! Navdata (UDP 5554): header, drone state bits, options, the demo and time options and the
//! checksum; a parser that rejects every malformed packet with a typed error, and a builder for
//! the emulator (protocol doc §5, vectors §9.2-9.4).

/// Header magic (bytes `88 77 66 55`).
pub const MAGIC: u32 = 0x5566_7788;
/// Alternative header magic some firmware sends (accepted).
pub const MAGIC_ALT: u32 = 0x5566_7789;
/// Length of the navdata header.
pub const HEADER_LEN: usize = 16;
/// Tag of the demo option.
pub const TAG_DEMO: u16 = 0;
/// Size of the demo option, its 4-byte header included.
pub const DEMO_SIZE: u16 = 148;
/// Tag of the time option.
pub const TAG_TIME: u16 = 1;
/// Size of the time option.
pub const TIME_SIZE: u16 = 8;
/// Tag of the checksum option (always last).
pub const TAG_CHECKSUM: u16 = 0xFFFF;
/// Size of the checksum option.
pub const CHECKSUM_SIZE: u16 = 8;
/// Receive buffer size for navdata datagrams.
pub const MAX_PACKET: usize = 4096;

/// Drone state bits (u32 at offset 4), SDK names.
pub mod state {
    /// Flying (0 = landed).
    pub const FLY: u32 = 1 << 0;
    /// Video enabled.
    pub const VIDEO: u32 = 1 << 1;
    /// Vision enabled.
    pub const VISION: u32 = 1 << 2;
    /// Angular-speed control (0 = Euler angles).
    pub const CONTROL: u32 = 1 << 3;
    /// Altitude control active.
    pub const ALTITUDE: u32 = 1 << 4;
    /// Start button state.
    pub const USER_FEEDBACK_START: u32 = 1 << 5;
    /// Control command ACK (config handshake).
    pub const COMMAND: u32 = 1 << 6;
    /// Camera ready.
    pub const CAMERA: u32 = 1 << 7;
    /// Travelling enabled.
    pub const TRAVELLING: u32 = 1 << 8;
    /// USB key ready.
    pub const USB: u32 = 1 << 9;
    /// Only demo navdata.
    pub const NAVDATA_DEMO: u32 = 1 << 10;
    /// Bootstrap: no options sent.
    pub const NAVDATA_BOOTSTRAP: u32 = 1 << 11;
    /// Motors problem.
    pub const MOTORS: u32 = 1 << 12;
    /// Communication problem.
    pub const COM_LOST: u32 = 1 << 13;
    /// Software fault: land as soon as possible.
    pub const SOFTWARE_FAULT: u32 = 1 << 14;
    /// Battery too low.
    pub const VBAT_LOW: u32 = 1 << 15;
    /// User emergency landing on.
    pub const USER_EL: u32 = 1 << 16;
    /// Timer elapsed.
    pub const TIMER_ELAPSED: u32 = 1 << 17;
    /// Magnetometer needs calibration.
    pub const MAGNETO_NEEDS_CALIB: u32 = 1 << 18;
    /// Angles out of range.
    pub const ANGLES_OUT_OF_RANGE: u32 = 1 << 19;
    /// Too much wind.
    pub const WIND: u32 = 1 << 20;
    /// Ultrasonic sensor deaf.
    pub const ULTRASOUND: u32 = 1 << 21;
    /// Cut-out system detected.
    pub const CUTOUT: u32 = 1 << 22;
    /// PIC version number OK.
    pub const PIC_VERSION: u32 = 1 << 23;
    /// AT codec thread on.
    pub const ATCODEC_THREAD_ON: u32 = 1 << 24;
    /// Navdata thread on.
    pub const NAVDATA_THREAD_ON: u32 = 1 << 25;
    /// Video thread on.
    pub const VIDEO_THREAD_ON: u32 = 1 << 26;
    /// Acquisition thread on.
    pub const ACQ_THREAD_ON: u32 = 1 << 27;
    /// Control loop delayed.
    pub const CTRL_WATCHDOG: u32 = 1 << 28;
    /// ADC/uart delayed.
    pub const ADC_WATCHDOG: u32 = 1 << 29;
    /// Communication watchdog: no AT traffic recently, send COMWDG.
    pub const COM_WATCHDOG: u32 = 1 << 30;
    /// Emergency (motors cut).
    pub const EMERGENCY: u32 = 1 << 31;
    /// Faults after which the client lands (§7 "other faults").
    pub const LAND_FAULTS: u32 =
        MOTORS | SOFTWARE_FAULT | ANGLES_OUT_OF_RANGE | ULTRASOUND | CUTOUT;

    /// The SDK names of the bits set in `bits`, lowest first.
    pub fn names(bits: u32) -> Vec<&'static str> {
        const NAMES: [&str; 32] = [
            "FLY",
            "VIDEO",
            "VISION",
            "CONTROL",
            "ALTITUDE",
            "USER_FEEDBACK_START",
            "COMMAND",
            "CAMERA",
            "TRAVELLING",
            "USB",
            "NAVDATA_DEMO",
            "NAVDATA_BOOTSTRAP",
            "MOTORS",
            "COM_LOST",
            "SOFTWARE_FAULT",
            "VBAT_LOW",
            "USER_EL",
            "TIMER_ELAPSED",
            "MAGNETO_NEEDS_CALIB",
            "ANGLES_OUT_OF_RANGE",
            "WIND",
            "ULTRASOUND",
            "CUTOUT",
            "PIC_VERSION",
            "ATCODEC_THREAD_ON",
            "NAVDATA_THREAD_ON",
            "VIDEO_THREAD_ON",
            "ACQ_THREAD_ON",
            "CTRL_WATCHDOG",
            "ADC_WATCHDOG",
            "COM_WATCHDOG",
            "EMERGENCY",
        ];
        (0..32)
            .filter(|i| bits & (1 << i) != 0)
            .map(|i| NAMES[i])
            .collect()
    }
}

/// Major control states (`ctrl_state >> 16`).
pub mod ctrl {
    /// CTRL_DEFAULT.
    pub const DEFAULT: u16 = 0;
    /// CTRL_INIT.
    pub const INIT: u16 = 1;
    /// CTRL_LANDED.
    pub const LANDED: u16 = 2;
    /// CTRL_FLYING.
    pub const FLYING: u16 = 3;
    /// CTRL_HOVERING.
    pub const HOVERING: u16 = 4;
    /// CTRL_TEST.
    pub const TEST: u16 = 5;
    /// CTRL_TRANS_TAKEOFF.
    pub const TRANS_TAKEOFF: u16 = 6;
    /// CTRL_TRANS_GOTOFIX.
    pub const TRANS_GOTOFIX: u16 = 7;
    /// CTRL_TRANS_LANDING.
    pub const TRANS_LANDING: u16 = 8;
    /// CTRL_TRANS_LOOPING.
    pub const TRANS_LOOPING: u16 = 9;

    /// The SDK name of a major state.
    pub fn name(major: u16) -> &'static str {
        match major {
            DEFAULT => "DEFAULT",
            INIT => "INIT",
            LANDED => "LANDED",
            FLYING => "FLYING",
            HOVERING => "HOVERING",
            TEST => "TEST",
            TRANS_TAKEOFF => "TRANS_TAKEOFF",
            TRANS_GOTOFIX => "TRANS_GOTOFIX",
            TRANS_LANDING => "TRANS_LANDING",
            TRANS_LOOPING => "TRANS_LOOPING",
            _ => "UNKNOWN",
        }
    }
}

/// Why a navdata packet was rejected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum NavdataError {
    /// Shorter than the header plus the checksum option.
    #[error("navdata packet truncated: {len} bytes, need at least {need}")]
    Truncated {
        /// Packet length.
        len: usize,
        /// Minimum length.
        need: usize,
    },
    /// The first u32 is not the navdata magic.
    #[error("navdata packet with wrong magic 0x{0:08X}")]
    BadMagic(u32),
    /// An option whose size is below its 4-byte header.
    #[error("navdata option tag {tag} at byte {offset} has size {size} < 4")]
    OptionTooSmall {
        /// Byte offset of the option.
        offset: usize,
        /// Its tag.
        tag: u16,
        /// Its size field.
        size: u16,
    },
    /// An option whose size runs past the end of the packet.
    #[error(
        "navdata option tag {tag} at byte {offset} has size {size} past the end ({len} bytes)"
    )]
    OptionPastEnd {
        /// Byte offset of the option.
        offset: usize,
        /// Its tag.
        tag: u16,
        /// Its size field.
        size: u16,
        /// Packet length.
        len: usize,
    },
    /// A known option (demo, time, checksum) with the wrong size.
    #[error("navdata option tag {tag} has size {size}, expected {expected}")]
    OptionSize {
        /// Its tag.
        tag: u16,
        /// Its size field.
        size: u16,
        /// The size the protocol defines.
        expected: u16,
    },
    /// The packet ends without a checksum option.
    #[error("navdata packet without a checksum option")]
    NoChecksum,
    /// The checksum option does not match the sum of the preceding bytes.
    #[error("navdata checksum {found} != computed {computed}")]
    BadChecksum {
        /// Value in the packet.
        found: u32,
        /// Sum of the preceding bytes.
        computed: u32,
    },
}

impl From<NavdataError> for crate::Error {
    fn from(err: NavdataError) -> Self {
        crate::Error::Link(err.to_string())
    }
}

/// The navdata header (16 bytes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Header {
    /// Magic ([`MAGIC`] or [`MAGIC_ALT`]).
    pub magic: u32,
    /// Drone state bits ([`state`]).
    pub state: u32,
    /// Sequence number, +1 per packet.
    pub sequence: u32,
    /// Vision flag.
    pub vision: u32,
}

/// The demo option (tag 0, 148 bytes).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Demo {
    /// `major << 16 | minor` ([`ctrl`]).
    pub ctrl_state: u32,
    /// Battery, percent 0-100.
    pub battery_percent: u32,
    /// Pitch, millidegrees (+ nose up).
    pub theta_mdeg: f32,
    /// Roll, millidegrees.
    pub phi_mdeg: f32,
    /// Yaw / heading, millidegrees.
    pub psi_mdeg: f32,
    /// Altitude, millimetres.
    pub altitude_mm: i32,
    /// Velocity x, mm/s.
    pub vx: f32,
    /// Velocity y, mm/s.
    pub vy: f32,
    /// Velocity z, mm/s.
    pub vz: f32,
    /// Streamed frame index.
    pub num_frames: u32,
    /// Deprecated detection camera rotation (row-major 3x3).
    pub detection_camera_rot: [f32; 9],
    /// Deprecated detection camera translation.
    pub detection_camera_trans: [f32; 3],
    /// Deprecated detection tag index.
    pub detection_tag_index: u32,
    /// Tag type searched by detection (3 = none).
    pub detection_camera_type: u32,
    /// Deprecated drone camera rotation (row-major 3x3).
    pub drone_camera_rot: [f32; 9],
    /// Deprecated drone camera translation.
    pub drone_camera_trans: [f32; 3],
}

impl Demo {
    /// The major control state ([`ctrl`]).
    pub fn major(&self) -> u16 {
        (self.ctrl_state >> 16) as u16
    }

    /// The minor control state (meaning depends on the major).
    pub fn minor(&self) -> u16 {
        (self.ctrl_state & 0xFFFF) as u16
    }

    /// A demo option with identity camera rotations and detection type 3 (as the drone sends).
    pub fn new(major: u16, minor: u16) -> Self {
        const ID: [f32; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        Demo {
            ctrl_state: (u32::from(major) << 16) | u32::from(minor),
            detection_camera_type: 3,
            drone_camera_rot: ID,
            ..Demo::default()
        }
    }
}

/// The time option (tag 1): top 11 bits seconds, low 21 bits microseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DroneTime(pub u32);

impl DroneTime {
    /// From seconds and microseconds.
    pub fn new(sec: u32, usec: u32) -> Self {
        DroneTime((sec << 21) | (usec & 0x1F_FFFF))
    }

    /// Whole seconds.
    pub fn seconds(&self) -> u32 {
        self.0 >> 21
    }

    /// Microseconds within the second.
    pub fn micros(&self) -> u32 {
        self.0 & 0x1F_FFFF
    }
}

/// One parsed navdata packet.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Navdata {
    /// The header.
    pub header: Header,
    /// The demo option, when sent.
    pub demo: Option<Demo>,
    /// The time option, when sent.
    pub time: Option<DroneTime>,
    /// Tags of every option before the checksum, in order (unknown ones included).
    pub tags: Vec<u16>,
    /// The checksum value (verified).
    pub checksum: u32,
}

impl Navdata {
    /// Whether `bit` ([`state`]) is set.
    pub fn has(&self, bit: u32) -> bool {
        self.header.state & bit != 0
    }
}

/// Sum of all bytes as unsigned, wrapping u32 (the navdata checksum).
pub fn checksum(bytes: &[u8]) -> u32 {
    bytes
        .iter()
        .fold(0u32, |acc, &b| acc.wrapping_add(u32::from(b)))
}

fn u16_at(b: &[u8], o: usize) -> u16 {
    u16::from_le_bytes([b[o], b[o + 1]])
}

fn u32_at(b: &[u8], o: usize) -> u32 {
    u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]])
}

fn f32_at(b: &[u8], o: usize) -> f32 {
    f32::from_bits(u32_at(b, o))
}

fn parse_demo(p: &[u8]) -> Demo {
    // p is the whole 148-byte option, header included.
    let arr = |o: usize, out: &mut [f32]| {
        for (i, v) in out.iter_mut().enumerate() {
            *v = f32_at(p, o + 4 * i);
        }
    };
    let mut d = Demo {
        ctrl_state: u32_at(p, 4),
        battery_percent: u32_at(p, 8),
        theta_mdeg: f32_at(p, 12),
        phi_mdeg: f32_at(p, 16),
        psi_mdeg: f32_at(p, 20),
        altitude_mm: u32_at(p, 24) as i32,
        vx: f32_at(p, 28),
        vy: f32_at(p, 32),
        vz: f32_at(p, 36),
        num_frames: u32_at(p, 40),
        detection_tag_index: u32_at(p, 92),
        detection_camera_type: u32_at(p, 96),
        ..Demo::default()
    };
    arr(44, &mut d.detection_camera_rot);
    arr(80, &mut d.detection_camera_trans);
    arr(100, &mut d.drone_camera_rot);
    arr(136, &mut d.drone_camera_trans);
    d
}

/// Parses and verifies one navdata packet. Walks options by size, skips unknown tags, stops at
/// the checksum option, and rejects truncation, a wrong magic, bad option sizes, a missing or
/// wrong checksum. Never panics.
pub fn parse(b: &[u8]) -> Result<Navdata, NavdataError> {
    let need = HEADER_LEN + usize::from(CHECKSUM_SIZE);
    if b.len() < need {
        return Err(NavdataError::Truncated { len: b.len(), need });
    }
    let header = Header {
        magic: u32_at(b, 0),
        state: u32_at(b, 4),
        sequence: u32_at(b, 8),
        vision: u32_at(b, 12),
    };
    if header.magic != MAGIC && header.magic != MAGIC_ALT {
        return Err(NavdataError::BadMagic(header.magic));
    }
    let mut nav = Navdata {
        header,
        ..Navdata::default()
    };
    let mut off = HEADER_LEN;
    loop {
        if off + 4 > b.len() {
            return Err(NavdataError::NoChecksum);
        }
        let tag = u16_at(b, off);
        let size = u16_at(b, off + 2);
        if size < 4 {
            return Err(NavdataError::OptionTooSmall {
                offset: off,
                tag,
                size,
            });
        }
        let end = off + usize::from(size);
        if end > b.len() {
            return Err(NavdataError::OptionPastEnd {
                offset: off,
                tag,
                size,
                len: b.len(),
            });
        }
        let expect = |expected: u16| {
            if size == expected {
                Ok(())
            } else {
                Err(NavdataError::OptionSize {
                    tag,
                    size,
                    expected,
                })
            }
        };
        match tag {
            TAG_CHECKSUM => {
                expect(CHECKSUM_SIZE)?;
                let found = u32_at(b, off + 4);
                let computed = checksum(&b[..off]);
                if found != computed {
                    return Err(NavdataError::BadChecksum { found, computed });
                }
                nav.checksum = found;
                return Ok(nav);
            }
            TAG_DEMO => {
                expect(DEMO_SIZE)?;
                nav.demo = Some(parse_demo(&b[off..end]));
            }
            TAG_TIME => {
                expect(TIME_SIZE)?;
                nav.time = Some(DroneTime(u32_at(b, off + 4)));
            }
            _ => {}
        }
        nav.tags.push(tag);
        off = end;
    }
}

/// Builds navdata packets byte by byte (for the emulator and tests); the checksum is appended
/// by [`NavdataBuilder::build`].
#[derive(Clone, Debug)]
pub struct NavdataBuilder {
    bytes: Vec<u8>,
}

impl NavdataBuilder {
    /// A packet with the standard magic, `state`, `sequence` and vision flag 0.
    pub fn new(state: u32, sequence: u32) -> Self {
        Self::with_header(Header {
            magic: MAGIC,
            state,
            sequence,
            vision: 0,
        })
    }

    /// A packet with an explicit header.
    pub fn with_header(h: Header) -> Self {
        let mut bytes = Vec::with_capacity(256);
        for v in [h.magic, h.state, h.sequence, h.vision] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        NavdataBuilder { bytes }
    }

    /// Appends an option with `tag` and `payload` (its size field = payload + 4).
    pub fn option(mut self, tag: u16, payload: &[u8]) -> Self {
        let size = (payload.len() + 4).min(usize::from(u16::MAX)) as u16;
        self.bytes.extend_from_slice(&tag.to_le_bytes());
        self.bytes.extend_from_slice(&size.to_le_bytes());
        self.bytes
            .extend_from_slice(&payload[..usize::from(size) - 4]);
        self
    }

    /// Appends the demo option (148 bytes).
    pub fn demo(self, d: &Demo) -> Self {
        let mut p = Vec::with_capacity(144);
        let mut u = |v: u32| p.extend_from_slice(&v.to_le_bytes());
        u(d.ctrl_state);
        u(d.battery_percent);
        u(d.theta_mdeg.to_bits());
        u(d.phi_mdeg.to_bits());
        u(d.psi_mdeg.to_bits());
        u(d.altitude_mm as u32);
        u(d.vx.to_bits());
        u(d.vy.to_bits());
        u(d.vz.to_bits());
        u(d.num_frames);
        d.detection_camera_rot.iter().for_each(|x| u(x.to_bits()));
        d.detection_camera_trans.iter().for_each(|x| u(x.to_bits()));
        u(d.detection_tag_index);
        u(d.detection_camera_type);
        d.drone_camera_rot.iter().for_each(|x| u(x.to_bits()));
        d.drone_camera_trans.iter().for_each(|x| u(x.to_bits()));
        self.option(TAG_DEMO, &p)
    }

    /// Appends the time option (8 bytes).
    pub fn time(self, t: DroneTime) -> Self {
        self.option(TAG_TIME, &t.0.to_le_bytes())
    }

    /// The finished packet: everything so far plus the checksum option.
    pub fn build(mut self) -> Vec<u8> {
        let sum = checksum(&self.bytes);
        self.bytes.extend_from_slice(&TAG_CHECKSUM.to_le_bytes());
        self.bytes.extend_from_slice(&CHECKSUM_SIZE.to_le_bytes());
        self.bytes.extend_from_slice(&sum.to_le_bytes());
        self.bytes
    }

    /// The bootstrap packet: header and checksum only.
    pub fn bootstrap(state: u32, sequence: u32) -> Vec<u8> {
        Self::new(state, sequence).build()
    }
}
