//! [`Cockpit`]: the policy a person flies through (or watches the expert fly through).
//!
//! Each call of [`Policy::yaw`] shows the frame, then waits for the next control tick while it
//! reads inputs, so a person flies in real time at the vehicle's control rate. Until the pilot
//! starts the flight (space), and while it is paused, the call keeps waiting: the simulator does
//! not advance and no frame is recorded. Quitting requests a stop of the [`StopHandle`] that a
//! [`StopSwitch`](super::StopSwitch) around the vehicle turns into the end of the flight.

use super::joystick::Joystick;
use super::keyboard::InputSource;
use super::steering::Steering;
use super::{ForwardFlag, PilotInput};
use crate::flight::{Observation, Policy};
use crate::stop::{StopHandle, StopReason};
use crate::Result;
use std::time::{Duration, Instant};

/// Where the yaw command comes from.
pub enum YawSource {
    /// A person on the keyboard (arrows).
    Keyboard,
    /// A person with a gamepad (left stick; the keyboard keys still work).
    Joystick(Box<Joystick>),
    /// Another policy (the oracle expert); the person can only start, pause and quit.
    Auto(Box<dyn Policy>),
}

impl YawSource {
    /// A short name: `keyboard`, `joystick` or `expert`.
    pub fn name(&self) -> &'static str {
        match self {
            YawSource::Keyboard => "keyboard",
            YawSource::Joystick(_) => "joystick",
            YawSource::Auto(_) => "expert",
        }
    }
}

/// What the view shows beside the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct PilotStatus {
    /// The current yaw command.
    pub yaw: f32,
    /// Whether the vehicle is flying (false before the start and while paused).
    pub flying: bool,
    /// The yaw source's name.
    pub pilot: &'static str,
    /// Frames flown so far.
    pub frames: usize,
}

/// Shows the pilot the frame and the status (implemented by the terminal view in `cli/`).
pub trait PilotView {
    /// Draws the frame and the status.
    fn show(&mut self, obs: &Observation, status: &PilotStatus) -> Result<()>;
}

/// How the cockpit runs.
pub struct CockpitOptions {
    /// The control period (one frame and one command per period).
    pub dt: Duration,
    /// Wait for the control tick (real time); false flies as fast as the policy allows (only
    /// sensible for an automatic source without a person watching).
    pub real_time: bool,
    /// Start flying at once instead of waiting for the pilot's start key.
    pub start_flying: bool,
    /// How often the view is redrawn while waiting (paused, or between ticks after an input).
    pub redraw: Duration,
    /// A vehicle that cannot wait for the pilot (a real drone keeps flying): the start/pause
    /// input flips this flag (forward flight on or off, the vehicle hovers while it is off)
    /// instead of pausing the loop, so frames keep coming and the yaw keeps steering.
    pub forward: Option<ForwardFlag>,
}

impl Default for CockpitOptions {
    fn default() -> Self {
        CockpitOptions {
            dt: Duration::from_secs_f64(1.0 / 15.0),
            real_time: true,
            start_flying: false,
            redraw: Duration::from_millis(100),
            forward: None,
        }
    }
}

/// The policy of a person at the controls (see the module docs).
pub struct Cockpit<'v> {
    source: YawSource,
    keys: Option<Box<dyn InputSource + 'v>>,
    view: Option<&'v mut dyn PilotView>,
    steering: Steering,
    opts: CockpitOptions,
    flying: bool,
    stop: StopHandle,
    t0: Instant,
    deadline: Option<Instant>,
    frames: usize,
}

impl<'v> Cockpit<'v> {
    /// A cockpit for `source`, reading keys from `keys` and drawing on `view` (either may be
    /// absent: an automatic source without a person).
    pub fn new(
        source: YawSource,
        keys: Option<Box<dyn InputSource + 'v>>,
        view: Option<&'v mut dyn PilotView>,
        opts: CockpitOptions,
    ) -> Self {
        let flying = opts.start_flying;
        Cockpit {
            source,
            keys,
            view,
            steering: Steering::new(),
            opts,
            flying,
            stop: StopHandle::new(),
            t0: Instant::now(),
            deadline: None,
            frames: 0,
        }
    }

    /// The stop requested when the pilot quits (give it to a [`StopSwitch`](super::StopSwitch)).
    pub fn stop_handle(&self) -> StopHandle {
        self.stop.clone()
    }

    fn now_s(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }

    fn status(&self) -> PilotStatus {
        PilotStatus {
            yaw: self.steering.yaw(),
            flying: match &self.opts.forward {
                Some(f) => f.is_on(),
                None => self.flying,
            },
            pilot: self.source.name(),
            frames: self.frames,
        }
    }

