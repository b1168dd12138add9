//! The planning expert: a search over two held turns and a return to the goal heading, judged
//! by roll-outs of the vehicle's own steps among the trunks it knows.
//!
//! Each plan holds a first command for `first_s`, a second for `second_s`, then steers back to
//! the goal heading with the expert's gain, to `horizon_m` of path. A plan is scored by how far
//! it flies before its disc, grown by `hard_margin_m`, touches a known trunk or leaves the forest
//! (in horizon units), less a penalty for passing within the expert's `margin_m` of that, and the
//! mean heading error to the goal along it. The command is the soft-min over first commands of
//! the best plan each starts, the left ones paying `side_bias` times how blocked holding the
//! heading is (so a trunk dead ahead is passed on the right, not averaged into no turn).
//!
//! With `seen_only` the known trunks are those the camera's depth rays hit, so the command
//! depends on the view (and the heading, through the goal), and the steps of a plan within
//! `unseen_m` that lie outside the start's field of view pay `unseen_weight`: the trunks there
//! are unknown, not absent.

use super::expert::{goal_heading_at, soft_min};
use super::forest::Forest;
use super::settings::{PlanSettings, SimSettings};
use crate::flight::SimPose;
use crate::geometry::{heading_axes, wrap_pi, Point2};

/// Workspace and settings of the planning expert.
pub struct Planner {
    settings: SimSettings,
    plan: PlanSettings,
    /// The first and second commands of the plans.
    levels: Vec<f64>,
    /// Known trunks near the vehicle: `(x, y, hard limit, soft limit)` of the centre distance.
    near: Vec<(f64, f64, f64, f64)>,
    /// Indices of the trunks the rays hit this frame.
    seen: Vec<usize>,
    /// Best cost of the plans starting with each first command.
    first_costs: Vec<f64>,
    /// Half the camera's horizontal field of view, radians.
    half_fov: f64,
    /// The depth rays' angles from straight ahead, radians (with `seen_only`).
    ray_angles: Vec<f64>,
}

impl Planner {
    /// The planner with `plan`'s numbers and the vehicle and expert settings of `settings`.
    pub fn new(settings: &SimSettings, plan: &PlanSettings) -> Planner {
        let n = plan.commands.max(2);
        let levels = (0..n)
            .map(|i| -1.0 + 2.0 * i as f64 / (n - 1) as f64)
            .collect();
        // The view's numbers are fixed: a calibrated lens's field of view is found once here,
        // not every frame.
        let half_fov = settings.camera.view_hfov_deg().to_radians() / 2.0;
        let tan_half = half_fov.tan();
        let columns = plan.columns.max(2);
        let ray_angles = (0..columns)
            .map(|c| {
                let px = (c as f64 + 0.5) / columns as f64 * 2.0 - 1.0;
                (px * tan_half).atan()
            })
            .collect();
        Planner {
            settings: settings.clone(),
            plan: plan.clone(),
            levels,
            near: Vec::new(),
            seen: Vec::new(),
            first_costs: Vec::new(),
            half_fov,
            ray_angles,
        }
    }

    /// The planned yaw command in `[-1, 1]` at `pose` in `forest`.
    pub fn command(&mut self, forest: &Forest, pose: &SimPose) -> f64 {
        self.gather(forest, pose);
        let v = &self.settings.vehicle;
        let turn = v.yaw_rate_max_radps * v.dt_s;
        let step = v.speed_mps * v.dt_s;
        let steps = (self.settings.expert.horizon_m / step).ceil().max(1.0) as usize;
        let first = (self.plan.first_s / v.dt_s).round() as usize;
        let second = first + (self.plan.second_s / v.dt_s).round() as usize;
        // How blocked holding the heading is: the left side pays the side bias times this.
        let (_, straight) = self.cost(forest, pose, [0.0, 0.0], [first, second], steps, turn);
        let left_pays = self.plan.side_bias * (1.0 - straight);
        self.first_costs.clear();
        for &u1 in &self.levels {
            let mut best = f64::INFINITY;
            for &u2 in &self.levels {
                let (cost, _) = self.cost(forest, pose, [u1, u2], [first, second], steps, turn);
                best = best.min(cost);
            }
            self.first_costs
                .push(best + if u1 < 0.0 { left_pays } else { 0.0 });
        }
        soft_min(&self.levels, &self.first_costs, self.plan.temperature).clamp(-1.0, 1.0)
    }

