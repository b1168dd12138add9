//! Every number of the simulator: forest, vehicle, camera and expert, as one serde struct.

use super::lens::Lens;
use serde::{Deserialize, Serialize};

/// All simulator settings; missing fields in a JSON file take the defaults of `docs/simulator.md`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSettings {
    /// The forest: size, trunks, clearing, start pose.
    pub forest: ForestSettings,
    /// The vehicle: speed, control rate, turn rate, hull, limits.
    pub vehicle: VehicleSettings,
    /// The camera and the renderer.
    pub camera: CameraSettings,
    /// The oracle expert.
    pub expert: ExpertSettings,
    /// Randomise textures, light and trunk radii per forest (from the forest seed).
    pub variation: bool,
}

/// The forest's size and contents.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForestSettings {
    /// Length along x, metres (the goal is at x = length).
    pub length_m: f64,
    /// Width along y, metres.
    pub width_m: f64,
    /// Number of trunks.
    pub trunks: usize,
    /// Smallest trunk radius, metres.
    pub radius_min_m: f64,
    /// Largest trunk radius, metres.
    pub radius_max_m: f64,
    /// Radius of the trunk-free clearing around the start, metres.
    pub clearing_m: f64,
    /// Start position along x, metres.
    pub start_x_m: f64,
    /// Start position across, metres.
    pub start_y_m: f64,
    /// Start heading, degrees (0 = +x, positive = clockwise from above, towards +y).
    pub start_heading_deg: f64,
    /// Cell size of the uniform spatial grid, metres.
    pub grid_cell_m: f64,
}

/// The kinematic unicycle vehicle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleSettings {
    /// Constant forward speed, m/s.
    pub speed_mps: f64,
    /// Control period, seconds (one frame and one command per step).
    pub dt_s: f64,
    /// Yaw rate at command 1.0, rad/s.
    pub yaw_rate_max_radps: f64,
    /// Radius of the vehicle's disc, metres.
    pub radius_m: f64,
    /// Flight altitude (camera height above ground), metres.
    pub altitude_m: f64,
    /// The flight times out after this many seconds.
    pub timeout_s: f64,
}

/// The camera (by default the AR.Drone 2.0 front camera's 640 x 360 at 81 degrees) and the
/// renderer's look.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraSettings {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Horizontal field of view of the pinhole lens, degrees (a calibrated lens has its own).
    pub hfov_deg: f64,
    /// The lens: `"pinhole"`, `"ardrone_front"` (the drone's published calibration, with its
    /// barrel distortion) or `{"plumb_bob": {...}}`.
    pub lens: Lens,
    /// Trunks farther than this are not drawn (they are lost in the fog), metres.
    pub max_range_m: f64,
    /// Distance at which the fog hides half of a trunk's or the ground's contrast, metres.
    pub fog_half_m: f64,
    /// Anti-alias trunk edges with two rays per column.
    pub antialias: bool,
}

/// The oracle expert's steering rule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExpertSettings {
    /// Free distance beyond which a direction counts as fully free, metres.
    pub horizon_m: f64,
    /// Safety margin added to trunk radius plus vehicle radius, metres.
    pub margin_m: f64,
    /// Candidate headings span +-this around the goal heading, degrees.
    pub span_deg: f64,
    /// Spacing of the candidate headings, degrees.
    pub step_deg: f64,
    /// Cost per radian of a candidate's distance from the goal heading (in horizon units).
    pub goal_weight: f64,
    /// Cost per radian of a candidate's distance from the current heading (smoothness).
    pub turn_weight: f64,
    /// Yaw command per radian of heading error (clamped to [-1, 1]).
    pub gain_per_rad: f64,
    /// Within this distance of a side edge the goal heading turns towards the middle, metres.
    pub edge_zone_m: f64,
    /// Goal heading towards the middle right at the edge, degrees.
    pub edge_heading_deg: f64,
    /// Path step of the expert's look-ahead roll-outs, metres.
    pub rollout_step_m: f64,
    /// Cost added to candidate headings left of the goal: a trunk near the centre is then passed
    /// on the right unless the left is clearly freer, so the expert's choice (and the label a
    /// model must learn) does not flip sides on small offsets.
    pub side_bias: f64,
    /// Judge only what the camera sees (a depth profile across the field of view) and steer
    /// by a smooth rule on it, with the heading hold added; `None`: the look-ahead expert above.
    pub visible: Option<VisibleExpertSettings>,
    /// Plan two held turns ahead among the known trunks instead (`None`, the default: the rule
    /// of `visible`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<PlanSettings>,
}

