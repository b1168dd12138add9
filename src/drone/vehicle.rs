//! The AR.Drone 2.0 as a [`crate::flight::Vehicle`]: observe waits for the newest decoded frame,
//! command flies forward at a constant pitch with the policy's yaw; a stop asked through its
//! [`StopHandle`] (the pilot's keys, handed in as [`DroneKeys`], or a signal) lands it, or for
//! the emergency key cuts the motors.

use super::client::{Drone, DroneConfig, Status, VideoFrame};
use super::navdata::state;
use super::safety::Motion;
use crate::flight::{Ending, Observation, Step, Vehicle};
use crate::stop::{StopHandle, StopReason};
use crate::{Error, Result};
use std::time::{Duration, Instant};

/// How the drone vehicle flies.
#[derive(Clone, Debug)]
pub struct DroneSettings {
    /// The connection.
    pub config: DroneConfig,
    /// Forward pitch magnitude in (0, 1] (sent as negative PCMD pitch).
    pub forward_pitch: f32,
    /// Altitude to climb to after take-off, metres (0 = stay at take-off height).
    pub altitude_m: f32,
    /// Longest wait for a frame before the flight ends as `LinkLost`.
    pub frame_timeout: Duration,
}

impl Default for DroneSettings {
    fn default() -> Self {
        DroneSettings {
            config: DroneConfig::default(),
            forward_pitch: 0.1,
            altitude_m: 1.0,
            frame_timeout: Duration::from_secs(5),
        }
    }
}

/// What a pilot's key asks of the drone.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyAction {
    /// Space or Enter: start the forward flight (while hovering).
    Start,
    /// q, Esc or Ctrl-C: land and end the flight.
    Land,
    /// `!`: emergency cut-off (motors stop at once).
    Emergency,
}

/// Where the drone flight reads the pilot's keys (the terminal, handed in by the caller: the
/// vehicle itself reads no terminal).
pub trait DroneKeys {
    /// The next key with a meaning, waiting at most `timeout` for one.
    fn poll(&mut self, timeout: Duration) -> Result<Option<KeyAction>>;
}

/// Reads the pilot's keys during take-off and the climb (before the forward flight, when
/// [`DroneVehicle::set_read_keys`] is still off): land and emergency go to `stop`.
fn poll_stop_keys(keys: &mut Option<Box<dyn DroneKeys>>, stop: &StopHandle) {
    let Some(keys) = keys else { return };
    while let Ok(Some(action)) = keys.poll(Duration::ZERO) {
        match action {
            KeyAction::Land => stop.land(),
            KeyAction::Emergency => stop.emergency(),
            KeyAction::Start => {}
        }
    }
}

/// The drone as a flight-loop vehicle.
pub struct DroneVehicle {
    drone: Drone,
    settings: DroneSettings,
    stop: StopHandle,
    keys: Option<Box<dyn DroneKeys>>,
    read_keys: bool,
    start: Instant,
    index: usize,
    last_serial: u64,
    last_frame: Option<VideoFrame>,
    forward: bool,
    ending: Option<Ending>,
    /// Navdata psi (millidegrees) at the flight's first frame: heading 0.
    psi_ref: Option<f32>,
}

impl DroneVehicle {
    /// Connects, waits for demo navdata and for the configuration of
    /// [`super::client::DroneConfig::setup`] (does not take off).
    pub fn connect(settings: DroneSettings) -> Result<Self> {
        let drone = Drone::connect(settings.config.clone())?;
        drone.wait_navdata(Duration::from_secs(5))?;
        drone.wait_configured(super::client::CONFIGURE_TIMEOUT)?;
        Ok(DroneVehicle {
            drone,
            settings,
            stop: StopHandle::new(),
            keys: None,
            read_keys: false,
            start: Instant::now(),
            index: 0,
            last_serial: 0,
            last_frame: None,
            forward: true,
            psi_ref: None,
            ending: None,
        })
    }

    /// The underlying client.
    pub fn drone(&self) -> &Drone {
        &self.drone
    }

