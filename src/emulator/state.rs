//! The emulated drone's state machine: bootstrap and demo modes, the config ACK, the
//! communication watchdog and link loss, the major/minor control states, the battery, and the
//! state bits and demo values every navdata packet reports.
//!
//! Time is a plain `f64` of seconds since the emulator started, passed in by the caller, so the
//! machine is deterministic and testable without sleeping.

use std::sync::Arc;

use super::config::ConfigStore;
use super::world::{Body, BodyMotion, BodyParams, Obstacles, Pose};

/// Drone state bits (§5.2 of the protocol doc).
pub mod bits {
    /// Flying (0 = landed).
    pub const FLY: u32 = 1 << 0;
    /// Altitude control active.
    pub const ALTITUDE: u32 = 1 << 4;
    /// Control command ACK (config applied).
    pub const COMMAND: u32 = 1 << 6;
    /// Camera ready.
    pub const CAMERA: u32 = 1 << 7;
    /// Only demo navdata is sent.
    pub const NAVDATA_DEMO: u32 = 1 << 10;
    /// Bootstrap mode: no options sent.
    pub const NAVDATA_BOOTSTRAP: u32 = 1 << 11;
    /// Communication lost (no AT command for the link timeout).
    pub const COM_LOST: u32 = 1 << 13;
    /// Battery too low.
    pub const VBAT_LOW: u32 = 1 << 15;
    /// Magnetometer needs calibration.
    pub const MAGNETO_NEEDS_CALIB: u32 = 1 << 18;
    /// Cut-out system detection (a propeller blocked: what hitting a trunk does).
    pub const CUTOUT: u32 = 1 << 22;
    /// PIC version OK and the four thread-alive bits 24..27.
    pub const THREADS: u32 = 0x1F << 23;
    /// Communication watchdog: no AT command recently.
    pub const COM_WATCHDOG: u32 = 1 << 30;
    /// Emergency: motors cut.
    pub const EMERGENCY: u32 = 1 << 31;
}

/// Major control states (`ctrl_state >> 16`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum Major {
    /// CTRL_DEFAULT (reported in emergency, as a real drone does).
    Default = 0,
    /// CTRL_LANDED.
    Landed = 2,
    /// CTRL_FLYING: a non-zero progressive command is applied.
    Flying = 3,
    /// CTRL_HOVERING.
    Hovering = 4,
    /// CTRL_TRANS_TAKEOFF.
    TransTakeoff = 6,
    /// CTRL_TRANS_LANDING.
    TransLanding = 8,
}

/// Hovering minor state HOVERING_LOST_COM.
pub const MINOR_HOVERING_LOST_COM: u16 = 8;
/// Hovering minor state HOVERING_MAGNETO_CALIB.
pub const MINOR_HOVERING_MAGNETO_CALIB: u16 = 12;

/// Timings of the state machine, seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// Silence on the AT port after which state bit 30 is set (DG: 0.05; default 0.25).
    pub watchdog_s: f64,
    /// Silence after which the link counts as lost: bit 13, sequence reset, hover (2 s).
    pub link_timeout_s: f64,
    /// Further silence after link loss after which an airborne drone lands by itself.
    pub lost_com_land_s: f64,
    /// Duration of TRANS_TAKEOFF.
    pub takeoff_s: f64,
    /// Duration of TRANS_LANDING.
    pub landing_s: f64,
    /// Age after which the last PCMD is stale and the drone hovers.
    pub pcmd_timeout_s: f64,
    /// Duration of the in-flight magnetometer calibration spin (CALIB 0).
    pub calib_s: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            watchdog_s: 0.25,
            link_timeout_s: 2.0,
            lost_com_land_s: 5.0,
            takeoff_s: 1.0,
            landing_s: 1.0,
            pcmd_timeout_s: 2.0,
            calib_s: 4.0,
        }
    }
}

/// The simulated battery.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Battery {
    /// Charge at start, percent.
    pub start_pct: f64,
    /// Drain while the motors run, percent per second (0.12: about 12 minutes of flight).
    pub drain_pct_per_s: f64,
    /// Below this charge state bit 15 (VBAT_LOW) is set and take-off is refused.
    pub low_pct: f64,
    /// At or below this charge an airborne drone lands by itself.
    pub empty_pct: f64,
}

