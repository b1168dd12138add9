//! The oracle expert: knows the trunks and steers to the free direction nearest the goal.
//!
//! Two rules, chosen by [`ExpertSettings::visible`](super::settings::ExpertSettings):
//!
//! - **Visible-only (the default).** The expert judges what the camera sees: a depth profile
//!   of `columns` rays across the field of view. Candidate directions within `+-span_deg` of
//!   straight ahead are scored by how far the vehicle's disc, grown by the safety margin, could
//!   fly straight along each before touching a seen trunk surface (clipped at the horizon), plus
//!   a cost for leaving straight ahead and, when straight ahead is blocked, for the left side
//!   (so a centred trunk is passed on the right). The avoidance is the soft-min of those
//!   candidates (a smooth function of the view), less the same soft-min in open space; the hold
//!   back towards the goal heading is scaled by a *gate*, how free the goal direction is in the
//!   view (to the power `gate_power`). The command is `clamp(gate * hold + avoid)`: its parts
//!   depend on the view (and the hold on the heading), which is what makes it learnable from
//!   images (`dagger` learns the avoidance and the gate apart; see `crate::app::dagger`).
//! - **Look-ahead.** Candidate headings around the goal heading (`+x`, bent towards the middle
//!   near the side edges) are scored by how far the vehicle could fly along each, steering with
//!   its own turn law, before its grown disc touches any trunk (clipped at a short horizon),
//!   minus penalties for leaving the goal heading and for turning away from the current heading.
//!   The command turns towards the best heading in proportion to the heading error. It also
//!   uses trunks the camera cannot see, and its choice of side flips on small changes, so models
//!   learn it badly (BENCHMARKS.md).
//!
//! Both depend on the pose only, so they can relabel any recorded simulator frame. The one
//! exception is the visible-only rule with `side_memory`: it keeps the side it chose until the
//! way is free again, so its label also depends on the frames before, which must be labelled in
//! the order they were flown, by one expert per flight.

use std::sync::Arc;

use super::forest::Forest;
use super::planner::Planner;
use super::settings::{ExpertSettings, SimSettings};
use crate::flight::{Observation, Policy, SimPose};
use crate::geometry::{heading_axes, wrap_pi, Point2, Vector2};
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
    /// Workspace of the visible-only rule: obstacle points `(ahead, right)` in the body frame.
    points: Vec<Vector2<f64>>,
    /// Workspace of the visible-only rule: candidate angles from straight ahead, radians.
    rel: Vec<f64>,
    /// Workspace of the visible-only rule: candidate costs.
    costs: Vec<f64>,
    /// The side the visible-only rule chose last while straight ahead was blocked (`-1` left,
    /// `+1` right, `0` none), kept with `side_memory` until the way is free again.
    side: f64,
    /// The planning rule, when the settings ask for it.
    planner: Option<Planner>,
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
            points: Vec::new(),
            rel: Vec::new(),
            costs: Vec::new(),
            side: 0.0,
            planner: e.plan.as_ref().map(|p| Planner::new(settings, p)),
        })
    }

    /// The goal heading at `pose`: `+x`, turned towards the middle within the edge zones.
    pub fn goal_heading(&self, pose: &SimPose) -> f64 {
        goal_heading_at(&self.settings.expert, self.forest.width_m, pose.y_m)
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
            let u = (gain * wrap_pi(theta - h)).clamp(-1.0, 1.0);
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
        if let Some(planner) = &mut self.planner {
            return planner.command(&self.forest, pose) as f32;
        }
        if self.settings.expert.visible.is_some() {
            return self.visible_command(pose);
        }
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
            let turn = wrap_pi(theta - heading).abs();
            let side = if off < 0.0 { e.side_bias } else { 0.0 };
            let cost = -free / horizon + goal_w * off.abs() + turn_w * turn + side;
            if cost < best.0 - 1e-12 {
                best = (cost, theta);
            }
        }
        let error = wrap_pi(best.1 - heading);
        (e.gain_per_rad * error).clamp(-1.0, 1.0) as f32
    }
}

