//! Pilots for the flight loop: a person on the keyboard or a joystick, or the oracle expert
//! behind the same cockpit (the view and the start / pause / quit keys).
//!
//! - [`Steering`]: how key presses and stick positions become a smooth yaw command.
//! - [`keyboard`]: keys (from a [`KeySource`](crate::keys::KeySource)) as [`PilotInput`]s.
//! - [`joystick`]: a gamepad through `gilrs`.
//! - [`Cockpit`]: the [`Policy`](crate::flight::Policy) a person flies through, paced at the
//!   control rate; it shows each frame through a [`PilotView`] (drawn by `cli/`).
//! - [`StopSwitch`]: a vehicle wrapper that ends the flight when the pilot quits.
//! - [`composed`]: how a trained flight policy is composed (avoidance model, gate model and
//!   its power, heading hold); [`store`] keeps it on disk beside its model directories.
//! - [`ensemble`]: the policy as flown, one composed policy or the mean of several
//!   ([`FlightPolicy`]), and its directory.
//! - [`model`]: a flight policy as a pilot.
//! - [`keyboard::DroneSafetyKeys`]: the drone pilot's safety keys.

pub mod cockpit;
pub mod composed;
pub mod ensemble;
pub mod joystick;
pub mod keyboard;
pub mod model;
pub mod steering;
pub mod store;

pub use cockpit::{Cockpit, CockpitOptions, PilotStatus, PilotView, YawSource};
pub use composed::{ComposedPolicy, Gate};
pub use ensemble::FlightPolicy;
pub use joystick::Joystick;
pub use keyboard::{key_input, DroneCockpitKeys, DroneSafetyKeys, InputSource, PilotKeys};
pub use model::{HeadingHold, ModelPolicy};
pub use steering::Steering;

use crate::flight::{Ending, Observation, Step, Vehicle};
use crate::stop::StopHandle;
use crate::Result;
use std::cell::Cell;
use std::rc::Rc;

/// What a person asked for with a key or a button.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PilotInput {
    /// Turn the yaw command by this much (keyboard arrows).
    SteerBy(f32),
    /// Set the yaw command to this value (joystick axis).
    SteerTo(f32),
    /// Yaw command back to zero at once.
    Centre,
    /// Start the forward flight, or pause it.
    ToggleFlight,
    /// End the flight.
    Quit,
}

/// A shared on/off switch of the forward flight (see [`CockpitOptions::forward`]): the pilot's
/// start/stop key flips it, the vehicle reads it before each command. Starts on.
#[derive(Clone, Debug)]
pub struct ForwardFlag(Rc<Cell<bool>>);

impl Default for ForwardFlag {
    fn default() -> Self {
        ForwardFlag(Rc::new(Cell::new(true)))
    }
}

impl ForwardFlag {
    /// A flag that is on (forward).
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether the vehicle should fly forward.
    pub fn is_on(&self) -> bool {
        self.0.get()
    }

    /// Sets the flag.
    pub fn set(&self, on: bool) {
        self.0.set(on);
    }
}

/// A vehicle that ends the flight with [`Ending::Stopped`] once a stop is requested of its
/// [`StopHandle`].
pub struct StopSwitch<'a> {
    inner: &'a mut dyn Vehicle,
    stop: StopHandle,
}

impl<'a> StopSwitch<'a> {
    /// Wraps `inner`; a stop requested of `stop` ends the flight after the current frame.
    pub fn new(inner: &'a mut dyn Vehicle, stop: StopHandle) -> Self {
        StopSwitch { inner, stop }
    }
}

impl Vehicle for StopSwitch<'_> {
    fn observe(&mut self) -> Result<Observation> {
        self.inner.observe()
    }

    fn command(&mut self, yaw: f32) -> Result<Step> {
        if self.stop.requested().is_some() {
            return Ok(Step::Done(Ending::Stopped));
        }
        self.inner.command(yaw)
    }
}
