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
    /// Candidate heading offsets from the goal heading, radians.
    offsets: Vec<f64>,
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
        Ok(OracleExpert {
            forest,
            settings: settings.clone(),
            near: Vec::new(),
            offsets,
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

    /// The free distance along heading `theta` from `(x, y)` against the gathered trunks.
    fn free_distance(&self, x: f64, y: f64, theta: f64, horizon: f64) -> f64 {
        let (dy, dx) = theta.sin_cos();
        let mut free = horizon;
        for &(cx, cy, r) in &self.near {
            let (px, py) = (cx - x, cy - y);
            let s = px * dx + py * dy;
            if s <= 0.0 {
                continue;
            }
            let e2 = px * px + py * py - s * s;
            let r2 = r * r;
            if e2 >= r2 {
                continue;
            }
            let d = (s - (r2 - e2).sqrt()).max(0.0);
            free = free.min(d);
        }
        free
    }

    /// The expert's yaw command in `[-1, 1]` at `pose`.
    pub fn command_at(&mut self, pose: &SimPose) -> f32 {
        let e = &self.settings.expert;
        let grow = self.settings.vehicle.radius_m + e.margin_m;
        let horizon = e.horizon_m;
        let max_r = self.forest.trunks.iter().map(|t| t.r).fold(0.0, f64::max);
        let reach = horizon + grow + max_r;
        let mut near = std::mem::take(&mut self.near);
        near.clear();
        self.forest
            .for_each_near(pose.x_m, pose.y_m, reach, |_, t| {
                near.push((t.x, t.y, t.r + grow))
            });
        self.near = near;
        let goal = self.goal_heading(pose);
        let heading = pose.heading_rad;
        let (goal_w, turn_w) = (e.goal_weight, e.turn_weight);
        let mut best = (f64::INFINITY, 0.0f64);
        for &off in &self.offsets {
            let theta = goal + off;
            let free = self.free_distance(pose.x_m, pose.y_m, theta, horizon);
            let turn = wrap_angle(theta - heading).abs();
            let cost = -free / horizon + goal_w * off.abs() + turn_w * turn;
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