/// The planning expert (`crate::sim::planner`): two held turns and a return to the goal
/// heading, scored by roll-outs of the vehicle's steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlanSettings {
    /// Know only the trunks the camera's depth rays hit (`false`: every trunk near).
    pub seen_only: bool,
    /// Depth rays across the field of view, with `seen_only`.
    pub columns: usize,
    /// Command levels in `[-1, 1]` for each of the two held turns.
    pub commands: usize,
    /// How long the first command is held, seconds.
    pub first_s: f64,
    /// How long the second command is held, seconds.
    pub second_s: f64,
    /// Added to the vehicle's radius and a trunk's for a plan's end, metres.
    pub hard_margin_m: f64,
    /// Cost of passing within the expert's `margin_m` beyond the hard limit (the squared depth
    /// into that zone, summed over the steps, in horizon units).
    pub clearance_weight: f64,
    /// Cost per radian of heading error to the goal, averaged along the plan.
    pub goal_weight: f64,
    /// Soft-min temperature over first commands (0: the best plan's first command).
    pub temperature: f64,
    /// Cost added to first commands left of straight, times the fraction of the straight plan
    /// that is blocked: a trunk dead ahead is passed on the right instead of the two sides'
    /// equal plans averaging to no turn.
    pub side_bias: f64,
    /// With `seen_only`: a plan's steps within this distance of the start that lie outside the
    /// field of view (where trunks are unknown) pay `unseen_weight`, metres.
    pub unseen_m: f64,
    /// The cost of a plan's steps in the unseen zone (their fraction of the steps, times this).
    pub unseen_weight: f64,
}

/// The most command levels of a plan's turns (`expert.plan.commands`): a frame scores their
/// square of plans.
pub const MAX_PLAN_COMMANDS: usize = 64;
/// The most vehicle steps in one plan of the planning expert (`expert.horizon_m` over a step).
pub const MAX_PLAN_STEPS: f64 = 2_000.0;
/// The most depth rays of the planning expert (`expert.plan.columns`).
pub const MAX_PLAN_COLUMNS: usize = 4096;

impl PlanSettings {
    /// Checks the planner's numbers; names the first field that is wrong.
    fn validate(&self) -> crate::Result<()> {
        for (name, value, least, most) in [
            ("expert.plan.commands", self.commands, 2, MAX_PLAN_COMMANDS),
            ("expert.plan.columns", self.columns, 2, MAX_PLAN_COLUMNS),
        ] {
            if !(least..=most).contains(&value) {
                return Err(crate::Error::invalid(
                    name,
                    format!("must lie in {least}..={most}, not {value}"),
                ));
            }
        }
        for (name, value) in [
            ("expert.plan.first_s", self.first_s),
            ("expert.plan.second_s", self.second_s),
            ("expert.plan.hard_margin_m", self.hard_margin_m),
            ("expert.plan.clearance_weight", self.clearance_weight),
            ("expert.plan.goal_weight", self.goal_weight),
            ("expert.plan.temperature", self.temperature),
            ("expert.plan.side_bias", self.side_bias),
            ("expert.plan.unseen_m", self.unseen_m),
            ("expert.plan.unseen_weight", self.unseen_weight),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(crate::Error::invalid(
                    name,
                    format!("must be a number >= 0, not {value}"),
                ));
            }
        }
        Ok(())
    }
}

impl Default for PlanSettings {
    fn default() -> Self {
        PlanSettings {
            seen_only: true,
            columns: 128,
            commands: 9,
            first_s: 0.5,
            second_s: 1.0,
            hard_margin_m: 0.1,
            clearance_weight: 1.0,
            goal_weight: 0.3,
            temperature: 0.02,
            side_bias: 0.05,
            unseen_m: 2.0,
            unseen_weight: 1.0,
        }
    }
}