impl OracleExpert {
    /// The visible-only rule: the heading hold towards the goal plus an avoidance that depends
    /// on the camera's depth profile alone (the soft-min over candidate directions of how far
    /// each is free, less the same soft-min in open space).
    fn visible_command(&mut self, pose: &SimPose) -> f32 {
        let Some(parts) = self.visible_parts(pose) else {
            return 0.0;
        };
        parts.command() as f32
    }

    /// The visible-only rule's parts at `pose` (`None` for the look-ahead and the planning
    /// experts).
    pub fn visible_parts(&mut self, pose: &SimPose) -> Option<VisibleParts> {
        if self.planner.is_some() {
            return None;
        }
        let vis = self.settings.expert.visible.clone()?;
        let e = &self.settings.expert;
        let cam = &self.settings.camera;
        let grow = self.settings.vehicle.radius_m + e.margin_m;
        let horizon = e.horizon_m;
        let tan_half = (cam.view_hfov_deg().to_radians() / 2.0).tan();
        let (x, y, h) = (pose.x_m, pose.y_m, pose.heading_rad);
        let origin = Point2::new(x, y);
        self.points.clear();
        let columns = vis.columns.max(2);
        let range = horizon + grow;
        for c in 0..columns {
            let px = (c as f64 + 0.5) / columns as f64 * 2.0 - 1.0;
            let a = (px * tan_half).atan();
            let (dir, _) = heading_axes(h + a);
            if let Some(hit) = self.forest.cast_ray(origin, dir, range) {
                self.points
                    .push(Vector2::new(hit.t * a.cos(), hit.t * a.sin()));
            }
        }
        if vis.peripheral_m > 0.0 {
            let reach = vis.peripheral_m + self.max_r;
            let (ahead, right) = heading_axes(h);
            let points = &mut self.points;
            self.forest.for_each_near(x, y, reach, |_, t| {
                let to_axis = t.centre() - origin;
                let d = to_axis.x.hypot(to_axis.y);
                if d - t.r < vis.peripheral_m && d > 1e-9 {
                    // The nearest point of the trunk's surface, in the body frame.
                    let surface = to_axis * ((d - t.r) / d);
                    points.push(Vector2::new(surface.dot(&ahead), surface.dot(&right)));
                }
            });
        }
        let k = (vis.span_deg / e.step_deg).floor() as i64;
        self.rel.clear();
        self.rel
            .extend((-k..=k).map(|i| (i as f64 * e.step_deg).to_radians()));
        let straight_free = free_along(&self.points, 0.0, grow, horizon);
        let blocked = 1.0 - straight_free / horizon;
        // The side that pays, and how much: the one away from a kept choice, else the left.
        let (against, weight) = if vis.side_memory > 0.0 && self.side != 0.0 {
            (-self.side, vis.side_memory)
        } else {
            (-1.0, vis.side_bias)
        };
        self.costs.clear();
        for &a in &self.rel {
            let free = free_along(&self.points, a, grow, horizon);
            let side = if a * against > 0.0 {
                weight * blocked
            } else {
                0.0
            };
            self.costs
                .push(-free / horizon + vis.straight_weight * a.abs() + side);
        }
        let best = soft_min(&self.rel, &self.costs, vis.temperature);
        // The same rule in open space (every direction free) gives the offset to take away.
        for (c, &a) in self.costs.iter_mut().zip(&self.rel) {
            *c = -1.0 + vis.straight_weight * a.abs();
        }
        let open = soft_min(&self.rel, &self.costs, vis.temperature);
        let goal = self.goal_heading(pose);
        let to_goal = wrap_pi(goal - h);
        let span = vis.span_deg.to_radians();
        let goal_dir = to_goal.clamp(-span, span);
        // Band 0 is the one ray: a sum of one term over 1, the same value bit for bit.
        let band = (vis.gate_band_deg / e.step_deg).floor() as i64;
        let step = e.step_deg.to_radians();
        let goal_free = (-band..=band)
            .map(|i| {
                let a = (goal_dir + i as f64 * step).clamp(-span, span);
                free_along(&self.points, a, grow, horizon)
            })
            .sum::<f64>()
            / (2 * band + 1) as f64;
        let free = (goal_free / horizon).clamp(0.0, 1.0);
        if vis.side_memory > 0.0 {
            if blocked > 0.0 && best.abs() >= step / 2.0 {
                self.side = best.signum();
            } else if blocked <= 0.0 && free >= 1.0 {
                self.side = 0.0;
            }
        }
        Some(VisibleParts {
            avoid: e.gain_per_rad * (best - open),
            gate: free.powf(vis.gate_power),
            free,
            hold: clamp_hold(e.gain_per_rad * to_goal, vis.hold_max),
        })
    }
}