    fn apply(&mut self, input: PilotInput) {
        let t = self.now_s();
        let manual = !matches!(self.source, YawSource::Auto(_));
        match input {
            PilotInput::SteerBy(d) if manual => self.steering.steer_by(d, t),
            PilotInput::SteerTo(y) if manual => self.steering.steer_to(y, t),
            PilotInput::Centre if manual => self.steering.centre(t),
            PilotInput::ToggleFlight if self.opts.forward.is_some() => {
                if let Some(f) = &self.opts.forward {
                    f.set(!f.is_on());
                }
            }
            PilotInput::ToggleFlight => {
                self.flying = !self.flying;
                if self.flying {
                    self.deadline = Some(Instant::now());
                }
            }
            PilotInput::Quit => self.stop.request(StopReason::Quit),
            _ => {}
        }
    }

    fn draw(&mut self, obs: &Observation) -> Result<()> {
        let status = self.status();
        if let Some(view) = self.view.as_deref_mut() {
            view.show(obs, &status)?;
        }
        Ok(())
    }

    /// The next input from the joystick (non-blocking) or the keys (waiting up to `wait`).
    fn next_input(&mut self, wait: Duration) -> Result<Option<PilotInput>> {
        if let YawSource::Joystick(j) = &mut self.source {
            if let Some(i) = j.poll() {
                return Ok(Some(i));
            }
        }
        let wait = if matches!(self.source, YawSource::Joystick(_)) {
            wait.min(Duration::from_millis(10))
        } else {
            wait
        };
        match self.keys.as_deref_mut() {
            Some(keys) => keys.next(wait),
            None => {
                std::thread::sleep(wait);
                Ok(None)
            }
        }
    }
}

impl Policy for Cockpit<'_> {
    fn yaw(&mut self, obs: &Observation) -> Result<f32> {
        if let YawSource::Auto(p) = &mut self.source {
            let y = p.yaw(obs)?;
            let t = self.now_s();
            self.steering.steer_to(y, t);
        }
        self.steering.tick(self.now_s());
        self.draw(obs)?;
        if self.opts.real_time || self.keys.is_some() {
            let mut last_draw = Instant::now();
            // Inputs already waiting are taken even when the frame is late (a slow machine
            // must not make the pilot's keys wait behind the frames).
            let mut pending = false;
            while let Some(input) = self.next_input(Duration::ZERO)? {
                self.apply(input);
                pending = true;
            }
            if pending {
                self.steering.tick(self.now_s());
                self.draw(obs)?;
            }
            loop {
                if self.stop.requested().is_some() {
                    break;
                }
                let now = Instant::now();
                let deadline = *self.deadline.get_or_insert(now);
                if self.flying && (now >= deadline || !self.opts.real_time) {
                    break;
                }
                let wait = if self.flying {
                    deadline - now
                } else {
                    self.opts.redraw
                };
                let got = self.next_input(wait.min(self.opts.redraw))?;
                let redraw_due = last_draw.elapsed() >= self.opts.redraw;
                if let Some(input) = got {
                    self.apply(input);
                }
                if got.is_some() || redraw_due {
                    self.steering.tick(self.now_s());
                    self.draw(obs)?;
                    last_draw = Instant::now();
                }
            }
            let now = Instant::now();
            let next = self.deadline.map_or(now, |d| d + self.opts.dt);
            // After a stall (a slow terminal) continue from now rather than rushing to catch up.
            self.deadline = Some(if next < now { now } else { next });
        }
        self.frames += 1;
        Ok(self.steering.yaw())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::GrayFrame;
    use std::collections::VecDeque;

    /// Inputs from a script, one per call, without waiting.
    struct Script(VecDeque<PilotInput>);

    impl InputSource for Script {
        fn next(&mut self, _timeout: Duration) -> Result<Option<PilotInput>> {
            Ok(self.0.pop_front())
        }
    }

    fn obs() -> Observation {
        Observation {
            index: 0,
            t_s: 0.0,
            frame: GrayFrame::new(4, 4),
            pose: None,
            heading_rad: None,
        }
    }

    #[test]
    fn with_a_forward_flag_the_start_key_flips_it_and_never_pauses() {
        let flag = ForwardFlag::new();
        let script = Script(VecDeque::from([
            PilotInput::SteerBy(0.2),
            PilotInput::ToggleFlight,
        ]));
        let opts = CockpitOptions {
            real_time: false,
            start_flying: true,
            forward: Some(flag.clone()),
            ..CockpitOptions::default()
        };
        let mut c = Cockpit::new(YawSource::Keyboard, Some(Box::new(script)), None, opts);
        let t0 = Instant::now();
        assert!((c.yaw(&obs()).unwrap() - 0.2).abs() < 1e-6);
        assert!(!flag.is_on(), "forward stopped");
        assert!(!c.status().flying);
        // Stopped forward does not pause the loop: the next frame comes at once, still steered.
        assert!((c.yaw(&obs()).unwrap() - 0.2).abs() < 1e-6);
        assert!(t0.elapsed() < Duration::from_millis(500));
        c.apply(PilotInput::ToggleFlight);
        assert!(flag.is_on());
        assert!(c.status().flying);
    }
}
