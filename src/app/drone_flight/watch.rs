//! A view of the flight while it flies ([`Watched`]): the policy's frames and yaw, the loop's
//! frame rate and the drone's state handed to a [`Watcher`] the caller supplies (the terminal or
//! a window in `cli/`) at most every [`VIEW_PERIOD`], so that drawing never paces the loop.

use crate::drone::client::{Glance, StatusHandle};
use crate::flight::{Observation, Policy};
use crate::policy::ForwardFlag;
use crate::Result;
use std::time::{Duration, Instant};

/// The shortest time between two calls of [`Watcher::show`] (12.5 views a second; frames
/// arrive at 15-30 a second).
pub const VIEW_PERIOD: Duration = Duration::from_millis(80);

/// What the view shows beside the frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WatchStatus {
    /// The yaw command of this frame.
    pub yaw: f32,
    /// Flying forward (false while the pilot holds a hover).
    pub forward: bool,
    /// Frames flown so far.
    pub frames: usize,
    /// Frames per second of the control loop over the last second (`None` in the first second).
    pub fps: Option<f64>,
    /// The drone's state (`None` in the simulator).
    pub drone: Option<Glance>,
}

/// Shows the flight to the person watching it. Called from the control loop, so it must
/// return at once (hand the drawing to another thread) and not allocate per call.
pub trait Watcher {
    /// Shows `obs` (the frame just steered) and `status`.
    fn show(&mut self, obs: &Observation, status: &WatchStatus) -> Result<()>;
}

/// Makes the view when the forward flight starts (it may take over the terminal); dropping it
/// ends the view.
pub type WatcherFactory = Box<dyn FnMut() -> Result<Box<dyn Watcher>>>;

/// The frame rate over windows of at least a second.
#[derive(Clone, Debug, Default)]
pub struct FrameRate {
    start: Option<Instant>,
    frames: u32,
    fps: Option<f64>,
}

impl FrameRate {
    /// A rate that knows no frame yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts a frame at `now`.
    pub fn frame(&mut self, now: Instant) {
        let Some(start) = self.start else {
            self.start = Some(now);
            return;
        };
        self.frames += 1;
        let elapsed = now.saturating_duration_since(start);
        if elapsed >= Duration::from_secs(1) {
            self.fps = Some(f64::from(self.frames) / elapsed.as_secs_f64());
            self.start = Some(now);
            self.frames = 0;
        }
    }

    /// Frames per second over the last full window.
    pub fn fps(&self) -> Option<f64> {
        self.fps
    }
}

/// Whether a view is due: true at most once every [`VIEW_PERIOD`].
#[derive(Clone, Copy, Debug, Default)]
pub struct ViewThrottle {
    last: Option<Instant>,
}

impl ViewThrottle {
    /// True (and the period restarts) when no view was due in the last [`VIEW_PERIOD`].
    pub fn due(&mut self, now: Instant) -> bool {
        if self
            .last
            .is_some_and(|t| now.saturating_duration_since(t) < VIEW_PERIOD)
        {
            return false;
        }
        self.last = Some(now);
        true
    }
}

/// A policy whose frames and commands are shown on a [`Watcher`] (at most every
/// [`VIEW_PERIOD`]), optionally paced at a control period (the simulator, which would otherwise
/// fly faster than anyone can watch).
pub struct Watched<'a> {
    policy: Box<dyn Policy + 'a>,
    view: Box<dyn Watcher + 'a>,
    drone: Option<StatusHandle>,
    forward: Option<ForwardFlag>,
    pace: Option<Duration>,
    next_tick: Option<Instant>,
    throttle: ViewThrottle,
    rate: FrameRate,
    frames: usize,
}

impl<'a> Watched<'a> {
    /// `policy` steering, shown on `view`.
    pub fn new(policy: Box<dyn Policy + 'a>, view: Box<dyn Watcher + 'a>) -> Self {
        Watched {
            policy,
            view,
            drone: None,
            forward: None,
            pace: None,
            next_tick: None,
            throttle: ViewThrottle::default(),
            rate: FrameRate::new(),
            frames: 0,
        }
    }

