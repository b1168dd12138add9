//! The emulated drone's body in the forest: position, heading and speed from the motion it is
//! asked for, first-order speed response, and collisions with trunks.

use crate::geometry::{heading_axes, reduce_wrap_pi};

/// Where the drone is: the simulator's frame (x along the forest, y to the right of +x, heading
/// 0 = +x, positive clockwise seen from above) plus altitude above the ground.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// Position along the forest, metres.
    pub x_m: f64,
    /// Position across the forest, metres.
    pub y_m: f64,
    /// Altitude above the ground, metres.
    pub z_m: f64,
    /// Heading, radians, 0 = +x, positive turns right.
    pub heading_rad: f64,
}

/// What the flight controller asks of the body for the next step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BodyMotion {
    /// Wanted forward speed, m/s (body frame).
    pub forward_m_s: f64,
    /// Wanted rightward speed, m/s (body frame).
    pub right_m_s: f64,
    /// Wanted climb rate, m/s (positive up).
    pub climb_m_s: f64,
    /// Yaw rate, rad/s, positive clockwise seen from above.
    pub yaw_rate_rad_s: f64,
}

/// Trunks the drone can hit; the simulator's forest implements this.
pub trait Obstacles: Send + Sync {
    /// Whether a disc of `radius_m` centred at (`x_m`, `y_m`) touches a trunk.
    fn hits(&self, x_m: f64, y_m: f64, radius_m: f64) -> bool;
}

/// An empty world without trunks (rehearsals on open ground, tests of pure kinematics).
#[derive(Clone, Copy, Debug, Default)]
pub struct OpenGround;

impl Obstacles for OpenGround {
    fn hits(&self, _x_m: f64, _y_m: f64, _radius_m: f64) -> bool {
        false
    }
}

/// Physical constants of the emulated body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyParams {
    /// Time constant of the speed response to a new attitude, seconds.
    pub speed_tau_s: f64,
    /// Collision radius of the drone with its indoor hull, metres.
    pub radius_m: f64,
}

impl Default for BodyParams {
    fn default() -> Self {
        BodyParams {
            speed_tau_s: 0.3,
            radius_m: 0.30,
        }
    }
}

/// The body's state: pose and body-frame velocity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Body {
    /// Where it is.
    pub pose: Pose,
    /// Forward speed, m/s.
    pub forward_m_s: f64,
    /// Rightward speed, m/s.
    pub right_m_s: f64,
    /// Climb rate, m/s (positive up).
    pub climb_m_s: f64,
}

/// Longest single integration step; longer intervals are split so trunks are not skipped.
const MAX_STEP_S: f64 = 0.02;

impl Body {
    /// A body at rest on the ground at `pose` (its altitude is set to 0).
    pub fn at_rest(pose: Pose) -> Self {
        Body {
            pose: Pose { z_m: 0.0, ..pose },
            ..Body::default()
        }
    }

    /// Advances `dt_s` seconds towards `motion`; altitude is clamped to `[z_min_m, z_max_m]`.
    /// Returns true when the body touched a trunk (it then stops just before the contact).
    pub fn step(
        &mut self,
        dt_s: f64,
        motion: &BodyMotion,
        params: &BodyParams,
        z_range_m: (f64, f64),
        obstacles: &dyn Obstacles,
    ) -> bool {
        if dt_s <= 0.0 || !dt_s.is_finite() {
            return false;
        }
        let steps = (dt_s / MAX_STEP_S).ceil().max(1.0) as usize;
        let h = dt_s / steps as f64;
        let k = 1.0 - (-h / params.speed_tau_s.max(1e-3)).exp();
        for _ in 0..steps {
            self.forward_m_s += (motion.forward_m_s - self.forward_m_s) * k;
            self.right_m_s += (motion.right_m_s - self.right_m_s) * k;
            self.climb_m_s = motion.climb_m_s;
            let before = self.pose;
            let p = &mut self.pose;
            p.heading_rad = reduce_wrap_pi(p.heading_rad + motion.yaw_rate_rad_s * h);
            let (forward, right) = heading_axes(p.heading_rad);
            let moved = (forward * self.forward_m_s + right * self.right_m_s) * h;
            p.x_m += moved.x;
            p.y_m += moved.y;
            p.z_m = (p.z_m + self.climb_m_s * h).clamp(z_range_m.0, z_range_m.1.max(z_range_m.0));
            if p.z_m > 0.0 && obstacles.hits(p.x_m, p.y_m, params.radius_m) {
                // Back to the last free position, in contact within one sub-step.
                self.pose.x_m = before.x_m;
                self.pose.y_m = before.y_m;
                self.stop();
                return true;
            }
        }
        false
    }

