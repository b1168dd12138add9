//! Vehicle tests on hand-made forests: yaw convention, collision geometry, bounds, timeout.

use std::sync::Arc;

use sudav::flight::{Ending, Step, Vehicle};
use sudav::geometry::{Point2, Vector2};
use sudav::sim::{Forest, SimSettings, SimVehicle, Trunk};

fn short_settings() -> SimSettings {
    let mut s = SimSettings::default();
    s.forest.length_m = 10.0;
    s
}

/// Flies constant `yaw` until the flight ends; returns the vehicle.
fn fly_constant(trunks: Vec<Trunk>, settings: &SimSettings, yaw: f32) -> SimVehicle {
    let forest = Arc::new(Forest::from_trunks(trunks, settings).unwrap());
    let mut v = SimVehicle::new(forest, settings).unwrap();
    v.set_render_frames(false);
    for _ in 0..100_000 {
        v.observe().unwrap();
        if let Step::Done(_) = v.command(yaw).unwrap() {
            return v;
        }
    }
    panic!("flight did not end");
}

#[test]
fn positive_yaw_turns_right_towards_plus_y() {
    let settings = SimSettings::default();
    let forest = Arc::new(Forest::from_trunks(vec![], &settings).unwrap());
    let mut v = SimVehicle::new(forest, &settings).unwrap();
    v.set_render_frames(false);
    for _ in 0..10 {
        v.observe().unwrap();
        assert_eq!(v.command(1.0).unwrap(), Step::Continue);
    }
    let p = v.pose();
    // 10 steps of 1/15 s at 1.5 rad/s: heading 1.0 rad; the path curves towards +y.
    assert!((p.heading_rad - 1.0).abs() < 1e-9);
    assert!(p.y_m > 50.3 && p.x_m > 2.5, "{p:?}");
    // Straight flight moves 0.1 m per step along +x.
    let forest = Arc::new(Forest::from_trunks(vec![], &settings).unwrap());
    let mut v = SimVehicle::new(forest, &settings).unwrap();
    v.observe().unwrap();
    v.command(0.0).unwrap();
    assert!((v.pose().x_m - 2.1).abs() < 1e-12 && v.pose().y_m == 50.0);
}

#[test]
fn passes_a_trunk_just_beyond_contact_distance() {
    // Contact distance is 0.2 + 0.3 = 0.5 m; the path along y = 50 passes 0.55 m from the axis.
    let v = fly_constant(vec![Trunk::new(4.0, 50.55, 0.2)], &short_settings(), 0.0);
    let m = v.metrics();
    assert_eq!(m.ending, Some(Ending::ReachedEnd));
    assert!(m.success && m.collisions == 0);
    assert!(
        (m.min_clearance_m - 0.05).abs() < 1e-6,
        "{}",
        m.min_clearance_m
    );
    assert!((m.distance_x_m - 8.0).abs() < 0.11);
}

#[test]
fn collides_with_a_trunk_inside_contact_distance() {
    // 0.45 m from the axis: contact where (x - 4)^2 + 0.45^2 < 0.5^2, i.e. from x = 3.782.
    let v = fly_constant(vec![Trunk::new(4.0, 50.45, 0.2)], &short_settings(), 0.0);
    let m = v.metrics();
    assert_eq!(m.ending, Some(Ending::Collision));
    assert_eq!(m.collisions, 1);
    assert!(!m.success);
    assert!(
        m.end_x_m >= 3.782 && m.end_x_m < 3.782 + 0.1 + 1e-9,
        "{}",
        m.end_x_m
    );
    assert!(m.min_clearance_m < 0.0);
}

#[test]
fn leaving_the_side_of_the_forest_ends_the_flight() {
    let mut s = short_settings();
    s.forest.start_y_m = 0.45;
    s.forest.start_heading_deg = -90.0;
    let v = fly_constant(vec![], &s, 0.0);
    assert_eq!(v.ending(), Some(Ending::LeftForest));
    assert_eq!(v.metrics().frames, 5);
}

#[test]
fn timeout_ends_the_flight() {
    let mut s = SimSettings::default();
    s.vehicle.timeout_s = 1.0;
    let v = fly_constant(vec![], &s, 0.0);
    assert_eq!(v.ending(), Some(Ending::Timeout));
    assert_eq!(v.metrics().frames, 15);
}

#[test]
fn generated_forest_keeps_the_rules() {
    let s = SimSettings::default();
    let f = Forest::generate(3, &s).unwrap();
    assert_eq!(f.trunks.len(), 1000);
    for (i, a) in f.trunks.iter().enumerate() {
        assert!((0.10..0.30).contains(&a.r));
        assert!((0.0..200.0).contains(&a.x) && (0.0..100.0).contains(&a.y));
        assert!((a.x - 2.0).hypot(a.y - 50.0) - a.r >= 5.0);
        for b in &f.trunks[i + 1..] {
            assert!((a.x - b.x).hypot(a.y - b.y) >= a.r + b.r);
        }
    }
    let g = Forest::generate(3, &s).unwrap();
    assert_eq!(f.trunks, g.trunks);
    assert_ne!(f.trunks, Forest::generate(4, &s).unwrap().trunks);
}

#[test]
fn ray_casts_agree_with_brute_force() {
    let s = SimSettings::default();
    let f = Forest::generate(9, &s).unwrap();
    for k in 0..400 {
        let a = k as f64 * 0.137;
        let (ox, oy) = (10.0 + (k % 37) as f64 * 5.0, 3.0 + (k % 19) as f64 * 5.0);
        let (dy, dx) = a.sin_cos();
        let (origin, dir) = (Point2::new(ox, oy), Vector2::new(dx, dy));
        let grid = f.cast_ray(origin, dir, 60.0).map(|h| h.t);
        let brute = f
            .trunks
            .iter()
            .filter_map(|t| sudav::sim::forest::ray_circle(origin, dir, t.centre(), t.r))
            .filter(|&t| t <= 60.0)
            .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.min(t))));
        assert_eq!(grid, brute, "ray {k}");
    }
}