    /// The known trunks near `pose`, with their limits.
    fn gather(&mut self, forest: &Forest, pose: &SimPose) {
        let e = &self.settings.expert;
        let radius = self.settings.vehicle.radius_m;
        let hard = radius + self.plan.hard_margin_m;
        let soft = hard + e.margin_m;
        let reach = e.horizon_m + soft + self.settings.forest.radius_max_m;
        self.seen.clear();
        if self.plan.seen_only {
            let origin = Point2::new(pose.x_m, pose.y_m);
            for &a in &self.ray_angles {
                let (dir, _) = heading_axes(pose.heading_rad + a);
                if let Some(hit) = forest.cast_ray(origin, dir, reach) {
                    self.seen.push(hit.trunk);
                }
            }
        } else {
            let seen = &mut self.seen;
            forest.for_each_near(pose.x_m, pose.y_m, reach, |i, _| seen.push(i));
        }
        self.seen.sort_unstable();
        self.seen.dedup();
        self.near.clear();
        for t in self.seen.iter().map(|&i| &forest.trunks[i]) {
            // A trunk already inside its hard limit counts only once the vehicle comes closer
            // to it than it starts (never below contact), so a graze in progress does not block
            // every plan.
            let d = (t.x - pose.x_m).hypot(t.y - pose.y_m);
            let lim = (t.r + hard).min((d - 0.02).max(t.r + radius));
            self.near.push((t.x, t.y, lim, t.r + soft));
        }
    }

    /// The cost of the plan holding `u[0]` to step `until[0]`, `u[1]` to step `until[1]`, then
    /// steering to the goal heading, over `steps` steps of `turn` radians at full command, and
    /// the fraction of the steps it flies.
    fn cost(
        &self,
        forest: &Forest,
        pose: &SimPose,
        u: [f64; 2],
        until: [usize; 2],
        steps: usize,
        turn: f64,
    ) -> (f64, f64) {
        let v = &self.settings.vehicle;
        let e = &self.settings.expert;
        let step = v.speed_mps * v.dt_s;
        let width = forest.width_m;
        let (mut x, mut y, mut h) = (pose.x_m, pose.y_m, pose.heading_rad);
        let mut close = 0.0;
        let mut off_goal = 0.0;
        let mut unseen = 0.0;
        let (x0, y0, h0) = (pose.x_m, pose.y_m, pose.heading_rad);
        let unseen_m2 = if self.plan.seen_only {
            self.plan.unseen_m * self.plan.unseen_m
        } else {
            0.0
        };
        let mut flown = steps;
        'path: for i in 1..=steps {
            let cmd = if i <= until[0] {
                u[0]
            } else if i <= until[1] {
                u[1]
            } else {
                let goal = goal_heading_at(e, width, y);
                (e.gain_per_rad * wrap_pi(goal - h)).clamp(-1.0, 1.0)
            };
            h += cmd * turn;
            x += step * h.cos();
            y += step * h.sin();
            off_goal += wrap_pi(goal_heading_at(e, width, y) - h).abs();
            let (dx, dy) = (x - x0, y - y0);
            if dx * dx + dy * dy < unseen_m2 && wrap_pi(dy.atan2(dx) - h0).abs() > self.half_fov {
                unseen += 1.0;
            }
            if !(0.0..=width).contains(&y) {
                flown = i - 1;
                break;
            }
            for &(cx, cy, hard, soft) in &self.near {
                let d2 = (cx - x) * (cx - x) + (cy - y) * (cy - y);
                if d2 < soft * soft {
                    let d = d2.sqrt();
                    if d < hard {
                        flown = i - 1;
                        break 'path;
                    }
                    let c = (soft - d) / (soft - hard).max(1e-9);
                    close += c * c;
                }
            }
        }
        let survived = flown as f64 / steps as f64;
        let cost = -survived
            + self.plan.clearance_weight * close / steps as f64
            + self.plan.goal_weight * off_goal / steps as f64
            + self.plan.unseen_weight * unseen / steps as f64;
        (cost, survived)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A planner in an empty forest with the default settings, and the plan's defaults but for
    /// `seen_only`, `unseen_m` and `unseen_weight`.
    fn planner(seen_only: bool, unseen_m: f64, unseen_weight: f64) -> (Planner, Forest) {
        let settings = SimSettings::default();
        let plan = PlanSettings {
            seen_only,
            unseen_m,
            unseen_weight,
            ..PlanSettings::default()
        };
        let forest = Forest::from_trunks(Vec::new(), &settings).unwrap();
        (Planner::new(&settings, &plan), forest)
    }

