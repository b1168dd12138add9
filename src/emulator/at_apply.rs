//! Applying AT commands to the emulated drone as the firmware would: the sequence rule, REF
//! (edge-triggered emergency on bit 8, level take-off on bit 9), PCMD / PCMD_MAG, CONFIG and
//! CONFIG_IDS, CTRL modes 0/4/5/6, FTRIM, CALIB and COMWDG.

use super::state::{DroneState, Pcmd, Phase};

/// One AT command as the emulator acts on it (decoded by the drone's AT parser).
#[derive(Clone, Debug, PartialEq)]
pub enum Cmd {
    /// `REF=seq,input`.
    Ref(u32),
    /// `PCMD` or `PCMD_MAG` (whose psi values the emulator ignores).
    Pcmd(Pcmd),
    /// `FTRIM=seq`.
    Ftrim,
    /// `CALIB=seq,device`.
    Calib(i32),
    /// `CONFIG=seq,"key","value"`.
    Config {
        /// The key, `section:name`.
        key: String,
        /// The value as text.
        value: String,
    },
    /// `CONFIG_IDS=seq,"session","profile","application"`.
    ConfigIds([String; 3]),
    /// `CTRL=seq,mode[,0]`.
    Ctrl(i32),
    /// `COMWDG=seq`.
    Comwdg,
    /// A known command with no effect here (LED, ANIM, PMODE, MISC, ...).
    Ignored,
}

/// A command with its sequence number.
#[derive(Clone, Debug, PartialEq)]
pub struct SequencedCommand {
    /// The sequence number.
    pub seq: u32,
    /// The command.
    pub cmd: Cmd,
}

/// Something the socket layer must do after a command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Effect {
    /// Nothing.
    None,
    /// Write the config dump and a 0x00 on every control connection, then [`DroneState::acknowledge`].
    ConfigDump,
    /// Write the custom-configuration list and a 0x00, then [`DroneState::acknowledge`].
    CustomList,
}

/// REF bit 8: emergency toggle.
pub const REF_EMERGENCY: u32 = 1 << 8;
/// REF bit 9: take off / stay in the air.
pub const REF_TAKEOFF: u32 = 1 << 9;

impl DroneState {
    /// Sets state bit 6 (after a config dump or custom list has been written).
    pub fn acknowledge(&mut self) {
        self.ack = true;
    }

    /// Applies one command received at `now`; returns whether it was accepted by the sequence
    /// rule (seq 1, or greater than the last; the last resets after the link timeout).
    pub fn apply(&mut self, at: &SequencedCommand, now: f64) -> (bool, Effect) {
        if self.com_lost(now) {
            self.last_seq = 0;
        }
        if at.seq != 1 && at.seq <= self.last_seq {
            return (false, Effect::None);
        }
        self.last_seq = at.seq;
        self.last_command_s = Some(now);
        let effect = match &at.cmd {
            Cmd::Ref(input) => {
                self.apply_ref(*input, now);
                Effect::None
            }
            Cmd::Pcmd(p) => {
                self.pcmd = Some((now, *p));
                Effect::None
            }
            Cmd::Ftrim => {
                if self.phase == Phase::Landed {
                    self.flat_trims += 1;
                }
                Effect::None
            }
            Cmd::Calib(device) => {
                if *device == 0 && self.phase == Phase::Airborne {
                    self.calib_until = Some(now + self.settings.timing.calib_s);
                }
                Effect::None
            }
            Cmd::Config { key, value } => {
                self.apply_config(key, value);
                Effect::None
            }
            Cmd::ConfigIds(ids) => {
                self.pending_ids = Some(ids.clone());
                self.config.last_ids = Some(ids.clone());
                Effect::None
            }
            Cmd::Ctrl(4) => Effect::ConfigDump,
            Cmd::Ctrl(5) => {
                self.ack = false;
                Effect::None
            }
            Cmd::Ctrl(6) => Effect::CustomList,
            Cmd::Ctrl(_) | Cmd::Comwdg | Cmd::Ignored => Effect::None,
        };
        (true, effect)
    }

