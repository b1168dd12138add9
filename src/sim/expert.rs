//! The oracle expert: knows the trunks and steers to the free direction nearest the goal.
//!
//! Candidate headings around the goal heading (`+x`, bent towards the middle near the side edges)
//! are scored by how far the vehicle could fly along each before its disc, grown by a safety
//! margin, touches a trunk (clipped at a short horizon), minus penalties for leaving the goal
//! heading and for turning away from the current heading. The command turns towards the best
//! heading in proportion to the heading error. It depends on the pose only, so it can relabel any
//! recorded simulator frame.

use std::f64::consts::PI;
use std::sync::Arc;

use super::forest::Forest;
use super::settings::SimSettings;
use crate::flight::{Observation, Policy, SimPose};
use crate::{Error, Result};

/// The oracle expert; implements [`Policy`] from the observation's pose.
pub struct OracleExpert {
    forest: Arc<Forest>,
    settings: SimSettings,
    /// Workspace: `(x, y, grown radius)` of the trunks near the vehicle.
    near: Vec<(f64, f64, f64)>,
    /// Workspace: squared distance below which each gathered trunk blocks a path.
    limit2: Vec<f64>,
    /// Candidate heading offsets from the goal heading, radians.
    offsets: Vec<f64>,
    /// The largest trunk radius of the forest.
    max_r: f64,
}

impl OracleExpert {
    /// The expert for `forest` with the settings' vehicle and expert numbers.
    pub fn new(forest: Arc<Forest>, settings: &SimSettings) -> Result<OracleExpert> {
        settings.validate()?;
        let e = &settings.expert;
        let k = (e.span_deg / e.step_deg).floor() as i64;
        // Nearest the goal first, right before left: ties go to the candidate nearer the goal.
        let order = (0..=k).flat_map(|i| if i == 0 { vec![0] } else { vec![i, -i] });
        let offsets = order
            .map(|i| (i as f64 * e.step_deg).to_radians())
            .collect();
        let max_r = forest.trunks.iter().map(|t| t.r).fold(0.0, f64::max);
        Ok(OracleExpert {
            forest,
            settings: settings.clone(),
            near: Vec::new(),
            limit2: Vec::new(),
            offsets,
            max_r,
        })
    }

    /// The goal heading at `pose`: `+x`, turned towards the middle within the edge zones.
    pub fn goal_heading(&self, pose: &SimPose) -> f64 {
        let e = &self.settings.expert;
        let w = self.forest.width_m;
        let zone = e.edge_zone_m.min(w / 2.0);
        if zone <= 0.0 {
            return 0.0;
        }
        let max = e.edge_heading_deg.to_radians();
        if pose.y_m < zone {
            max * ((zone - pose.y_m) / zone).min(1.0)
        } else if pose.y_m > w - zone {
            -max * ((pose.y_m - (w - zone)) / zone).min(1.0)
        } else {
            0.0
        }
    }

    /// How far the vehicle flies, steering towards heading `theta` with this expert's own turn
    /// law and the vehicle's turn-rate limit, before its grown disc touches a gathered trunk
    /// (clipped at `horizon`). A trunk already inside its grown radius counts only once the
    /// vehicle comes closer to it than it starts.
    fn free_distance(&self, pose: &SimPose, theta: f64, horizon: f64) -> f64 {
        let v = &self.settings.vehicle;
        let gain = self.settings.expert.gain_per_rad;
        let step = self.settings.expert.rollout_step_m;
        let turn = v.yaw_rate_max_radps * step / v.speed_mps;
        let (mut x, mut y, mut h) = (pose.x_m, pose.y_m, pose.heading_rad);
        let steps = (horizon / step).ceil() as usize;
        for i in 1..=steps {
            let u = (gain * wrap_angle(theta - h)).clamp(-1.0, 1.0);
            h += u * turn;
            x += step * h.cos();
            y += step * h.sin();
            for (&(cx, cy, _), &lim2) in self.near.iter().zip(&self.limit2) {
                let d2 = (cx - x) * (cx - x) + (cy - y) * (cy - y);
                if d2 < lim2 {
                    return ((i - 1) as f64 * step).min(horizon);
                }
            }
        }
        horizon
    }

    /// The expert's yaw command in `[-1, 1]` at `pose`.
    pub fn command_at(&mut self, pose: &SimPose) -> f32 {
        let e = &self.settings.expert;
        let grow = self.settings.vehicle.radius_m + e.margin_m;
        let horizon = e.horizon_m;
        let reach = horizon + grow + self.max_r;
        let mut near = std::mem::take(&mut self.near);
        near.clear();
        self.forest
            .for_each_near(pose.x_m, pose.y_m, reach, |_, t| {
                near.push((t.x, t.y, t.r + grow))
            });
        self.near = near;
        let inner = self.settings.vehicle.radius_m;
        let (x, y) = (pose.x_m, pose.y_m);
        self.limit2.clear();
        for &(cx, cy, r) in &self.near {
            let d = (cx - x).hypot(cy - y);
            // Grown radius, or just inside the current distance when already that close (but
            // never below the true contact distance).
            let lim = r.min((d - 0.02).max(r - grow + inner));
            self.limit2.push(lim * lim);
        }
        let goal = self.goal_heading(pose);
        let heading = pose.heading_rad;
        let (goal_w, turn_w) = (e.goal_weight, e.turn_weight);
        let mut best = (f64::INFINITY, 0.0f64);
        for &off in &self.offsets {
            let theta = goal + off;
            let free = self.free_distance(pose, theta, horizon);
            let turn = wrap_angle(theta - heading).abs();
            let side = if off < 0.0 { e.side_bias } else { 0.0 };
            let cost = -free / horizon + goal_w * off.abs() + turn_w * turn + side;
            if cost < best.0 - 1e-12 {
                best = (cost, theta);
            }
        }
        let error = wrap_angle(best.1 - heading);
        (e.gain_per_rad * error).clamp(-1.0, 1.0) as f32
    }
}

impl Policy for OracleExpert {
    fn yaw(&mut self, obs: &Observation) -> Result<f32> {
        let pose = obs.pose.ok_or_else(|| {
            Error::invalid(
                format!("frame {}", obs.index),
                "the oracle expert needs the simulator's pose",
            )
        })?;
        Ok(self.command_at(&pose))
    }
}

/// `a` wrapped into `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}
