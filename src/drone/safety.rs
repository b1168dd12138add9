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
}