    fn apply_ref(&mut self, input: u32, now: f64) {
        let emergency = input & REF_EMERGENCY != 0;
        let rising = emergency && !self.ref_emergency_bit;
        self.ref_emergency_bit = emergency;
        if rising {
            if self.phase == Phase::Emergency {
                self.leave_emergency();
            } else {
                self.enter_emergency();
            }
            return;
        }
        if input & REF_TAKEOFF != 0 {
            self.try_takeoff(now);
        } else {
            self.takeoff_blocked = false;
            if matches!(self.phase, Phase::TakingOff { .. } | Phase::Airborne) {
                self.land_commands += 1;
            }
            self.start_landing(now);
        }
    }

    fn apply_config(&mut self, key: &str, value: &str) {
        let ids = self.pending_ids.take();
        if self.config.drops(key, value, ids.as_ref()) {
            // Dropped as the drone drops it: no ACK either.
            self.config_dropped += 1;
            return;
        }
        self.config.apply(key, value);
        if key == "general:navdata_demo" {
            self.bootstrap = false;
        }
        if key.starts_with("video:") {
            self.video_generation += 1;
        }
        self.ack = true;
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::super::state::{bits, EmulatedDroneSettings, Major, MINOR_HOVERING_LOST_COM};
    use super::super::world::{Obstacles, OpenGround};
    use super::*;

    const BASE: u32 = 290717696;

    fn drone() -> DroneState {
        DroneState::new(EmulatedDroneSettings::default(), Arc::new(OpenGround))
    }

    fn send(d: &mut DroneState, seq: u32, cmd: Cmd, now: f64) -> bool {
        d.apply(&SequencedCommand { seq, cmd }, now).0
    }

    /// Runs the clock from `from` to `to` in 10 ms ticks, re-sending `cmd` every 30 ms as a client does.
    fn fly(d: &mut DroneState, seq: &mut u32, cmds: &[Cmd], from: f64, to: f64) {
        let mut t = from;
        let mut next_send = from;
        while t < to {
            if t >= next_send {
                for c in cmds {
                    *seq += 1;
                    send(d, *seq, c.clone(), t);
                }
                next_send += 0.03;
            }
            d.tick(t);
            t += 0.01;
        }
    }

    #[test]
    fn boots_like_the_real_capture() {
        let d = drone();
        assert_eq!(d.state_bits(0.0), 0x4F800C10);
    }

    #[test]
    fn sequence_rule() {
        let mut d = drone();
        assert!(!send(&mut d, 0, Cmd::Comwdg, 0.0), "NAD's seq 0 is dropped");
        assert!(send(&mut d, 900, Cmd::Comwdg, 0.0));
        assert!(!send(&mut d, 900, Cmd::Comwdg, 0.0));
        assert!(!send(&mut d, 899, Cmd::Comwdg, 0.0));
        assert!(send(&mut d, 1, Cmd::Comwdg, 0.0), "seq 1 always resets");
        assert!(send(&mut d, 2, Cmd::Comwdg, 0.0));
        assert!(send(&mut d, 50, Cmd::Comwdg, 0.1));
        // After 2 s of silence the counter restarts: 3 is accepted again.
        d.tick(2.5);
        assert!(send(&mut d, 3, Cmd::Comwdg, 2.5));
    }

    #[test]
    fn config_demo_sets_ack_and_ctrl5_clears_it() {
        let mut d = drone();
        send(
            &mut d,
            1,
            Cmd::Config {
                key: "general:navdata_demo".into(),
                value: "TRUE".into(),
            },
            0.0,
        );
        let s = d.state_bits(0.01);
        assert_eq!(
            s & (bits::NAVDATA_BOOTSTRAP | bits::COMMAND | bits::NAVDATA_DEMO),
            bits::COMMAND | bits::NAVDATA_DEMO
        );
        send(&mut d, 2, Cmd::Ctrl(5), 0.02);
        assert_eq!(d.state_bits(0.03) & bits::COMMAND, 0);
        // A CONFIG while the ACK is set is still applied.
        send(
            &mut d,
            3,
            Cmd::Config {
                key: "general:navdata_demo".into(),
                value: "FALSE".into(),
            },
            0.04,
        );
        send(
            &mut d,
            4,
            Cmd::Config {
                key: "control:euler_angle_max".into(),
                value: "0.35".into(),
            },
            0.05,
        );
        assert_eq!(d.state_bits(0.05) & bits::NAVDATA_DEMO, 0);
        assert!((d.config.limits().euler_angle_max_rad - 0.35).abs() < 1e-9);
    }

    #[test]
    fn watchdog_bit_after_silence() {
        let mut d = drone();
        send(&mut d, 1, Cmd::Comwdg, 1.0);
        assert_eq!(d.state_bits(1.1) & bits::COM_WATCHDOG, 0);
        assert_ne!(d.state_bits(1.3) & bits::COM_WATCHDOG, 0);
        assert_eq!(d.state_bits(1.3) & bits::COM_LOST, 0);
        assert_ne!(d.state_bits(3.1) & bits::COM_LOST, 0);
        send(&mut d, 2, Cmd::Comwdg, 3.2);
        assert_eq!(d.state_bits(3.2) & (bits::COM_WATCHDOG | bits::COM_LOST), 0);
    }

    #[test]
    fn takeoff_hover_fly_forward_land() {
        let mut d = drone();
        let mut seq = 0;
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 512)], 0.0, 0.5);
        assert_eq!(d.control_state(0.5).0, Major::TransTakeoff);
        assert_ne!(d.state_bits(0.5) & bits::FLY, 0);
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 512)], 0.5, 1.5);
        assert_eq!(d.control_state(1.5).0, Major::Hovering);
        assert!((d.body.pose.z_m - 1.0).abs() < 1e-6);
        let x0 = d.body.pose.x_m;
        let fwd = Pcmd {
            flag: 1,
            pitch: -0.5,
            ..Pcmd::default()
        };
        fly(
            &mut d,
            &mut seq,
            &[Cmd::Ref(BASE + 512), Cmd::Pcmd(fwd)],
            1.5,
            3.5,
        );
        assert_eq!(d.control_state(3.5).0, Major::Flying);
        let v = d.demo_values(3.5);
        assert!(v.theta_mdeg < -5000.0, "nose down {v:?}");
        assert!(v.vx_mm_s > 1500.0, "{v:?}");
        assert!(d.body.pose.x_m > x0 + 2.0, "{} -> {}", x0, d.body.pose.x_m);
        assert!((d.body.pose.y_m - 50.0).abs() < 1e-9);
        // Flag 0 = hover.
        fly(
            &mut d,
            &mut seq,
            &[Cmd::Ref(BASE + 512), Cmd::Pcmd(Pcmd::default())],
            3.5,
            4.0,
        );
        assert_eq!(d.control_state(4.0).0, Major::Hovering);
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE)], 4.0, 4.5);
        assert_eq!(d.control_state(4.5).0, Major::TransLanding);
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE)], 4.5, 6.0);
        assert_eq!(d.control_state(6.0).0, Major::Landed);
        assert_eq!(d.state_bits(6.0) & bits::FLY, 0);
        assert!(d.battery_pct < 100.0);
    }

    #[test]
    fn never_climbs_above_altitude_max() {
        let mut d = drone();
        let mut seq = 0;
        send(
            &mut d,
            1,
            Cmd::Config {
                key: "control:altitude_max".into(),
                value: "1500".into(),
            },
            0.0,
        );
        seq += 1;
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 512)], 0.0, 1.2);
        let up = Pcmd {
            flag: 1,
            gaz: 1.0,
            ..Pcmd::default()
        };
        fly(
            &mut d,
            &mut seq,
            &[Cmd::Ref(BASE + 512), Cmd::Pcmd(up)],
            1.2,
            4.0,
        );
        assert!((d.body.pose.z_m - 1.5).abs() < 1e-9, "{}", d.body.pose.z_m);
        assert_eq!(d.demo_values(4.0).altitude_mm, 1500);
    }

    #[test]
    fn yaw_turns_clockwise() {
        let mut d = drone();
        let mut seq = 0;
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 512)], 0.0, 1.2);
        let turn = Pcmd {
            flag: 1,
            yaw: 0.5,
            ..Pcmd::default()
        };
        fly(
            &mut d,
            &mut seq,
            &[Cmd::Ref(BASE + 512), Cmd::Pcmd(turn)],
            1.2,
            2.2,
        );
        // 0.5 * 1.745329 rad/s for 1 s.
        assert!(
            (d.body.pose.heading_rad - 0.8727).abs() < 0.03,
            "{}",
            d.body.pose.heading_rad
        );
        assert!(d.demo_values(2.2).psi_mdeg > 40000.0);
    }

    #[test]
    fn emergency_is_edge_triggered() {
        let mut d = drone();
        let mut seq = 0;
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 256)], 0.0, 0.3);
        assert_ne!(
            d.state_bits(0.3) & bits::EMERGENCY,
            0,
            "held bit 8 toggles once"
        );
        assert_eq!(d.control_state(0.3).0, Major::Default);
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE)], 0.3, 0.4);
        assert_ne!(d.state_bits(0.4) & bits::EMERGENCY, 0);
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 256)], 0.4, 0.7);
        assert_eq!(d.state_bits(0.7) & bits::EMERGENCY, 0);
        assert_eq!(d.control_state(0.7).0, Major::Landed);
    }

    #[test]
    fn a_drone_started_in_emergency_stays_until_a_rising_bit_8_and_cannot_take_off() {
        let mut d = DroneState::new(
            EmulatedDroneSettings {
                start_in_emergency: true,
                ..EmulatedDroneSettings::default()
            },
            Arc::new(TrunkAt(100.0, 0.0, 0.1)),
        );
        let mut seq = 0;
        // Bit 31 (emergency) and bit 22 (cut-out) of the SDK's ardrone_api.h.
        let sdk = (1u32 << 31) | (1 << 22);
        assert_eq!(d.state_bits(0.0) & sdk, sdk);
        // REF without bit 8, even with the take-off bit, keeps it (and does not take off).
        fly(
            &mut d,
            &mut seq,
            &[Cmd::Ref(BASE), Cmd::Ref(BASE + 512)],
            0.0,
            1.0,
        );
        assert_eq!(d.state_bits(1.0) & sdk, sdk);
        assert_eq!(d.control_state(1.0).0, Major::Default);
        assert_eq!(d.state_bits(1.0) & bits::FLY, 0);
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 256)], 1.0, 1.2);
        assert_eq!(d.state_bits(1.2) & sdk, 0, "cleared with the fault bit");
        assert_eq!(d.control_state(1.2).0, Major::Landed);
    }

    #[test]
    fn progressive_zeros_are_flying_and_only_flag_0_hovers() {
        let mut d = drone();
        let mut seq = 0;
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 512)], 0.0, 1.5);
        let zeros = Pcmd {
            flag: 1,
            ..Pcmd::default()
        };
        fly(
            &mut d,
            &mut seq,
            &[Cmd::Ref(BASE + 512), Cmd::Pcmd(zeros)],
            1.5,
            2.0,
        );
        assert_eq!(d.control_state(2.0).0, Major::Flying);
        fly(
            &mut d,
            &mut seq,
            &[Cmd::Ref(BASE + 512), Cmd::Pcmd(Pcmd::default())],
            2.0,
            2.5,
        );
        assert_eq!(d.control_state(2.5).0, Major::Hovering);
    }

    #[test]
    fn lost_link_hovers_then_lands() {
        let mut d = drone();
        let mut seq = 0;
        let fwd = Pcmd {
            flag: 1,
            pitch: -0.3,
            ..Pcmd::default()
        };
        fly(
            &mut d,
            &mut seq,
            &[Cmd::Ref(BASE + 512), Cmd::Pcmd(fwd)],
            0.0,
            2.0,
        );
        let last = d.last_command_s.unwrap_or(0.0);
        let mut t = 2.0;
        while t < last + 2.5 {
            d.tick(t);
            t += 0.01;
        }
        assert_eq!(
            d.control_state(t),
            (Major::Hovering, MINOR_HOVERING_LOST_COM)
        );
        assert_ne!(d.state_bits(t) & bits::COM_LOST, 0);
        while t < last + 8.5 {
            d.tick(t);
            t += 0.01;
        }
        assert_eq!(d.control_state(t).0, Major::Landed);
    }

    #[test]
    fn low_battery_refuses_takeoff() {
        let mut settings = EmulatedDroneSettings::default();
        settings.battery.start_pct = 19.0;
        let mut d = DroneState::new(settings, Arc::new(OpenGround));
        let mut seq = 0;
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 512)], 0.0, 0.5);
        assert_eq!(d.control_state(0.5).0, Major::Landed);
        assert_ne!(d.state_bits(0.5) & bits::VBAT_LOW, 0);
    }

    #[test]
    fn battery_drains_to_low_bit_in_flight() {
        let mut settings = EmulatedDroneSettings::default();
        settings.battery.start_pct = 21.0;
        settings.battery.drain_pct_per_s = 1.0;
        let mut d = DroneState::new(settings, Arc::new(OpenGround));
        let mut seq = 0;
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 512)], 0.0, 2.5);
        assert_ne!(d.state_bits(2.5) & bits::VBAT_LOW, 0);
        assert!((d.battery_pct - 18.5).abs() < 0.05, "{}", d.battery_pct);
        assert!(matches!(d.demo_values(2.5).battery_pct, 18 | 19));
    }

    struct TrunkAt(f64, f64, f64);
    impl Obstacles for TrunkAt {
        fn hits(&self, x: f64, y: f64, r: f64) -> bool {
            (x - self.0).hypot(y - self.1) < self.2 + r
        }
    }

    #[test]
    fn collision_is_an_emergency() {
        let mut d = DroneState::new(
            EmulatedDroneSettings::default(),
            Arc::new(TrunkAt(5.0, 50.0, 0.2)),
        );
        let mut seq = 0;
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE + 512)], 0.0, 1.2);
        let fwd = Pcmd {
            flag: 1,
            pitch: -1.0,
            ..Pcmd::default()
        };
        fly(
            &mut d,
            &mut seq,
            &[Cmd::Ref(BASE + 512), Cmd::Pcmd(fwd)],
            1.2,
            4.0,
        );
        assert!(d.collided);
        assert_ne!(d.state_bits(4.0) & bits::EMERGENCY, 0);
        assert_ne!(
            d.state_bits(4.0) & (1 << 22),
            0,
            "cut-out bit with the emergency"
        );
        // It stays after the fall until a rising REF bit 8.
        fly(&mut d, &mut seq, &[Cmd::Ref(BASE)], 4.0, 6.0);
        assert_ne!(d.state_bits(6.0) & bits::EMERGENCY, 0);
        assert!(
            d.body.pose.x_m <= 4.5 && d.body.pose.x_m > 4.4,
            "{}",
            d.body.pose.x_m
        );
        assert_eq!(d.body.pose.z_m, 0.0, "fell to the ground");
    }
}
