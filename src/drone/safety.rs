//! The client's safety rules as one pure function (protocol doc §7, issue 6): what REF and PCMD
//! to send this period given the pilot's wishes, the link ages and the latest drone state.

use super::at::{AtCommand, REF_BASE, REF_EMERGENCY_BIT, REF_TAKEOFF_BIT};
use super::navdata::{ctrl, state};
use std::time::Duration;

/// Timing and battery limits of the rules.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Navdata silent this long: hover (and re-send the wake-up).
    pub navdata_hover_after: Duration,
    /// Navdata silent this long: land.
    pub navdata_land_after: Duration,
    /// Video silent this long: hover until it returns.
    pub video_hover_after: Duration,
    /// Battery percentage below which the drone refuses take-off and lands.
    pub min_battery_percent: u32,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            navdata_hover_after: Duration::from_millis(500),
            navdata_land_after: Duration::from_secs(2),
            video_hover_after: Duration::from_millis(500),
            min_battery_percent: 20,
        }
    }
}

/// A progressive movement wish, each value in [-1, 1].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// Roll (negative = left).
    pub roll: f32,
    /// Pitch (negative = forward).
    pub pitch: f32,
    /// Vertical speed (negative = down).
    pub gaz: f32,
    /// Yaw rate (positive = right).
    pub yaw: f32,
}

/// Why the client decided to land on its own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LandReason {
    /// q, Esc, Ctrl-C, SIGTERM, an error or a panic.
    Interrupted,
    /// No valid navdata for [`Limits::navdata_land_after`].
    NavdataLost,
    /// State bit 15 or the battery percentage below the limit.
    LowBattery,
    /// A fault bit (motors, software, angles, ultrasound, cut-out); the bits.
    Fault(u32),
}

/// Why this period's PCMD is a hover.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HoverReason {
    /// No motion wished (or on the ground / landing).
    NoMotion,
    /// Navdata silent for [`Limits::navdata_hover_after`].
    NavdataSilent,
    /// Video silent for [`Limits::video_hover_after`].
    VideoSilent,
    /// The drone is not yet (or no longer) flying or hovering.
    NotFlying,
}

/// Everything the rules look at.
#[derive(Clone, Copy, Debug, Default)]
pub struct Inputs {
    /// The pilot wants the drone in the air.
    pub want_air: bool,
    /// The pilot's movement wish (None = hover).
    pub motion: Option<Motion>,
    /// Motion needs video (the policy steers from frames).
    pub needs_video: bool,
    /// Time since the last valid navdata (None = never received).
    pub navdata_age: Option<Duration>,
    /// Time since the last decoded frame (None = never).
    pub video_age: Option<Duration>,
    /// Latest drone state bits (0 when none).
    pub state: u32,
    /// Latest major control state.
    pub major: Option<u16>,
    /// Latest battery percentage.
    pub battery: Option<u32>,
    /// A stop was requested (keys, signal, error, panic).
    pub interrupted: bool,
    /// An emergency cut-off is being requested (REF bit 8).
    pub emergency: bool,
}

/// What to send this period.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The REF input.
    pub ref_input: u32,
    /// The PCMD.
    pub pcmd: AtCommand,
    /// A landing the rules start now (the caller latches it: `want_air` becomes false).
    pub land: Option<LandReason>,
    /// Why the PCMD is a hover, if it is.
    pub hover: Option<HoverReason>,
}

fn older(age: Option<Duration>, limit: Duration) -> bool {
    age.is_none_or(|a| a > limit)
}

/// Whether `major` is a state in which progressive commands are applied.
pub fn is_airborne_steady(major: Option<u16>) -> bool {
    matches!(
        major,
        Some(ctrl::FLYING | ctrl::HOVERING | ctrl::TRANS_GOTOFIX)
    )
}

/// Applies the safety rules.
pub fn decide(i: &Inputs, limits: &Limits) -> Decision {
    let mut land = None;
    if i.want_air {
        if i.interrupted {
            land = Some(LandReason::Interrupted);
        } else if older(i.navdata_age, limits.navdata_land_after) {
            land = Some(LandReason::NavdataLost);
        } else if i.state & state::VBAT_LOW != 0
            || i.battery.is_some_and(|b| b < limits.min_battery_percent)
        {
            land = Some(LandReason::LowBattery);
        } else if i.state & state::LAND_FAULTS != 0 {
            land = Some(LandReason::Fault(i.state & state::LAND_FAULTS));
        }
    }
    let air = i.want_air && land.is_none() && !i.emergency;
    let mut ref_input = if air {
        REF_BASE | REF_TAKEOFF_BIT
    } else {
        REF_BASE
    };
    if i.emergency {
        ref_input |= REF_EMERGENCY_BIT;
    }
    let hover = if !air || i.motion.is_none() {
        Some(HoverReason::NoMotion)
    } else if older(i.navdata_age, limits.navdata_hover_after) {
        Some(HoverReason::NavdataSilent)
    } else if i.needs_video && older(i.video_age, limits.video_hover_after) {
        Some(HoverReason::VideoSilent)
    } else if !is_airborne_steady(i.major) {
        Some(HoverReason::NotFlying)
    } else {
        None
    };
    let pcmd = match (hover, i.motion) {
        (None, Some(m)) => AtCommand::pcmd(m.roll, m.pitch, m.gaz, m.yaw),
        _ => AtCommand::hover(),
    };
    Decision {
        ref_input,
        pcmd,
        land,
        hover,
    }
}

