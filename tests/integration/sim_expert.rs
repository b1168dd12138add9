//! Oracle expert tests: a wall with a gap, mirror symmetry, determinism, label from pose only.

use std::sync::Arc;

use sudav::flight::{Ending, NoRecorder, Observation, Policy, SimPose};
use sudav::image::GrayFrame;
use sudav::sim::settings::PlanSettings;
use sudav::sim::{self, Forest, OracleExpert, SimSettings, Trunk};

#[test]
fn expert_flies_through_the_gap_in_a_wall() {
    let visible = SimSettings::default();
    let mut lookahead = SimSettings::default();
    lookahead.expert.visible = None;
    for s in [visible, lookahead, planning(true), planning(false)] {
        through_the_gap(s);
    }
}

/// The default settings with the planning expert, knowing the trunks seen or every trunk.
fn planning(seen_only: bool) -> SimSettings {
    let mut s = SimSettings::default();
    s.expert.plan = Some(PlanSettings {
        seen_only,
        ..PlanSettings::default()
    });
    s
}

fn through_the_gap(mut s: SimSettings) {
    s.forest.length_m = 30.0;
    // A wall of trunks across x = 15 from y = 35 to 65, with a 2.6 m gap centred on y = 54.
    let trunks: Vec<Trunk> = (0..=60)
        .map(|i| Trunk::new(15.0, 35.0 + 0.5 * i as f64, 0.2))
        .filter(|t| (t.y - 54.0).abs() > 1.3)
        .collect();
    let forest = Arc::new(Forest::from_trunks(trunks, &s).unwrap());
    let mut expert = OracleExpert::new(forest.clone(), &s).unwrap();
    let flight = sim::fly(forest, &s, &mut expert, &mut NoRecorder, false).unwrap();
    assert_eq!(
        flight.metrics.ending,
        Some(Ending::ReachedEnd),
        "{:?}",
        flight.metrics
    );
    let crossing = flight.path.iter().find(|p| p.0 >= 15.0).unwrap();
    assert!(
        (crossing.1 - 54.0).abs() < 1.3,
        "crossed the wall at y = {}",
        crossing.1
    );
    // Smooth, not bang-bang: the flight is not all full-deflection commands.
    assert!(flight.metrics.mean_abs_yaw < 0.5);
}

#[test]
fn mirrored_forest_mirrored_command() {
    // The side bias deliberately breaks the symmetry (near-centred trunks are passed on the
    // right); without it the expert's command must mirror exactly.
    let mut visible = SimSettings::default();
    if let Some(v) = visible.expert.visible.as_mut() {
        v.side_bias = 0.0;
    }
    let mut lookahead = SimSettings::default();
    lookahead.expert.visible = None;
    lookahead.expert.side_bias = 0.0;
    let unbiased = |seen_only| {
        let mut s = planning(seen_only);
        s.expert.plan.as_mut().unwrap().side_bias = 0.0;
        s
    };
    for s in [visible, lookahead, unbiased(true), unbiased(false)] {
        mirrored(s);
    }
}

fn mirrored(s: SimSettings) {
    let forest = Arc::new(Forest::generate(7, &s).unwrap());
    let mirror = Arc::new(forest.mirrored_y());
    let mut a = OracleExpert::new(forest.clone(), &s).unwrap();
    let mut b = OracleExpert::new(mirror, &s).unwrap();
    let mut nonzero = 0;
    for k in 0..200 {
        let p = SimPose {
            x_m: 5.0 + k as f64 * 0.93,
            y_m: 3.0 + (k * 37 % 94) as f64,
            heading_rad: ((k * 13 % 21) as f64 - 10.0) * 0.08,
        };
        if forest.nearest_surface(p.x_m, p.y_m, 0.7).is_some() {
            continue;
        }
        let q = SimPose {
            y_m: 100.0 - p.y_m,
            heading_rad: -p.heading_rad,
            ..p
        };
        let (ua, ub) = (a.command_at(&p), b.command_at(&q));
        assert!((ua + ub).abs() < 1e-3, "pose {p:?}: {ua} vs mirrored {ub}");
        if ua.abs() > 0.05 {
            nonzero += 1;
        }
    }
    assert!(nonzero > 10, "only {nonzero} poses steered");
}