impl Default for Battery {
    fn default() -> Self {
        Battery {
            start_pct: 100.0,
            drain_pct_per_s: 0.12,
            low_pct: 20.0,
            empty_pct: 5.0,
        }
    }
}

/// Everything that shapes the drone apart from its configuration keys.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EmulatedDroneSettings {
    /// Timings.
    pub timing: Timing,
    /// Battery model.
    pub battery: Battery,
    /// Body constants.
    pub body: BodyParams,
    /// Altitude reached at the end of TRANS_TAKEOFF, metres.
    pub takeoff_altitude_m: f64,
    /// Forward speed at full pitch (`euler_angle_max` of 12 degrees), m/s; other tilts scale by
    /// `tan(tilt) / tan(12 deg)`.
    pub full_tilt_speed_m_s: f64,
    /// Where the drone stands at start.
    pub start: Pose,
    /// Start in emergency with the cut-out bit, as a drone left after a crash (until a client
    /// clears it with a rising REF bit 8).
    pub start_in_emergency: bool,
}

impl Default for EmulatedDroneSettings {
    fn default() -> Self {
        EmulatedDroneSettings {
            timing: Timing::default(),
            battery: Battery::default(),
            body: BodyParams::default(),
            takeoff_altitude_m: 1.0,
            full_tilt_speed_m_s: 4.0,
            start: Pose {
                x_m: 2.0,
                y_m: 50.0,
                z_m: 0.0,
                heading_rad: 0.0,
            },
            start_in_emergency: false,
        }
    }
}

/// Where the drone is in its flight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    /// On the ground, motors off.
    Landed,
    /// TRANS_TAKEOFF since `since`, climbing from `z0` metres.
    TakingOff {
        /// Start time, seconds.
        since: f64,
    },
    /// In the air: hovering or flying.
    Airborne,
    /// TRANS_LANDING since `since`, descending from `z0` metres.
    Landing {
        /// Start time, seconds.
        since: f64,
        /// Altitude when the landing started, metres.
        z0: f64,
    },
    /// Emergency: motors cut, falls to the ground.
    Emergency,
}

/// The last PCMD / PCMD_MAG values.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pcmd {
    /// Flag field (bit 0 progressive, bit 1 combined yaw, bit 2 absolute control).
    pub flag: i32,
    /// Roll in [-1, 1], negative = left.
    pub roll: f32,
    /// Pitch in [-1, 1], negative = forward.
    pub pitch: f32,
    /// Vertical speed in [-1, 1], negative = down.
    pub gaz: f32,
    /// Yaw rate in [-1, 1], positive = clockwise.
    pub yaw: f32,
}

impl Pcmd {
    /// Whether this command moves the drone (progressive flag and a non-zero value).
    pub fn is_motion(&self) -> bool {
        self.flag & 1 == 1
            && [self.roll, self.pitch, self.gaz, self.yaw]
                .iter()
                .any(|v| *v != 0.0)
    }
}

/// The demo option's values (§5.4), in the units navdata carries.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DemoValues {
    /// `major << 16 | minor`.
    pub ctrl_state: u32,
    /// Battery, percent.
    pub battery_pct: u32,
    /// Pitch, millidegrees (+ nose up).
    pub theta_mdeg: f32,
    /// Roll, millidegrees (+ right side down).
    pub phi_mdeg: f32,
    /// Heading, millidegrees in (-180000, 180000], + clockwise.
    pub psi_mdeg: f32,
    /// Altitude, millimetres.
    pub altitude_mm: i32,
    /// Forward speed, mm/s.
    pub vx_mm_s: f32,
    /// Rightward speed, mm/s.
    pub vy_mm_s: f32,
    /// Downward speed, mm/s.
    pub vz_mm_s: f32,
}