    /// Stops all horizontal and vertical motion at once.
    pub fn stop(&mut self) {
        self.forward_m_s = 0.0;
        self.right_m_s = 0.0;
        self.climb_m_s = 0.0;
    }
}

impl Obstacles for crate::sim::Forest {
    fn hits(&self, x_m: f64, y_m: f64, radius_m: f64) -> bool {
        self.nearest_surface(x_m, y_m, radius_m + 1.0)
            .is_some_and(|(surface, _)| surface < radius_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Wall(f64);
    impl Obstacles for Wall {
        fn hits(&self, x_m: f64, _y_m: f64, radius_m: f64) -> bool {
            x_m + radius_m >= self.0
        }
    }

    #[test]
    fn forward_motion_reaches_speed_along_heading() {
        let mut b = Body::at_rest(Pose {
            z_m: 1.0,
            ..Pose::default()
        });
        b.pose.z_m = 1.0;
        let m = BodyMotion {
            forward_m_s: 2.0,
            ..BodyMotion::default()
        };
        for _ in 0..100 {
            assert!(!b.step(0.05, &m, &BodyParams::default(), (0.0, 3.0), &OpenGround));
        }
        assert!((b.forward_m_s - 2.0).abs() < 1e-3);
        // 5 s at up to 2 m/s with a 0.3 s lag: 2 * (5 - 0.3) = 9.4 m.
        assert!((b.pose.x_m - 9.4).abs() < 0.05, "{}", b.pose.x_m);
        assert!(b.pose.y_m.abs() < 1e-9);
    }

    #[test]
    fn heading_a_quarter_turn_right_moves_along_plus_y() {
        let mut b = Body::at_rest(Pose {
            heading_rad: std::f64::consts::FRAC_PI_2,
            ..Pose::default()
        });
        b.pose.z_m = 1.0;
        b.forward_m_s = 1.0;
        let m = BodyMotion {
            forward_m_s: 1.0,
            ..BodyMotion::default()
        };
        b.step(1.0, &m, &BodyParams::default(), (0.0, 3.0), &OpenGround);
        assert!((b.pose.y_m - 1.0).abs() < 1e-9 && b.pose.x_m.abs() < 1e-9);
    }

    #[test]
    fn wall_stops_the_body() {
        let mut b = Body::at_rest(Pose::default());
        b.pose.z_m = 1.0;
        b.forward_m_s = 1.0;
        let m = BodyMotion {
            forward_m_s: 1.0,
            ..BodyMotion::default()
        };
        assert!(b.step(5.0, &m, &BodyParams::default(), (0.0, 3.0), &Wall(2.0)));
        assert!(b.pose.x_m <= 1.70 && b.pose.x_m >= 1.68, "{}", b.pose.x_m);
        assert_eq!(b.forward_m_s, 0.0);
    }

    #[test]
    fn forest_trunks_are_obstacles() {
        let settings = crate::sim::SimSettings::default();
        let forest = crate::sim::Forest::from_trunks(
            vec![crate::sim::Trunk::new(5.0, 50.0, 0.2)],
            &settings,
        );
        let Ok(forest) = forest else { panic!("forest") };
        assert!(forest.hits(4.6, 50.0, 0.3));
        assert!(!forest.hits(4.4, 50.0, 0.3));
        assert!(!forest.hits(5.0, 50.6, 0.3));
    }
}