#[test]
fn visible_expert_judges_only_what_the_camera_sees() {
    let s = SimSettings::default();
    assert!(
        s.expert.visible.is_some(),
        "the visible expert is the default"
    );
    let pose = SimPose {
        x_m: 20.0,
        y_m: 50.0,
        heading_rad: 0.2,
    };
    let parts = |trunks: Vec<Trunk>| {
        let forest = Arc::new(Forest::from_trunks(trunks, &s).unwrap());
        let mut e = OracleExpert::new(forest, &s).unwrap();
        let p = e.visible_parts(&pose).unwrap();
        assert_eq!(p.command() as f32, e.command_at(&pose));
        p
    };
    // Open space: no avoidance, the whole hold back towards +x (2.0 per radian of heading).
    let open = parts(vec![]);
    assert!(
        open.avoid.abs() < 1e-9 && (open.gate - 1.0).abs() < 1e-9,
        "{open:?}"
    );
    assert!((open.hold + 0.4).abs() < 1e-9, "{open:?}");
    // A trunk behind the vehicle, or beside it out of the field of view, changes nothing.
    let unseen = parts(vec![
        Trunk::new(17.0, 50.0, 0.3),
        Trunk::new(20.3, 52.0, 0.2),
    ]);
    assert_eq!(unseen, open);
    // A trunk dead ahead at 3 m: avoid it (to the right, the side bias), and hold back less
    // towards the goal direction, which it blocks.
    let ahead = parts(vec![Trunk::new(
        20.0 + 3.0 * 0.2f64.cos(),
        50.0 + 3.0 * 0.2f64.sin(),
        0.2,
    )]);
    assert!(ahead.avoid > 0.1, "{ahead:?}");
    assert!(ahead.gate < 0.9, "{ahead:?}");
    // The gate is how free the goal direction is, to the gate power (3 by default).
    assert!(open.free == 1.0 && ahead.free < 1.0, "{ahead:?}");
    assert!((ahead.gate - ahead.free.powi(3)).abs() < 1e-12, "{ahead:?}");
    // The look-ahead expert has no parts.
    let mut l = s.clone();
    l.expert.visible = None;
    let forest = Arc::new(Forest::from_trunks(vec![], &l).unwrap());
    assert!(OracleExpert::new(forest, &l)
        .unwrap()
        .visible_parts(&pose)
        .is_none());
}

/// The free fraction of the goal direction as a trunk 3 m ahead slides across it in 2 cm steps
/// (from 1.5 m left to 1.5 m right):
/// the largest change between neighbouring positions, and the values.
fn free_as_a_trunk_crosses(band_deg: f64) -> (f64, Vec<f64>) {
    let mut s = SimSettings::default();
    s.expert.visible.as_mut().unwrap().gate_band_deg = band_deg;
    let pose = SimPose {
        x_m: 20.0,
        y_m: 50.0,
        heading_rad: 0.0,
    };
    let free: Vec<f64> = (-75..=75)
        .map(|k| {
            let trunk = Trunk::new(23.0, 50.0 + k as f64 * 0.02, 0.2);
            let forest = Arc::new(Forest::from_trunks(vec![trunk], &s).unwrap());
            let mut e = OracleExpert::new(forest, &s).unwrap();
            e.visible_parts(&pose).unwrap().free
        })
        .collect();
    let jump = free
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max);
    (jump, free)
}

#[test]
fn a_gate_band_smooths_the_gate_as_a_trunk_crosses_the_goal_direction() {
    // One ray (the default): as the trunk enters the ray's swept disc (the vehicle's 0.3 m
    // radius and the 0.3 m margin) the free distance drops from the 6 m horizon to about the
    // trunk's 3 m at once, between two positions 2 cm apart.
    let (ray_jump, ray) = free_as_a_trunk_crosses(0.0);
    assert!(ray_jump > 0.4, "{ray:?}");
    // +-9 degrees (7 rays 3 degrees, 16 cm at 3 m, apart): the rays meet the trunk one at a
    // time, so each jump is about a seventh as large.
    let (band_jump, band) = free_as_a_trunk_crosses(9.0);
    assert!(
        band_jump < ray_jump / 3.0,
        "{band_jump} vs {ray_jump}: {band:?}"
    );
    // Both see the trunk dead ahead and the open forest far to the side alike.
    for f in [&ray, &band] {
        assert_eq!(f[0], 1.0, "{f:?}");
        assert_eq!(f[150], 1.0, "{f:?}");
        assert!(f[75] < 0.55, "{f:?}");
    }
    // A band is a setting like any other: negative is refused by name.
    let mut s = SimSettings::default();
    s.expert.visible.as_mut().unwrap().gate_band_deg = -1.0;
    let err = s.validate().unwrap_err().to_string();
    assert!(err.contains("expert.visible.gate_band_deg"), "{err}");
    // So is a mistyped huge one, which would cast a ray a step for every 3 degrees of it.
    s.expert.visible.as_mut().unwrap().gate_band_deg = 1e12;
    let err = s.validate().unwrap_err().to_string();
    assert!(
        err.contains("expert.visible.gate_band_deg") && err.contains("at most"),
        "{err}"
    );
}