/// The visible-only expert: its avoidance depends on the camera's depth profile alone.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisibleExpertSettings {
    /// Depth samples (rays) across the field of view.
    pub columns: usize,
    /// Candidate directions span +-this around the current heading, degrees.
    pub span_deg: f64,
    /// Soft-min temperature over candidate costs (0: hard minimum).
    pub temperature: f64,
    /// Cost per radian of a candidate's angle from straight ahead.
    pub straight_weight: f64,
    /// Cost added to candidates left of straight ahead, times how blocked straight ahead is.
    pub side_bias: f64,
    /// Trunk surfaces nearer than this count even outside the view, metres (0: none).
    pub peripheral_m: f64,
    /// The hold towards the goal is scaled by (free fraction of the goal direction)^this.
    pub gate_power: f64,
    /// The free fraction of the goal direction is the mean over directions within +-this of it,
    /// degrees, every `step_deg` (0: the one ray): a trunk crossing the goal direction then
    /// moves the gate in steps of a band, not from 1 to 0 at once.
    pub gate_band_deg: f64,
    /// Cost added to candidates on the other side from the one last chosen, times how blocked
    /// straight ahead is, in place of `side_bias` (0: none). The chosen side is kept until
    /// straight ahead and the goal direction are both free, so a trunk is passed on one side
    /// instead of the label flipping between sides as the view changes; the label then depends
    /// on the flight so far, and frames must be labelled in the order they were flown.
    pub side_memory: f64,
    /// The hold towards the goal is clamped to +-this, command units (0: no clamp beyond the
    /// command's own `[-1, 1]`). Far off the goal heading the unclamped hold is 1-2, so a gate
    /// jumping between 0 and 1 swings the label by that much; a clamp bounds the swing.
    pub hold_max: f64,
}

impl Default for VisibleExpertSettings {
    fn default() -> Self {
        VisibleExpertSettings {
            columns: 128,
            span_deg: 40.0,
            temperature: 0.1,
            straight_weight: 0.5,
            side_bias: 0.15,
            peripheral_m: 0.0,
            gate_power: 3.0,
            gate_band_deg: 0.0,
            side_memory: 0.0,
            hold_max: 0.0,
        }
    }
}

impl Default for ForestSettings {
    fn default() -> Self {
        ForestSettings {
            length_m: 200.0,
            width_m: 100.0,
            trunks: 1000,
            radius_min_m: 0.10,
            radius_max_m: 0.30,
            clearing_m: 5.0,
            start_x_m: 2.0,
            start_y_m: 50.0,
            start_heading_deg: 0.0,
            grid_cell_m: 3.0,
        }
    }
}

impl Default for VehicleSettings {
    fn default() -> Self {
        VehicleSettings {
            speed_mps: 1.5,
            dt_s: 1.0 / 15.0,
            yaw_rate_max_radps: 1.5,
            radius_m: 0.30,
            altitude_m: 1.5,
            timeout_s: 600.0,
        }
    }
}

impl CameraSettings {
    /// The horizontal field of view the frames show, degrees: `hfov_deg` for a pinhole, the
    /// calibration's along its principal row otherwise.
    pub fn view_hfov_deg(&self) -> f64 {
        self.lens
            .calibration(self.width, self.height)
            .and_then(|c| c.hfov_deg())
            .unwrap_or(self.hfov_deg)
    }

    /// The old default camera: a 320 x 240 pinhole at 92 degrees (Parrot's diagonal figure
    /// taken as horizontal), with which the first figures of BENCHMARKS.md were measured.
    pub fn pinhole_92() -> Self {
        CameraSettings {
            width: 320,
            height: 240,
            hfov_deg: 92.0,
            ..CameraSettings::default()
        }
    }
}

impl Default for CameraSettings {
    fn default() -> Self {
        CameraSettings {
            width: 640,
            height: 360,
            hfov_deg: 81.0,
            lens: Lens::Pinhole,
            max_range_m: 50.0,
            fog_half_m: 14.0,
            antialias: true,
        }
    }
}

impl Default for ExpertSettings {
    fn default() -> Self {
        ExpertSettings {
            horizon_m: 6.0,
            margin_m: 0.30,
            span_deg: 75.0,
            step_deg: 3.0,
            goal_weight: 0.2,
            turn_weight: 0.1,
            gain_per_rad: 2.0,
            edge_zone_m: 12.0,
            edge_heading_deg: 35.0,
            rollout_step_m: 0.2,
            side_bias: 0.15,
            visible: Some(VisibleExpertSettings::default()),
            plan: None,
        }
    }
}

