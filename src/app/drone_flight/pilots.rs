//! The two drone pilots: a trained model ([`ModelPilot`]) and a person in the cockpit
//! ([`PersonPilot`]), whose yaw is flown and written as each frame's label.

use super::watch::{Borrowed, Watched, WatcherFactory};
use super::{DronePilot, Forward};
use crate::drone::client::StatusHandle;
use crate::flight::{self, Ending};
use crate::keys::KeySource;
use crate::policy::{
    Cockpit, CockpitOptions, DroneCockpitKeys, FlightPolicy, Joystick, ModelPolicy, PilotInput,
    PilotView, StopSwitch, YawSource,
};
use crate::session::Pilot;
use crate::{Error, Result};
use std::path::PathBuf;

/// A trained model steering the drone.
pub struct ModelPilot {
    dir: PathBuf,
    policy: ModelPolicy,
    frame_size: (usize, usize),
    view: Option<WatcherFactory>,
}

impl ModelPilot {
    /// The pilot of `model`, loaded from `dir` (named in session.json).
    pub fn new(dir: PathBuf, model: impl Into<FlightPolicy>) -> Result<ModelPilot> {
        let model = model.into();
        let spec = model
            .spec()
            .cloned()
            .ok_or_else(|| Error::invalid("model", "it records no feature spec"))?;
        let policy = ModelPolicy::new(model)?;
        Ok(ModelPilot {
            frame_size: (spec.width, spec.height),
            dir,
            policy,
            view: None,
        })
    }

    /// Shows the forward flight on the view `view` makes when it starts (the camera, the yaw
    /// command, the drone's state); without one nothing is shown.
    pub fn with_view(mut self, view: WatcherFactory) -> Self {
        self.view = Some(view);
        self
    }

    /// Sets or removes the view of [`ModelPilot::with_view`].
    pub fn set_view(&mut self, view: Option<WatcherFactory>) {
        self.view = view;
    }

    /// The frame size the model's features need (the drone's video is resized to it).
    pub fn frame_size(&self) -> (usize, usize) {
        self.frame_size
    }
}

impl DronePilot for ModelPilot {
    fn session_pilot(&self) -> Pilot {
        Pilot::Model {
            path: self.dir.display().to_string(),
        }
    }

    fn vehicle_reads_keys(&self) -> bool {
        true
    }

    fn fly(&mut self, forward: Forward<'_>) -> Result<(Ending, usize)> {
        let Some(make) = &mut self.view else {
            return flight::run(forward.vehicle, &mut self.policy, forward.recorder);
        };
        let view = make()?;
        let mut watched = Watched::new(Box::new(Borrowed(&mut self.policy)), view)
            .drone(forward.status, forward.forward);
        // The view ends (it leaves the terminal) when `watched` is dropped, before the landing.
        flight::run(forward.vehicle, &mut watched, forward.recorder)
    }
}

/// Makes the person's view of the forward flight when it starts (it takes over the terminal),
/// given the drone's state to show beside the camera.
pub type ViewFactory<'v> = Box<dyn FnMut(StatusHandle) -> Result<Box<dyn PilotView + 'v>> + 'v>;

/// A person at the keyboard or with a gamepad, seeing the camera through a view.
pub struct PersonPilot<'v> {
    /// The gamepad until the forward flight takes it into the cockpit.
    joystick: Option<Joystick>,
    device: &'static str,
    keys: Box<dyn KeySource + 'v>,
    view: ViewFactory<'v>,
}

impl<'v> PersonPilot<'v> {
    /// A person on the keyboard (`joystick` `None`) or a gamepad, pressing `keys` (the
    /// terminal's, for steering and the safety keys) and seeing the flight through the view
    /// `view` makes.
    pub fn new(
        joystick: Option<Joystick>,
        keys: Box<dyn KeySource + 'v>,
        view: ViewFactory<'v>,
    ) -> Self {
        let device = if joystick.is_some() {
            "joystick"
        } else {
            "keyboard"
        };
        PersonPilot {
            joystick,
            device,
            keys,
            view,
        }
    }
}

impl DronePilot for PersonPilot<'_> {
    fn session_pilot(&self) -> Pilot {
        Pilot::Human {
            device: Some(self.device.into()),
        }
    }

    fn vehicle_reads_keys(&self) -> bool {
        // The cockpit reads the terminal (arrows steer) and passes q / Esc / Ctrl-C / `!` on.
        false
    }

    fn poll_start(&mut self) -> Option<PilotInput> {
        self.joystick.as_mut().and_then(Joystick::poll)
    }

    fn fly(&mut self, forward: Forward<'_>) -> Result<(Ending, usize)> {
        let source = match self.joystick.take() {
            Some(j) => YawSource::Joystick(Box::new(j)),
            None => YawSource::Keyboard,
        };
        let mut view = (self.view)(forward.status.clone())?;
        let opts = CockpitOptions {
            // The video paces the loop: each frame is steered as soon as it arrives.
            real_time: false,
            start_flying: true,
            forward: Some(forward.forward.clone()),
            ..CockpitOptions::default()
        };
        let keys = DroneCockpitKeys {
            keys: &mut self.keys,
            stop: forward.stop,
        };
        let mut cockpit = Cockpit::new(source, Some(Box::new(keys)), Some(view.as_mut()), opts);
        // The gamepad's Select quits through the cockpit's stop; the shared part then lands.
        let mut switch = StopSwitch::new(forward.vehicle, cockpit.stop_handle());
        flight::run(&mut switch, &mut cockpit, forward.recorder)
    }
}