    /// Shows the drone's state read from `drone` and the forward switch `forward`.
    pub fn drone(mut self, drone: StatusHandle, forward: ForwardFlag) -> Self {
        self.drone = Some(drone);
        self.forward = Some(forward);
        self
    }

    /// Returns from each frame no sooner than `dt` after the previous one.
    pub fn paced(mut self, dt: Duration) -> Self {
        self.pace = Some(dt);
        self
    }
}

impl Policy for Watched<'_> {
    fn yaw(&mut self, obs: &Observation) -> Result<f32> {
        let yaw = self.policy.yaw(obs)?;
        self.frames += 1;
        let now = Instant::now();
        self.rate.frame(now);
        if self.throttle.due(now) {
            let status = WatchStatus {
                yaw,
                forward: self.forward.as_ref().is_none_or(ForwardFlag::is_on),
                frames: self.frames,
                fps: self.rate.fps(),
                drone: self.drone.as_ref().map(StatusHandle::glance),
            };
            self.view.show(obs, &status)?;
        }
        if let Some(dt) = self.pace {
            let tick = self.next_tick.map_or(now, |t| t + dt);
            let now = Instant::now();
            if tick > now {
                std::thread::sleep(tick - now);
            }
            // After a stall continue from now rather than rushing to catch up.
            self.next_tick = Some(tick.max(now));
        }
        Ok(yaw)
    }
}

/// A borrowed policy as a boxed one (for [`Watched::new`]).
pub struct Borrowed<'a>(pub &'a mut dyn Policy);

impl Policy for Borrowed<'_> {
    fn yaw(&mut self, obs: &Observation) -> Result<f32> {
        self.0.yaw(obs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::GrayFrame;

    struct Const(f32);
    impl Policy for Const {
        fn yaw(&mut self, _: &Observation) -> Result<f32> {
            Ok(self.0)
        }
    }

    struct Seen<'s>(&'s mut Vec<WatchStatus>);
    impl Watcher for Seen<'_> {
        fn show(&mut self, _: &Observation, s: &WatchStatus) -> Result<()> {
            self.0.push(*s);
            Ok(())
        }
    }

    #[test]
    fn the_view_is_shown_at_most_every_view_period() {
        let obs = Observation {
            index: 0,
            t_s: 0.0,
            frame: GrayFrame::new(4, 4),
            pose: None,
            heading_rad: None,
        };
        let mut seen = Vec::new();
        {
            let mut w = Watched::new(Box::new(Const(0.25)), Box::new(Seen(&mut seen)));
            let t0 = Instant::now();
            // 30 frames as fast as they come: the first is shown, then one per period.
            for _ in 0..30 {
                assert_eq!(w.yaw(&obs).unwrap(), 0.25);
            }
            assert!(t0.elapsed() < VIEW_PERIOD, "a fast machine");
        }
        assert_eq!(seen.len(), 1, "{seen:?}");
        assert_eq!(seen[0].frames, 1);
        assert_eq!(seen[0].yaw, 0.25);
        assert!(seen[0].forward && seen[0].drone.is_none() && seen[0].fps.is_none());
    }

    #[test]
    fn the_frame_rate_counts_intervals_over_a_second() {
        let t0 = Instant::now();
        let mut r = FrameRate::new();
        // 21 frames 50 ms apart: 20 intervals in 1.0 s.
        for i in 0..21 {
            r.frame(t0 + Duration::from_millis(50 * i));
        }
        let fps = r.fps().unwrap();
        assert!((fps - 20.0).abs() < 1e-9, "{fps}");
        let mut first = FrameRate::new();
        first.frame(t0);
        first.frame(t0 + Duration::from_millis(900));
        assert_eq!(first.fps(), None, "no full second yet");
    }
}