    /// A snapshot of the link and drone state (navdata for the session).
    pub fn status(&self) -> Status {
        self.drone.status()
    }

    /// The handle that lands or cuts the drone from another thread.
    pub fn stop_handle(&self) -> StopHandle {
        self.stop.clone()
    }

    /// The last frame handed out (for its arrival and decode timestamps).
    pub fn last_frame(&self) -> Option<&VideoFrame> {
        self.last_frame.as_ref()
    }

    /// Flat trim, take-off, then climb to [`DroneSettings::altitude_m`]; the flight clock starts.
    /// A stop asked for during the climb ends it early and is returned (the drone lands).
    pub fn takeoff(&mut self) -> Result<Option<StopReason>> {
        if let Some(reason) = self.stop.reason() {
            // Asked to stop before the take-off: it stays on the ground.
            return Ok(Some(reason));
        }
        let mut stopped = None;
        let airborne = {
            let (drone, stop, keys) = (&self.drone, &self.stop, &mut self.keys);
            drone.takeoff_until(&mut || {
                poll_stop_keys(keys, stop);
                stopped = stop.reason();
                stopped.is_some()
            })?
        };
        if !airborne {
            // A stop asked for during the take-off (keys, the handle, a signal): it lands.
            let reason = stopped.or(self.stop.reason()).unwrap_or(StopReason::Signal);
            self.act_on(reason);
            return Ok(Some(reason));
        }
        let target_mm = (self.settings.altitude_m * 1000.0) as i32;
        if target_mm > 0 {
            let end = Instant::now() + Duration::from_secs(15);
            loop {
                poll_stop_keys(&mut self.keys, &self.stop);
                if let Some(reason) = self.check_stop() {
                    self.drone.set_motion(None, None);
                    return Ok(Some(reason));
                }
                let st = self.drone.status();
                let alt = st
                    .navdata
                    .as_ref()
                    .and_then(|n| n.demo)
                    .map_or(0, |d| d.altitude_mm);
                if alt >= target_mm - 100 || Instant::now() >= end || st.safety_landing.is_some() {
                    break;
                }
                self.drone.set_needs_video(false);
                self.drone.set_motion(
                    Some(Motion {
                        gaz: 0.5,
                        ..Motion::default()
                    }),
                    None,
                );
                std::thread::sleep(Duration::from_millis(30));
            }
            self.drone.set_motion(None, None);
        }
        if let Some(reason) = self.drone.status().safety_landing {
            return Err(Error::Link(format!("landing during the climb: {reason:?}")));
        }
        self.start = Instant::now();
        Ok(None)
    }

    /// Starts or stops forward flight (the yaw still steers).
    pub fn set_forward(&mut self, forward: bool) {
        self.forward = forward;
    }

    /// Hands in the pilot's keys (q / Esc / Ctrl-C land, `!` cuts the motors, space starts).
    pub fn set_keys(&mut self, keys: Option<Box<dyn DroneKeys>>) {
        self.keys = keys;
    }

    /// Whether [`Vehicle::observe`] and [`Vehicle::command`] read the keys handed in with
    /// [`DroneVehicle::set_keys`] (off when a pilot reads them itself and lands through the
    /// [`StopHandle`]).
    pub fn set_read_keys(&mut self, read: bool) {
        self.read_keys = read;
    }

    /// The next key of the pilot, waiting at most `timeout` (`None` without keys: it waits).
    pub fn poll_key(&mut self, timeout: Duration) -> Result<Option<KeyAction>> {
        match &mut self.keys {
            Some(keys) => keys.poll(timeout),
            None => {
                std::thread::sleep(timeout);
                Ok(None)
            }
        }
    }

    /// Lands and waits for LANDED.
    pub fn land(&mut self) -> Result<()> {
        self.drone.land()
    }

    fn poll_keys(&mut self) {
        if !self.read_keys {
            return;
        }
        let Some(keys) = &mut self.keys else {
            return;
        };
        // A key that cannot be read must not stop the flight: the link and signals still can.
        while let Ok(Some(action)) = keys.poll(Duration::ZERO) {
            match action {
                KeyAction::Land => self.stop.land(),
                KeyAction::Emergency => self.stop.emergency(),
                KeyAction::Start => {}
            }
        }
    }