/// The emulated drone: configuration, flight state, link timers, battery and body.
pub struct DroneState {
    /// Settings fixed at start.
    pub settings: EmulatedDroneSettings,
    /// The configuration keys.
    pub config: ConfigStore,
    /// The body in the world.
    pub body: Body,
    obstacles: Arc<dyn Obstacles>,
    /// Where the drone is in its flight.
    pub phase: Phase,
    /// Still in bootstrap (no `general:navdata_demo` received yet).
    pub bootstrap: bool,
    /// State bit 6 (config ACK).
    pub ack: bool,
    /// Battery charge, percent.
    pub battery_pct: f64,
    /// Time of the last accepted AT command.
    pub last_command_s: Option<f64>,
    /// Sequence number of the last accepted AT command.
    pub last_seq: u32,
    /// Bit 8 of the last accepted REF (emergency edge detection).
    pub(super) ref_emergency_bit: bool,
    /// Take-off held off until bit 9 has been low once (after an automatic landing).
    pub(super) takeoff_blocked: bool,
    /// Last PCMD and its arrival time.
    pub(super) pcmd: Option<(f64, Pcmd)>,
    /// CONFIG_IDS waiting for the next CONFIG.
    pub(super) pending_ids: Option<[String; 3]>,
    /// End of a running magnetometer calibration spin.
    pub(super) calib_until: Option<f64>,
    /// Flat trims received on the ground.
    pub flat_trims: u32,
    /// Landings a client commanded (a REF without the take-off bit while airborne or taking
    /// off; not the emulator's own landings when the link is lost or the battery is empty).
    pub land_commands: u32,
    /// Whether the drone hit a trunk (latched until the emergency is reset).
    pub collided: bool,
    /// Bumped whenever a `video:*` key changes, so the video stream restarts with an IDR.
    pub video_generation: u64,
    /// CONFIG commands dropped by the multiconfig rule (wrong or missing CONFIG_IDS).
    pub config_dropped: u64,
    /// Fault bits reported with the emergency (cut-out after a collision), cleared with it.
    pub fault_bits: u32,
    attitude_rad: (f64, f64),
    last_tick_s: f64,
}

impl DroneState {
    /// A landed drone in bootstrap mode at `settings.start`, among `obstacles` (in emergency
    /// with the cut-out bit when `settings.start_in_emergency`).
    pub fn new(settings: EmulatedDroneSettings, obstacles: Arc<dyn Obstacles>) -> Self {
        let mut d = DroneState::landed(settings, obstacles);
        if settings.start_in_emergency {
            d.phase = Phase::Emergency;
            d.fault_bits = bits::CUTOUT;
        }
        d
    }

    fn landed(settings: EmulatedDroneSettings, obstacles: Arc<dyn Obstacles>) -> Self {
        DroneState {
            body: Body::at_rest(settings.start),
            battery_pct: settings.battery.start_pct.clamp(0.0, 100.0),
            settings,
            config: ConfigStore::new(),
            obstacles,
            phase: Phase::Landed,
            bootstrap: true,
            ack: false,
            last_command_s: None,
            last_seq: 0,
            ref_emergency_bit: false,
            takeoff_blocked: false,
            pcmd: None,
            pending_ids: None,
            calib_until: None,
            flat_trims: 0,
            land_commands: 0,
            collided: false,
            video_generation: 0,
            config_dropped: 0,
            fault_bits: 0,
            attitude_rad: (0.0, 0.0),
            last_tick_s: 0.0,
        }
    }

    /// Whether the link is lost at `now` (AT traffic seen once, then silent for the timeout).
    pub fn com_lost(&self, now: f64) -> bool {
        self.last_command_s
            .is_some_and(|t| now - t > self.settings.timing.link_timeout_s)
    }

    /// Whether the motors run (take-off, flight, landing).
    pub fn motors_on(&self) -> bool {
        matches!(
            self.phase,
            Phase::TakingOff { .. } | Phase::Airborne | Phase::Landing { .. }
        )
    }

    /// Whether the battery is below the low threshold (state bit 15).
    pub fn battery_low(&self) -> bool {
        self.battery_pct < self.settings.battery.low_pct
    }

    /// Starts TRANS_TAKEOFF if the drone may take off now; returns whether it did.
    pub(super) fn try_takeoff(&mut self, now: f64) -> bool {
        if self.phase != Phase::Landed || self.takeoff_blocked || self.battery_low() {
            return false;
        }
        self.phase = Phase::TakingOff { since: now };
        self.body.stop();
        true
    }