    #[test]
    fn the_unseen_cost_counts_the_steps_near_and_out_of_view() {
        // A full turn held for the whole horizon, in open space: 0.1 m and 0.1 rad a step
        // (1.5 m/s, 1.5 rad/s, 15 steps a second), 60 steps to 6 m. After i steps at heading
        // k * 0.1 (k = 1..i) the vehicle is at 0.1 * sum(e^(i k 0.1)) from the start: at a
        // bearing of (i + 1) * 0.05 rad and a distance of 0.1 * sin(0.05 i) / sin(0.05) m. With
        // `unseen_m` 1.2, the distance is under 1.2 m for i <= 12 (bearing at most 0.65 rad,
        // inside the 81 degree view's 0.707) and for i >= 50 (bearing 2.55-3.05 rad, outside).
        // So 11 of the 60 steps are unseen, and nothing else in the cost depends on the weight.
        let s = SimSettings::default();
        let turn = s.vehicle.yaw_rate_max_radps * s.vehicle.dt_s;
        assert!((s.vehicle.speed_mps * s.vehicle.dt_s - 0.1).abs() < 1e-12);
        assert!((turn - 0.1).abs() < 1e-12);
        assert_eq!(s.expert.horizon_m, 6.0);
        assert!((s.camera.view_hfov_deg() - 81.0).abs() < 1e-9);
        let pose = SimPose {
            x_m: 20.0,
            y_m: 50.0,
            heading_rad: 0.0,
        };
        let cost = |seen_only: bool, weight: f64, u: f64| {
            let (p, forest) = planner(seen_only, 1.2, weight);
            p.cost(&forest, &pose, [u, u], [60, 60], 60, turn)
        };
        for u in [1.0, -1.0] {
            let (free, survived) = cost(true, 0.0, u);
            assert_eq!(survived, 1.0);
            let (paid, _) = cost(true, 3.0, u);
            assert!(
                (paid - free - 3.0 * 11.0 / 60.0).abs() < 1e-12,
                "{paid} {free}"
            );
            // Knowing every trunk, nothing is unknown: the weight costs nothing.
            assert_eq!(cost(false, 3.0, u).0, cost(false, 0.0, u).0);
        }
        // Straight ahead every step stays in view.
        assert_eq!(cost(true, 3.0, 0.0).0, cost(true, 0.0, 0.0).0);
    }

    #[test]
    fn far_off_the_goal_the_unseen_cost_softens_the_turn_back() {
        // Open space: only the goal and the unseen side pull on the plans.
        let command = |seen_only: bool, weight: f64, heading_rad: f64| {
            let (mut p, forest) = planner(seen_only, 2.0, weight);
            let pose = SimPose {
                x_m: 20.0,
                y_m: 50.0,
                heading_rad,
            };
            p.command(&forest, &pose)
        };
        // 0.6 rad off, the turn back stays in view: the cost changes nothing.
        let near = command(true, 1.0, 0.6);
        assert!(near < -0.3, "{near}");
        assert_eq!(near, command(true, 0.0, 0.6));
        // 1.5 rad off, a hard turn back sweeps through ground the camera has not seen within
        // 2 m: the cost makes it gentler, and without it (or knowing every trunk) it is hard.
        let free = command(true, 0.0, 1.5);
        let paid = command(true, 1.0, 1.5);
        assert!(free < -0.6 && paid < -0.3, "{free} {paid}");
        assert!(paid - free > 0.2, "{free} {paid}");
        assert_eq!(command(false, 1.0, 1.5), free);
    }
}