/// `hold` clamped to `+-max` (0: as it is; `expert.visible.hold_max`).
fn clamp_hold(hold: f64, max: f64) -> f64 {
    if max > 0.0 {
        hold.clamp(-max, max)
    } else {
        hold
    }
}

/// The visible-only expert's command in parts: `clamp(gate * hold + avoid)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VisibleParts {
    /// The avoidance, a function of the depth profile alone (command units).
    pub avoid: f64,
    /// How much of the hold towards the goal is let through, in `[0, 1]`: `free` to the power
    /// `gate_power`.
    pub gate: f64,
    /// How free the goal direction is in the view, in `[0, 1]` (free distance over the horizon).
    pub free: f64,
    /// The hold towards the goal heading (command units, unclamped).
    pub hold: f64,
}

impl VisibleParts {
    /// The command these parts make, clamped to `[-1, 1]`.
    pub fn command(&self) -> f64 {
        (self.gate * self.hold + self.avoid).clamp(-1.0, 1.0)
    }
}

/// The goal heading at `y_m` across a forest `width_m` wide: `+x`, turned towards the middle
/// within the edge zones.
pub(super) fn goal_heading_at(e: &ExpertSettings, width_m: f64, y_m: f64) -> f64 {
    let zone = e.edge_zone_m.min(width_m / 2.0);
    if zone <= 0.0 {
        return 0.0;
    }
    let max = e.edge_heading_deg.to_radians();
    if y_m < zone {
        max * ((zone - y_m) / zone).min(1.0)
    } else if y_m > width_m - zone {
        -max * ((y_m - (width_m - zone)) / zone).min(1.0)
    } else {
        0.0
    }
}

/// How far the vehicle's grown disc can fly straight along body angle `a` before it touches an
/// obstacle point, clipped at `horizon`.
fn free_along(points: &[Vector2<f64>], a: f64, grow: f64, horizon: f64) -> f64 {
    let (ahead, right) = heading_axes(a);
    let g2 = grow * grow;
    let mut free = horizon;
    for p in points {
        let along = p.dot(&ahead);
        let lat = p.dot(&right);
        if along > 0.0 && lat * lat < g2 {
            free = free.min((along - (g2 - lat * lat).sqrt()).max(0.0));
        }
    }
    free
}

/// The cost-weighted mean of `values`: weights `exp(-(cost - min) / t)` (the minimum's value
/// when `t` is 0).
pub(super) fn soft_min(values: &[f64], costs: &[f64], t: f64) -> f64 {
    let (mut best, mut at) = (f64::INFINITY, 0.0);
    for (&v, &c) in values.iter().zip(costs) {
        if c < best {
            (best, at) = (c, v);
        }
    }
    if t <= 0.0 {
        return at;
    }
    let (mut num, mut den) = (0.0, 0.0);
    for (&v, &c) in values.iter().zip(costs) {
        let w = (-(c - best) / t).exp();
        num += w * v;
        den += w;
    }
    num / den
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