/// The largest gap between decoded frames the pre-flight gate accepts (the video thread
/// reconnects after 1 s without data, so a longer gap is a dead stream).
pub const GATE_VIDEO_GAP: Duration = Duration::from_secs(1);

/// State bits that refuse a take-off: the landing faults and emergency (bit 31).
pub const GATE_FAULTS: u32 = state::LAND_FAULTS | state::EMERGENCY;

/// What the pre-flight gate looks at, over a measurement window (`sudav check`) or the last
/// moments before take-off (`fly --drone`, `record --drone`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GateInputs {
    /// Navdata with the demo option has arrived.
    pub demo_navdata: bool,
    /// The longest time without valid navdata in the window, up to its end (None = none yet).
    pub navdata_gap: Option<Duration>,
    /// Front-camera H.264 pictures decoded (PaVE codec byte 4).
    pub h264_frames: u64,
    /// PaVE records whose codec byte is not H.264 (not decoded).
    pub other_codec_records: u64,
    /// The last such codec byte.
    pub other_codec: Option<u8>,
    /// The longest time without a decoded frame in the window after the first, up to its end.
    pub video_gap: Option<Duration>,
    /// Latest battery percentage.
    pub battery: Option<u32>,
    /// Latest drone state bits.
    pub state: u32,
}

/// One rule of the pre-flight gate that failed, with what was seen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GateFailure {
    /// No demo navdata, or a gap in it above [`Limits::navdata_hover_after`].
    Navdata {
        /// Demo navdata arrived at all.
        demo: bool,
        /// The longest gap.
        gap: Option<Duration>,
    },
    /// No H.264 frame decoded, or a gap between frames above [`GATE_VIDEO_GAP`].
    Video {
        /// H.264 pictures decoded.
        h264_frames: u64,
        /// Records with another codec byte, and the last such byte.
        other_codec: Option<(u64, u8)>,
        /// The longest gap between frames.
        gap: Option<Duration>,
    },
    /// Battery below [`Limits::min_battery_percent`] (or state bit 15, or unknown).
    Battery {
        /// The percentage reported.
        percent: Option<u32>,
        /// State bit 15 (VBAT_LOW).
        vbat_low: bool,
    },
    /// A bit of [`GATE_FAULTS`] is set; the bits.
    Faults(u32),
}

impl GateFailure {
    /// The rule's short name: `navdata`, `video`, `battery` or `faults`.
    pub fn rule(&self) -> &'static str {
        match self {
            GateFailure::Navdata { .. } => "navdata",
            GateFailure::Video { .. } => "video",
            GateFailure::Battery { .. } => "battery",
            GateFailure::Faults(_) => "faults",
        }
    }

    /// What failed, in one line (`limits` as given to [`gate`]).
    pub fn describe(&self, limits: &Limits) -> String {
        let secs = |d: Option<Duration>| {
            d.map_or("-".to_string(), |d| format!("{:.2} s", d.as_secs_f64()))
        };
        match *self {
            GateFailure::Navdata { demo: false, .. } => {
                "navdata: no demo navdata (the demo-mode handshake did not complete)".into()
            }
            GateFailure::Navdata { gap, .. } => format!(
                "navdata: not flowing (longest gap {}, limit {:.2} s)",
                secs(gap),
                limits.navdata_hover_after.as_secs_f64()
            ),
            GateFailure::Video {
                h264_frames: 0,
                other_codec,
                ..
            } => match other_codec {
                Some((n, codec)) => format!(
                    "video: no H.264 frame decoded ({n} PaVE records with codec byte {codec}, \
                     not {}: set video:video_codec to H.264 360p)",
                    super::pave::CODEC_H264
                ),
                None => "video: no H.264 frame decoded".into(),
            },
            GateFailure::Video { gap, .. } => format!(
                "video: not flowing (longest gap between frames {}, limit {:.2} s)",
                secs(gap),
                GATE_VIDEO_GAP.as_secs_f64()
            ),
            GateFailure::Battery { percent, vbat_low } => format!(
                "battery: {} below the {} % limit{}",
                percent.map_or("unknown".to_string(), |p| format!("{p} %")),
                limits.min_battery_percent,
                if vbat_low {
                    " (state bit 15 VBAT_LOW)"
                } else {
                    ""
                }
            ),
            GateFailure::Faults(bits) => {
                format!("faults: state bits set: {}", state::names(bits).join(" "))
            }
        }
    }
}