    /// Starts TRANS_LANDING if the drone is in the air.
    pub(super) fn start_landing(&mut self, now: f64) {
        if matches!(self.phase, Phase::TakingOff { .. } | Phase::Airborne) {
            self.phase = Phase::Landing {
                since: now,
                z0: self.body.pose.z_m,
            };
            self.calib_until = None;
        }
    }

    /// Cuts the motors: emergency state, the body stops and falls.
    pub(super) fn enter_emergency(&mut self) {
        self.phase = Phase::Emergency;
        self.body.stop();
        self.calib_until = None;
        self.attitude_rad = (0.0, 0.0);
    }

    /// Leaves the emergency state: landed, collision flag cleared.
    pub(super) fn leave_emergency(&mut self) {
        self.phase = Phase::Landed;
        self.collided = false;
        self.fault_bits = 0;
        self.body.stop();
        self.body.pose.z_m = 0.0;
    }

    /// The last PCMD if it is fresh at `now`.
    fn fresh_pcmd(&self, now: f64) -> Option<Pcmd> {
        self.pcmd
            .filter(|(t, _)| now - t <= self.settings.timing.pcmd_timeout_s)
            .map(|(_, p)| p)
    }

    /// Advances the simulation to `now`: phases, motion, battery, collisions, link loss.
    pub fn tick(&mut self, now: f64) {
        let dt = (now - self.last_tick_s).clamp(0.0, 0.5);
        self.last_tick_s = now;
        let t = self.settings.timing;
        let limits = self.config.limits();
        let com_lost = self.com_lost(now);
        if com_lost {
            self.last_seq = 0;
        }
        if let Some(until) = self.calib_until {
            if now >= until {
                self.calib_until = None;
            }
        }
        // Automatic landings: link lost too long, battery empty.
        if matches!(self.phase, Phase::Airborne | Phase::TakingOff { .. }) {
            let lost_long = self
                .last_command_s
                .is_some_and(|c| now - c > t.link_timeout_s + t.lost_com_land_s);
            if lost_long || self.battery_pct <= self.settings.battery.empty_pct {
                self.start_landing(now);
                self.takeoff_blocked = true;
            }
        }
        let mut motion = BodyMotion::default();
        let mut attitude = (0.0, 0.0);
        let mut z_range = (
            0.0,
            limits.altitude_max_m.max(self.settings.takeoff_altitude_m),
        );
        match self.phase {
            Phase::Landed => {
                self.body.pose.z_m = 0.0;
            }
            Phase::TakingOff { since } => {
                let remaining = (since + t.takeoff_s - now).max(0.0);
                let target = self.settings.takeoff_altitude_m;
                if remaining <= 0.0 {
                    self.body.pose.z_m = target;
                    self.phase = Phase::Airborne;
                } else {
                    motion.climb_m_s = (target - self.body.pose.z_m).max(0.0) / remaining;
                }
            }
            Phase::Airborne => {
                z_range.0 = limits.altitude_min_m.min(z_range.1);
                if self.calib_until.is_some() {
                    motion.yaw_rate_rad_s = std::f64::consts::TAU / t.calib_s.max(0.1);
                } else if let Some(p) = self.fresh_pcmd(now).filter(|p| !com_lost && p.is_motion())
                {
                    let roll = f64::from(p.roll.clamp(-1.0, 1.0));
                    let pitch = f64::from(p.pitch.clamp(-1.0, 1.0));
                    let theta = pitch * limits.euler_angle_max_rad;
                    let phi = roll * limits.euler_angle_max_rad;
                    let per_tan = self.settings.full_tilt_speed_m_s / 0.20944f64.tan();
                    motion.forward_m_s = -theta.tan() * per_tan;
                    motion.right_m_s = phi.tan() * per_tan;
                    motion.climb_m_s = f64::from(p.gaz.clamp(-1.0, 1.0)) * limits.vz_max_m_s;
                    motion.yaw_rate_rad_s =
                        f64::from(p.yaw.clamp(-1.0, 1.0)) * limits.yaw_max_rad_s;
                    attitude = (theta, phi);
                }
            }
            Phase::Landing { since, z0 } => {
                if now >= since + t.landing_s {
                    self.body.pose.z_m = 0.0;
                    self.phase = Phase::Landed;
                } else {
                    motion.climb_m_s = -z0.max(0.0) / t.landing_s.max(1e-3);
                }
            }
            Phase::Emergency => {
                motion.climb_m_s = -3.0;
            }
        }
        self.attitude_rad = attitude;
        let airborne_before = self.motors_on();
        let hit = self.body.step(
            dt,
            &motion,
            &self.settings.body,
            z_range,
            self.obstacles.as_ref(),
        );
        if hit && airborne_before {
            self.collided = true;
            self.fault_bits = bits::CUTOUT;
            self.enter_emergency();
        }
        if self.motors_on() {
            self.battery_pct =
                (self.battery_pct - self.settings.battery.drain_pct_per_s * dt).max(0.0);
        }
    }