#[test]
fn a_hold_max_clamps_the_hold_and_the_policy_clamps_it_alike() {
    // Heading 0.6 rad left of the goal (+x), open forest: the hold is -2.0 x 0.6 = -1.2.
    let pose = SimPose {
        x_m: 20.0,
        y_m: 50.0,
        heading_rad: 0.6,
    };
    let parts_with = |max: f64, heading_rad: f64| {
        let mut s = SimSettings::default();
        s.expert.visible.as_mut().unwrap().hold_max = max;
        let forest = Arc::new(Forest::from_trunks(vec![], &s).unwrap());
        OracleExpert::new(forest, &s)
            .unwrap()
            .visible_parts(&SimPose {
                heading_rad,
                ..pose
            })
            .unwrap()
    };
    let free = parts_with(0.0, 0.6);
    assert!((free.hold + 1.2).abs() < 1e-12, "{free:?}");
    let capped = parts_with(0.5, 0.6);
    assert_eq!(capped.hold, -0.5, "{capped:?}");
    assert_eq!((capped.avoid, capped.gate), (free.avoid, free.gate));
    // Near the goal heading the cap changes nothing: 0.1 rad gives -0.2 either way.
    let p = parts_with(0.5, 0.1);
    assert!((p.hold + 0.2).abs() < 1e-12, "{p:?}");
    // The policy's hold of the same gain and maximum gives the same values.
    let hold = sudav::policy::HeadingHold {
        max: Some(0.5),
        ..sudav::policy::HeadingHold::towards_zero(2.0)
    };
    assert_eq!(hold.command(0.6), -0.5);
    assert_eq!(hold.command(-0.6), 0.5);
    assert!((hold.command(0.1) + 0.2).abs() < 1e-6);
    assert!((sudav::policy::HeadingHold::towards_zero(2.0).command(0.6) + 1.2).abs() < 1e-6);
    // A negative maximum is refused by name.
    let mut s = SimSettings::default();
    s.expert.visible.as_mut().unwrap().hold_max = -0.5;
    let err = s.validate().unwrap_err().to_string();
    assert!(err.contains("expert.visible.hold_max"), "{err}");
}

#[test]
fn label_depends_on_the_pose_only() {
    let s = SimSettings::default();
    let forest = Arc::new(Forest::generate(8, &s).unwrap());
    let mut expert = OracleExpert::new(forest, &s).unwrap();
    let obs = |index, pose| Observation {
        index,
        t_s: 0.0,
        frame: GrayFrame::new(0, 0),
        pose: Some(pose),
        heading_rad: None,
    };
    let p = SimPose {
        x_m: 60.0,
        y_m: 41.0,
        heading_rad: 0.3,
    };
    let first = expert.yaw(&obs(0, p)).unwrap();
    for k in 0..20 {
        let other = SimPose {
            x_m: 10.0 + k as f64,
            y_m: 20.0 + 3.0 * k as f64,
            heading_rad: -0.5,
        };
        expert.yaw(&obs(k + 1, other)).unwrap();
    }
    assert_eq!(first, expert.yaw(&obs(99, p)).unwrap());
    assert!(expert
        .yaw(&Observation {
            pose: None,
            ..obs(3, p)
        })
        .is_err());
}

#[test]
fn expert_flight_is_deterministic_and_reaches_the_end() {
    let s = SimSettings::default();
    let (_, a) = sim::fly_expert(21, &s, &mut NoRecorder, false).unwrap();
    let (_, b) = sim::fly_expert(21, &s, &mut NoRecorder, false).unwrap();
    assert_eq!(a.path, b.path);
    assert_eq!(a.metrics.ending, Some(Ending::ReachedEnd));
    assert!(a.metrics.min_clearance_m > 0.0);
}

/// The visible expert's avoidance at each of `poses` in turn, with `side_memory` `memory`,
/// in a forest of one trunk 3 m ahead of x = 20.
fn avoid_along(memory: f64, poses: &[SimPose]) -> Vec<f64> {
    let mut s = SimSettings::default();
    s.expert.visible.as_mut().unwrap().side_memory = memory;
    let forest = Arc::new(Forest::from_trunks(vec![Trunk::new(23.0, 50.0, 0.2)], &s).unwrap());
    let mut e = OracleExpert::new(forest, &s).unwrap();
    poses
        .iter()
        .map(|p| e.visible_parts(p).unwrap().avoid)
        .collect()
}

