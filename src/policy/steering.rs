//! How a person's inputs become a smooth yaw command.
//!
//! Terminals report no key releases, only presses and auto-repeats, so a held arrow is a stream
//! of presses. Each press moves the command by a step; while presses keep coming the command
//! holds; when they stop for [`Steering::hold_s`] it glides back to zero at
//! [`Steering::decay_per_s`], so releasing the key straightens the flight without a jerk. A
//! joystick sets the command directly (no decay: the stick's own spring centres it).

/// The yaw command state of a person's steering.
#[derive(Clone, Debug, PartialEq)]
pub struct Steering {
    yaw: f32,
    last_input_s: f64,
    absolute: bool,
    /// Seconds without a steering key before the command starts to return to zero (covers a
    /// keyboard's auto-repeat delay).
    pub hold_s: f64,
    /// Rate of the return to zero, command units per second.
    pub decay_per_s: f64,
}

impl Default for Steering {
    fn default() -> Self {
        Steering {
            yaw: 0.0,
            last_input_s: 0.0,
            absolute: false,
            hold_s: 0.6,
            decay_per_s: 1.5,
        }
    }
}

impl Steering {
    /// Zero command, default hold and decay.
    pub fn new() -> Self {
        Self::default()
    }

    /// The current command in `[-1, 1]`.
    pub fn yaw(&self) -> f32 {
        self.yaw
    }

    /// A key press at time `t_s`: moves the command by `delta`.
    pub fn steer_by(&mut self, delta: f32, t_s: f64) {
        self.yaw = (self.yaw + delta).clamp(-1.0, 1.0);
        self.last_input_s = t_s;
        self.absolute = false;
    }

    /// A stick position at time `t_s`: sets the command (and stops the decay).
    pub fn steer_to(&mut self, yaw: f32, t_s: f64) {
        self.yaw = if yaw.is_finite() {
            yaw.clamp(-1.0, 1.0)
        } else {
            0.0
        };
        self.last_input_s = t_s;
        self.absolute = true;
    }

    /// Back to zero at once.
    pub fn centre(&mut self, t_s: f64) {
        self.yaw = 0.0;
        self.last_input_s = t_s;
    }

    /// Advances the return to zero up to time `t_s`.
    pub fn tick(&mut self, t_s: f64) {
        if self.absolute || self.yaw == 0.0 {
            return;
        }
        let since = t_s - self.last_input_s - self.hold_s;
        if since <= 0.0 {
            return;
        }
        // Decay from the value at the end of the hold, continuously in time.
        let step = (self.decay_per_s * since.min(1.0e6)) as f32;
        let mag = (self.yaw.abs() - step).max(0.0);
        self.yaw = mag.copysign(self.yaw);
        self.last_input_s = t_s - self.hold_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presses_accumulate_hold_then_decay_to_zero() {
        let mut s = Steering::new();
        s.steer_by(0.2, 0.0);
        s.steer_by(0.2, 0.05);
        assert!((s.yaw() - 0.4).abs() < 1e-6);
        s.tick(0.5); // within the hold
        assert!((s.yaw() - 0.4).abs() < 1e-6);
        s.tick(0.05 + 0.6 + 0.1); // 0.1 s of decay at 1.5/s
        assert!((s.yaw() - 0.25).abs() < 1e-5, "{}", s.yaw());
        s.tick(0.05 + 0.6 + 0.2); // another 0.1 s
        assert!((s.yaw() - 0.10).abs() < 1e-5, "{}", s.yaw());
        s.tick(10.0);
        assert_eq!(s.yaw(), 0.0);
    }

    #[test]
    fn clamps_and_stick_has_no_decay() {
        let mut s = Steering::new();
        for i in 0..20 {
            s.steer_by(-0.2, i as f64 * 0.03);
        }
        assert_eq!(s.yaw(), -1.0);
        s.steer_to(0.7, 1.0);
        s.tick(100.0);
        assert_eq!(s.yaw(), 0.7);
        s.steer_to(f32::NAN, 101.0);
        assert_eq!(s.yaw(), 0.0);
    }
}