    /// The stop asked for (keys, the handle, a signal), after acting on it.
    fn check_stop(&mut self) -> Option<StopReason> {
        self.poll_keys();
        let reason = self.stop.reason()?;
        self.act_on(reason);
        Some(reason)
    }

    /// Lands or cuts the motors for `reason`.
    fn act_on(&self, reason: StopReason) {
        match reason {
            StopReason::Emergency => self.drone.emergency(),
            StopReason::Land | StopReason::Quit => self.drone.interrupt(),
            // The AT thread sees the process's signal flag itself.
            StopReason::Signal => {}
        }
    }

    /// Why the flight must end now, if it must.
    fn must_end(&mut self) -> Option<Ending> {
        if let Some(e) = self.ending {
            return Some(e);
        }
        let ending = if self.check_stop().is_some() {
            Some(Ending::Stopped)
        } else {
            let st = self.drone.status();
            if st.state() & state::EMERGENCY != 0 {
                Some(Ending::Collision)
            } else if st.safety_landing.is_some() || !st.want_air {
                Some(Ending::LinkLost)
            } else {
                None
            }
        };
        if ending.is_some() {
            self.drone.set_motion(None, None);
            self.ending = ending;
        }
        ending
    }
}

impl Vehicle for DroneVehicle {
    fn observe(&mut self) -> Result<Observation> {
        let poll = Duration::from_millis(50);
        let end = Instant::now() + self.settings.frame_timeout;
        loop {
            if self.must_end().is_some() {
                // Hand back the last frame so the loop reaches command(), which ends the flight.
                if let Some(f) = &self.last_frame {
                    return Ok(self.observation(f.clone()));
                }
                return Err(Error::Link(
                    "the flight ended before the first video frame".into(),
                ));
            }
            if let Some(f) = self.drone.next_frame(self.last_serial, poll) {
                self.last_serial = f.serial;
                self.last_frame = Some(f.clone());
                return Ok(self.observation(f));
            }
            if Instant::now() >= end {
                self.ending = Some(Ending::LinkLost);
                self.drone.set_motion(None, None);
                let secs = self.settings.frame_timeout.as_secs_f64();
                match &self.last_frame {
                    Some(f) => return Ok(self.observation(f.clone())),
                    None => return Err(Error::Link(format!("no video frame within {secs:.1} s"))),
                }
            }
        }
    }

    fn command(&mut self, yaw: f32) -> Result<Step> {
        if let Some(ending) = self.must_end() {
            self.drone.land()?;
            return Ok(Step::Done(ending));
        }
        let pitch = if self.forward {
            -self.settings.forward_pitch.abs()
        } else {
            0.0
        };
        let cause = self.last_frame.as_ref().map(|f| f.arrived);
        self.drone.set_needs_video(true);
        self.drone.set_motion(
            Some(Motion {
                pitch,
                yaw: yaw.clamp(-1.0, 1.0),
                ..Motion::default()
            }),
            cause,
        );
        Ok(Step::Continue)
    }
}

impl DroneVehicle {
    /// The heading from the first frame's (navdata psi, clockwise positive like the
    /// simulator's), radians in `(-pi, pi]`; `None` without demo navdata.
    fn heading(&mut self) -> Option<f64> {
        let psi = self.drone.status().navdata.and_then(|n| n.demo)?.psi_mdeg;
        if !psi.is_finite() {
            return None;
        }
        let reference = *self.psi_ref.get_or_insert(psi);
        let mdeg = f64::from(psi - reference);
        Some(crate::geometry::wrap_pi((mdeg / 1000.0).to_radians()))
    }

    fn observation(&mut self, f: VideoFrame) -> Observation {
        let obs = Observation {
            index: self.index,
            t_s: f
                .arrived
                .saturating_duration_since(self.start)
                .as_secs_f64(),
            frame: f.gray,
            pose: None,
            heading_rad: self.heading(),
        };
        self.index += 1;
        obs
    }
}