/// The pre-flight gate: every rule that refuses a take-off (empty = take off). Demo navdata
/// flowing, an H.264 frame decoded and video flowing, the battery at or above the limit, and no
/// bit of [`GATE_FAULTS`].
pub fn gate(i: &GateInputs, limits: &Limits) -> Vec<GateFailure> {
    let mut failed = Vec::new();
    if !i.demo_navdata || older(i.navdata_gap, limits.navdata_hover_after) {
        failed.push(GateFailure::Navdata {
            demo: i.demo_navdata,
            gap: i.navdata_gap,
        });
    }
    if i.h264_frames == 0 || older(i.video_gap, GATE_VIDEO_GAP) {
        failed.push(GateFailure::Video {
            h264_frames: i.h264_frames,
            other_codec: i
                .other_codec
                .filter(|_| i.other_codec_records > 0)
                .map(|c| (i.other_codec_records, c)),
            gap: i.video_gap,
        });
    }
    let vbat_low = i.state & state::VBAT_LOW != 0;
    if vbat_low || i.battery.is_none_or(|b| b < limits.min_battery_percent) {
        failed.push(GateFailure::Battery {
            percent: i.battery,
            vbat_low,
        });
    }
    if i.state & GATE_FAULTS != 0 {
        failed.push(GateFailure::Faults(i.state & GATE_FAULTS));
    }
    failed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drone::at::{REF_EMERGENCY, REF_TAKEOFF};

    fn flying() -> Inputs {
        Inputs {
            want_air: true,
            motion: Some(Motion {
                pitch: -0.1,
                yaw: 0.5,
                ..Motion::default()
            }),
            needs_video: true,
            navdata_age: Some(Duration::from_millis(60)),
            video_age: Some(Duration::from_millis(40)),
            state: state::FLY,
            major: Some(ctrl::FLYING),
            battery: Some(80),
            ..Inputs::default()
        }
    }

    fn ms(n: u64) -> Option<Duration> {
        Some(Duration::from_millis(n))
    }

    #[test]
    fn nominal_flight_sends_takeoff_and_motion() {
        let d = decide(&flying(), &Limits::default());
        assert_eq!(d.ref_input, REF_TAKEOFF);
        assert_eq!(d.pcmd, AtCommand::pcmd(0.0, -0.1, 0.0, 0.5));
        assert_eq!((d.land, d.hover), (None, None));
    }

    #[test]
    fn navdata_silence_hovers_then_lands() {
        let l = Limits::default();
        let d = decide(
            &Inputs {
                navdata_age: ms(600),
                ..flying()
            },
            &l,
        );
        assert_eq!(
            (d.ref_input, d.hover, d.land),
            (REF_TAKEOFF, Some(HoverReason::NavdataSilent), None)
        );
        assert_eq!(d.pcmd, AtCommand::hover());
        let d = decide(
            &Inputs {
                navdata_age: ms(2100),
                ..flying()
            },
            &l,
        );
        assert_eq!(
            (d.ref_input, d.land),
            (REF_BASE, Some(LandReason::NavdataLost))
        );
        assert_eq!(d.pcmd, AtCommand::hover());
        let d = decide(
            &Inputs {
                navdata_age: None,
                ..flying()
            },
            &l,
        );
        assert_eq!(d.land, Some(LandReason::NavdataLost));
    }

    #[test]
    fn video_silence_hovers_but_keeps_flying() {
        let d = decide(
            &Inputs {
                video_age: ms(700),
                ..flying()
            },
            &Limits::default(),
        );
        assert_eq!(
            (d.ref_input, d.hover, d.land),
            (REF_TAKEOFF, Some(HoverReason::VideoSilent), None)
        );
        let d = decide(
            &Inputs {
                video_age: None,
                ..flying()
            },
            &Limits::default(),
        );
        assert_eq!(d.hover, Some(HoverReason::VideoSilent));
        let d = decide(
            &Inputs {
                video_age: None,
                needs_video: false,
                ..flying()
            },
            &Limits::default(),
        );
        assert_eq!(d.hover, None);
    }

    #[test]
    fn battery_faults_and_interrupts_land() {
        let l = Limits::default();
        for (inputs, reason) in [
            (
                Inputs {
                    state: state::FLY | state::VBAT_LOW,
                    ..flying()
                },
                LandReason::LowBattery,
            ),
            (
                Inputs {
                    battery: Some(12),
                    ..flying()
                },
                LandReason::LowBattery,
            ),
            (
                Inputs {
                    state: state::FLY | state::MOTORS,
                    ..flying()
                },
                LandReason::Fault(state::MOTORS),
            ),
            (
                Inputs {
                    interrupted: true,
                    ..flying()
                },
                LandReason::Interrupted,
            ),
        ] {
            let d = decide(&inputs, &l);
            assert_eq!((d.ref_input, d.land), (REF_BASE, Some(reason)));
            assert_eq!(d.pcmd, AtCommand::hover());
        }
    }

    #[test]
    fn emergency_sets_bit_8_and_cuts() {
        let d = decide(
            &Inputs {
                emergency: true,
                ..flying()
            },
            &Limits::default(),
        );
        assert_eq!(d.ref_input, REF_EMERGENCY);
        assert_eq!(d.pcmd, AtCommand::hover());
    }

    #[test]
    fn no_motion_during_takeoff_transition() {
        let d = decide(
            &Inputs {
                major: Some(ctrl::TRANS_TAKEOFF),
                ..flying()
            },
            &Limits::default(),
        );
        assert_eq!(
            (d.ref_input, d.hover),
            (REF_TAKEOFF, Some(HoverReason::NotFlying))
        );
    }

    #[test]
    fn on_the_ground_nothing_lands_or_moves() {
        let d = decide(
            &Inputs {
                want_air: false,
                navdata_age: None,
                ..flying()
            },
            &Limits::default(),
        );
        assert_eq!(
            (d.ref_input, d.land, d.pcmd),
            (REF_BASE, None, AtCommand::hover())
        );
    }

    fn ready() -> GateInputs {
        GateInputs {
            demo_navdata: true,
            navdata_gap: ms(70),
            h264_frames: 30,
            video_gap: ms(40),
            battery: Some(80),
            state: state::NAVDATA_DEMO,
            ..GateInputs::default()
        }
    }

    #[test]
    fn gate_passes_a_ready_drone_and_names_each_failed_rule() {
        let l = Limits::default();
        assert_eq!(gate(&ready(), &l), vec![]);
        // A link that died mid-window: a gap above 0.5 s of navdata, above 1 s of video.
        let rules = |i: GateInputs| gate(&i, &l).iter().map(|f| f.rule()).collect::<Vec<_>>();
        assert_eq!(
            rules(GateInputs {
                navdata_gap: ms(600),
                ..ready()
            }),
            ["navdata"]
        );
        assert_eq!(
            rules(GateInputs {
                demo_navdata: false,
                ..ready()
            }),
            ["navdata"]
        );
        assert_eq!(
            rules(GateInputs {
                video_gap: ms(1100),
                ..ready()
            }),
            ["video"]
        );
        assert_eq!(
            rules(GateInputs {
                battery: Some(19),
                ..ready()
            }),
            ["battery"]
        );
        assert_eq!(
            rules(GateInputs {
                battery: Some(20),
                ..ready()
            }),
            Vec::<&str>::new()
        );
        assert_eq!(
            rules(GateInputs {
                state: state::VBAT_LOW,
                ..ready()
            }),
            ["battery"]
        );
        // Emergency is bit 31 and the cut-out bit 22 in the SDK's ardrone_api.h.
        let faults = gate(
            &GateInputs {
                state: 1 << 31 | 1 << 22,
                ..ready()
            },
            &l,
        );
        assert_eq!(faults, vec![GateFailure::Faults(1 << 31 | 1 << 22)]);
        assert!(faults[0].describe(&l).contains("CUTOUT EMERGENCY"));
        // MJPEG-like records (codec byte 1 is not H.264's 4): no frame, and the byte is named.
        let wrong = gate(
            &GateInputs {
                h264_frames: 0,
                other_codec_records: 12,
                other_codec: Some(1),
                video_gap: None,
                ..ready()
            },
            &l,
        );
        assert_eq!(wrong.len(), 1);
        assert!(
            wrong[0].describe(&l).contains("codec byte 1"),
            "{}",
            wrong[0].describe(&l)
        );
        assert_eq!(
            rules(GateInputs {
                demo_navdata: false,
                navdata_gap: None,
                h264_frames: 0,
                video_gap: None,
                battery: None,
                state: 0,
                ..GateInputs::default()
            }),
            ["navdata", "video", "battery"]
        );
    }
}