#[test]
fn side_memory_keeps_the_side_chosen_until_the_way_is_free() {
    let at = |y_m: f64, x_m: f64| SimPose {
        x_m,
        y_m,
        heading_rad: 0.0,
    };
    // The trunk a little right of straight ahead (y grows to the right at heading 0) is passed
    // on the left, and the trunk dead ahead on the right (the side bias).
    let (beside, centred, clear) = (at(49.4, 20.0), at(50.0, 20.0), at(50.0, 30.0));
    let alone = avoid_along(0.0, &[beside, centred]);
    assert!(alone[0] < -0.1 && alone[1] > 0.1, "{alone:?}");
    // Without memory the label depends on the pose alone, whatever came before.
    assert_eq!(avoid_along(0.0, &[centred]), vec![alone[1]]);
    // With memory, the side chosen beside the trunk is kept when it comes dead ahead.
    let kept = avoid_along(0.15, &[beside, centred]);
    assert_eq!(kept[0], alone[0], "the first choice is the same");
    assert!(kept[1] < -0.1, "{kept:?}");
    // Until the way is free: past the trunk (straight ahead and the goal direction free), the
    // memory is gone and dead ahead is passed on the right again.
    let after = avoid_along(0.15, &[beside, clear, centred]);
    assert_eq!(after[1], 0.0);
    assert_eq!(after[2], alone[1], "{after:?}");
    // Its setting is checked like any other.
    let mut s = SimSettings::default();
    s.expert.visible.as_mut().unwrap().side_memory = f64::NAN;
    let err = s.validate().unwrap_err().to_string();
    assert!(err.contains("expert.visible.side_memory"), "{err}");
}

#[test]
fn the_planner_passes_a_trunk_ahead_and_knows_only_what_it_sees() {
    let pose = SimPose {
        x_m: 20.0,
        y_m: 50.0,
        heading_rad: 0.0,
    };
    let command = |s: &SimSettings, trunks: Vec<Trunk>| {
        let forest = Arc::new(Forest::from_trunks(trunks, s).unwrap());
        let mut e = OracleExpert::new(forest, s).unwrap();
        assert!(e.visible_parts(&pose).is_none(), "a planner has no parts");
        e.command_at(&pose)
    };
    for seen_only in [true, false] {
        let s = planning(seen_only);
        // Open space at the goal heading: every plan is free, and the symmetric costs of the
        // turns either way cancel in the soft-min.
        let open = command(&s, vec![]);
        assert!(open.abs() < 1e-6, "{open}");
        // A trunk 3 m dead ahead: a clear turn to the right (the side bias).
        let ahead = command(&s, vec![Trunk::new(23.0, 50.0, 0.2)]);
        assert!(ahead > 0.3, "{ahead}");
        // A trunk just right of the way is passed on the left (a negative command), and the
        // trunk just left on the right.
        let right = command(&s, vec![Trunk::new(23.0, 50.6, 0.2)]);
        let left = command(&s, vec![Trunk::new(23.0, 49.4, 0.2)]);
        assert!(right < -0.1 && left > 0.1, "{right} {left}");
        // A trunk beside the vehicle out of the camera's view, on the side a plan turns to.
        let beside = vec![Trunk::new(23.0, 50.6, 0.2), Trunk::new(21.0, 48.5, 0.3)];
        let with_beside = command(&s, beside);
        if seen_only {
            assert_eq!(with_beside, right, "an unseen trunk changed the plan");
        } else {
            assert!(with_beside > right, "{with_beside} vs {right}");
        }
    }
    // Its numbers are checked like any other setting.
    let mut s = planning(true);
    s.expert.plan.as_mut().unwrap().commands = 1;
    let err = s.validate().unwrap_err().to_string();
    assert!(err.contains("expert.plan.commands"), "{err}");
    let mut s = planning(true);
    s.expert.plan.as_mut().unwrap().goal_weight = f64::NAN;
    let err = s.validate().unwrap_err().to_string();
    assert!(err.contains("expert.plan.goal_weight"), "{err}");
    // A crawl that would fly a million steps a plan is refused too (6 m at 6 mm a step is 1000).
    let mut s = planning(true);
    s.vehicle.speed_mps = 0.09;
    assert!(s.validate().is_ok());
    s.vehicle.speed_mps = 0.0001;
    let err = s.validate().unwrap_err().to_string();
    assert!(
        err.contains("expert.plan") && err.contains("steps a plan"),
        "{err}"
    );
}