    /// The major and minor control state at `now`.
    pub fn control_state(&self, now: f64) -> (Major, u16) {
        match self.phase {
            Phase::Landed => (Major::Landed, 0),
            Phase::TakingOff { .. } => (Major::TransTakeoff, 0),
            Phase::Landing { .. } => (Major::TransLanding, 0),
            Phase::Emergency => (Major::Default, 0),
            Phase::Airborne => {
                if self.calib_until.is_some() {
                    (Major::Hovering, MINOR_HOVERING_MAGNETO_CALIB)
                } else if self.com_lost(now) {
                    (Major::Hovering, MINOR_HOVERING_LOST_COM)
                } else if self.fresh_pcmd(now).is_some_and(|p| p.flag & 1 == 1) {
                    // Progressive commands, even all zero, are FLYING: only flag 0 holds
                    // position (HOVERING), as on the drone.
                    (Major::Flying, 0)
                } else {
                    (Major::Hovering, 0)
                }
            }
        }
    }

    /// Whether navdata is in demo mode (`general:navdata_demo` TRUE).
    pub fn demo(&self) -> bool {
        self.config.get_bool("general:navdata_demo")
    }

    /// The 32 state bits at `now`.
    pub fn state_bits(&self, now: f64) -> u32 {
        let mut s = bits::THREADS;
        if self.bootstrap {
            // As in the real bootstrap capture: 0x4F800C10 (bits 4, 10, 11, 23..27, 30).
            s |= bits::ALTITUDE | bits::NAVDATA_DEMO | bits::NAVDATA_BOOTSTRAP;
        } else {
            s |= bits::CAMERA;
            if self.demo() {
                s |= bits::NAVDATA_DEMO;
            }
        }
        if self.motors_on() {
            s |= bits::FLY;
        }
        if self.ack {
            s |= bits::COMMAND;
        }
        if self.com_lost(now) {
            s |= bits::COM_LOST;
        }
        if self.battery_low() {
            s |= bits::VBAT_LOW;
        }
        if self
            .last_command_s
            .is_none_or(|c| now - c > self.settings.timing.watchdog_s)
        {
            s |= bits::COM_WATCHDOG;
        }
        if self.phase == Phase::Emergency {
            s |= bits::EMERGENCY | self.fault_bits;
        }
        s
    }

    /// The demo option's values at `now`.
    pub fn demo_values(&self, now: f64) -> DemoValues {
        let (major, minor) = self.control_state(now);
        let b = &self.body;
        let to_mdeg = |r: f64| (r.to_degrees() * 1000.0) as f32;
        DemoValues {
            ctrl_state: (u32::from(major as u16) << 16) | u32::from(minor),
            battery_pct: self.battery_pct.round().clamp(0.0, 100.0) as u32,
            theta_mdeg: to_mdeg(self.attitude_rad.0),
            phi_mdeg: to_mdeg(self.attitude_rad.1),
            psi_mdeg: to_mdeg(b.pose.heading_rad),
            altitude_mm: (b.pose.z_m * 1000.0).round() as i32,
            vx_mm_s: (b.forward_m_s * 1000.0) as f32,
            vy_mm_s: (b.right_m_s * 1000.0) as f32,
            vz_mm_s: (-b.climb_m_s * 1000.0) as f32,
        }
    }
}