/// The most trunks a forest may have (`forest.trunks`, `--trunks`).
pub const MAX_TRUNKS: usize = 1_000_000;
/// The longest side of a forest, metres.
pub const MAX_FOREST_M: f64 = 10_000.0;
/// The longest simulator step, seconds (`vehicle.dt_s`).
pub const MAX_DT_S: f64 = 1.0;
/// The longest flight before its timeout, seconds (`vehicle.timeout_s`).
pub const MAX_TIMEOUT_S: f64 = 86_400.0;
/// The widest gate band, degrees (`expert.visible.gate_band_deg`): each side of the goal
/// direction; wider only repeats the clamped edge directions, one ray each per frame.
pub const MAX_GATE_BAND_DEG: f64 = 180.0;
/// The most simulator steps of one flight (`vehicle.timeout_s / vehicle.dt_s`).
pub const MAX_STEPS: f64 = 10_000_000.0;
/// The largest fraction of the forest's area its trunks may cover (their mean disc area times
/// their number).
pub const MAX_TRUNK_COVER: f64 = 0.5;
/// The most cells of the forest's trunk grid.
pub const MAX_GRID_CELLS: f64 = 4_000_000.0;

impl SimSettings {
    /// Checks that the numbers make sense; names the first field that does not.
    pub fn validate(&self) -> crate::Result<()> {
        let f = &self.forest;
        let v = &self.vehicle;
        let c = &self.camera;
        let e = &self.expert;
        let positive = [
            ("forest.length_m", f.length_m),
            ("forest.width_m", f.width_m),
            ("forest.radius_min_m", f.radius_min_m),
            ("forest.grid_cell_m", f.grid_cell_m),
            ("vehicle.speed_mps", v.speed_mps),
            ("vehicle.dt_s", v.dt_s),
            ("vehicle.yaw_rate_max_radps", v.yaw_rate_max_radps),
            ("vehicle.radius_m", v.radius_m),
            ("vehicle.altitude_m", v.altitude_m),
            ("vehicle.timeout_s", v.timeout_s),
            ("camera.max_range_m", c.max_range_m),
            ("camera.fog_half_m", c.fog_half_m),
            ("expert.horizon_m", e.horizon_m),
            ("expert.step_deg", e.step_deg),
            ("expert.gain_per_rad", e.gain_per_rad),
            ("expert.rollout_step_m", e.rollout_step_m),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(crate::Error::invalid(
                    name,
                    format!("must be a positive number, not {value}"),
                ));
            }
        }
        let non_negative = [
            ("forest.clearing_m", f.clearing_m),
            ("expert.margin_m", e.margin_m),
            ("expert.span_deg", e.span_deg),
            ("expert.goal_weight", e.goal_weight),
            ("expert.turn_weight", e.turn_weight),
            ("expert.edge_zone_m", e.edge_zone_m),
            ("expert.edge_heading_deg", e.edge_heading_deg),
        ];
        if let Some(p) = &e.plan {
            p.validate()?;
            // Every plan is flown step by step to the horizon: a mistyped speed or horizon must
            // not ask for millions of steps a plan.
            let steps = e.horizon_m / (v.speed_mps * v.dt_s);
            if steps > MAX_PLAN_STEPS {
                return Err(crate::Error::invalid(
                    "expert.plan",
                    format!(
                        "expert.horizon_m {} at {} m a step (vehicle.speed_mps x vehicle.dt_s) \
                         makes {steps:.0} steps a plan, more than {MAX_PLAN_STEPS}",
                        e.horizon_m,
                        v.speed_mps * v.dt_s
                    ),
                ));
            }
        }
        let band = e.visible.as_ref().map_or(0.0, |v| v.gate_band_deg);
        let memory = e.visible.as_ref().map_or(0.0, |v| v.side_memory);
        let hold_max = e.visible.as_ref().map_or(0.0, |v| v.hold_max);
        let non_negative = non_negative.into_iter().chain([
            ("expert.visible.gate_band_deg", band),
            ("expert.visible.side_memory", memory),
            ("expert.visible.hold_max", hold_max),
        ]);
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(crate::Error::invalid(
                    name,
                    format!("must be a number >= 0, not {value}"),
                ));
            }
        }
        // Upper bounds: a mistyped number must not ask for years of steps or all the memory.
        let at_most = [
            ("forest.trunks", f.trunks as f64, MAX_TRUNKS as f64),
            ("forest.length_m", f.length_m, MAX_FOREST_M),
            ("forest.width_m", f.width_m, MAX_FOREST_M),
            ("vehicle.dt_s", v.dt_s, MAX_DT_S),
            ("vehicle.timeout_s", v.timeout_s, MAX_TIMEOUT_S),
            ("expert.visible.gate_band_deg", band, MAX_GATE_BAND_DEG),
        ];
        for (name, value, max) in at_most {
            if value > max {
                return Err(crate::Error::invalid(
                    name,
                    format!("must be at most {max}, not {value}"),
                ));
            }
        }
        let steps = v.timeout_s / v.dt_s;
        if steps > MAX_STEPS {
            return Err(crate::Error::invalid(
                "vehicle.dt_s",
                format!(
                    "{} s steps make {steps:.0} steps in vehicle.timeout_s {} s, more than {MAX_STEPS}",
                    v.dt_s, v.timeout_s
                ),
            ));
        }
        let cells = (f.length_m / f.grid_cell_m).ceil() * (f.width_m / f.grid_cell_m).ceil();
        if cells > MAX_GRID_CELLS {
            return Err(crate::Error::invalid(
                "forest.grid_cell_m",
                format!(
                    "{} makes {cells} grid cells over {} x {} m, more than {MAX_GRID_CELLS}",
                    f.grid_cell_m, f.length_m, f.width_m
                ),
            ));
        }
        if !(f.radius_max_m.is_finite() && f.radius_max_m >= f.radius_min_m) {
            return Err(crate::Error::invalid(
                "forest.radius_max_m",
                format!(
                    "must be >= radius_min_m ({}), not {}",
                    f.radius_min_m, f.radius_max_m
                ),
            ));
        }
        // Random placement of non-overlapping discs jams at about 55 % of the area: more is never
        // placed, and near it the placement spends minutes failing.
        let (a, b) = (f.radius_min_m, f.radius_max_m);
        let cover = f.trunks as f64 * std::f64::consts::PI * (a * a + a * b + b * b)
            / 3.0
            / (f.length_m * f.width_m);
        if cover > MAX_TRUNK_COVER {
            let most = (f.trunks as f64 * MAX_TRUNK_COVER / cover).floor();
            return Err(crate::Error::invalid(
                "forest.trunks",
                format!(
                    "{} trunks of radius {a}..{b} m would cover {:.0} % of the {} x {} m forest; \
                     at most {:.0} % can be placed apart (at most {most} such trunks)",
                    f.trunks,
                    cover * 100.0,
                    f.length_m,
                    f.width_m,
                    MAX_TRUNK_COVER * 100.0
                ),
            ));
        }
        if f.radius_max_m > f.grid_cell_m {
            return Err(crate::Error::invalid(
                "forest.grid_cell_m",
                format!(
                    "must be >= radius_max_m ({}), not {}",
                    f.radius_max_m, f.grid_cell_m
                ),
            ));
        }
        for (name, value, limit) in [
            ("forest.start_x_m", f.start_x_m, f.length_m),
            ("forest.start_y_m", f.start_y_m, f.width_m),
        ] {
            if !(value.is_finite() && (0.0..=limit).contains(&value)) {
                return Err(crate::Error::invalid(
                    name,
                    format!("must lie in 0..={limit}, not {value}"),
                ));
            }
        }
        if !f.start_heading_deg.is_finite() {
            return Err(crate::Error::invalid(
                "forest.start_heading_deg",
                "must be finite",
            ));
        }
        if !(16..=4096).contains(&c.width) || !(16..=4096).contains(&c.height) {
            return Err(crate::Error::invalid(
                "camera size",
                format!(
                    "{} x {} must lie within 16..=4096 on each side",
                    c.width, c.height
                ),
            ));
        }
        if !(c.hfov_deg.is_finite() && c.hfov_deg > 1.0 && c.hfov_deg < 170.0) {
            return Err(crate::Error::invalid(
                "camera.hfov_deg",
                format!("must lie in 1..170, not {}", c.hfov_deg),
            ));
        }
        if let Some(cal) = c.lens.calibration(c.width, c.height) {
            cal.validate()?;
            if cal.hfov_deg().is_none() {
                return Err(crate::Error::invalid(
                    "camera.lens",
                    "the distortion folds over inside the image",
                ));
            }
        }
        Ok(())
    }
}
