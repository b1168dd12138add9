//! Renderer tests: determinism, pinhole geometry of a trunk dead ahead, left/right convention,
//! mirror symmetry (on the 320 x 240 pinhole at 92 degrees, whose numbers are easy to check by
//! hand), the default camera's size, and the calibrated lens's geometry.

use sha2::{Digest, Sha256};
use sudav::flight::SimPose;
use sudav::image::GrayFrame;
use sudav::sim::settings::CameraSettings;
use sudav::sim::{Forest, Lens, Renderer, SimSettings, Trunk, ARDRONE_FRONT};

/// Settings with the 320 x 240 pinhole camera at 92 degrees.
fn pinhole_320() -> SimSettings {
    SimSettings {
        camera: CameraSettings::pinhole_92(),
        ..SimSettings::default()
    }
}

fn render(forest: &Forest, settings: &SimSettings, pose: SimPose) -> (GrayFrame, Renderer) {
    let mut r = Renderer::new(
        &settings.camera,
        settings.vehicle.altitude_m,
        &forest.appearance,
    )
    .unwrap();
    let mut frame = GrayFrame::new(1, 1);
    r.render(forest, &pose, &mut frame);
    (frame, r)
}

fn pose(x: f64, y: f64, heading_deg: f64) -> SimPose {
    SimPose {
        x_m: x,
        y_m: y,
        heading_rad: heading_deg.to_radians(),
    }
}

fn frames_hash(seed: u64, variation: bool) -> [u8; 32] {
    let settings = SimSettings {
        variation,
        ..SimSettings::default()
    };
    let forest = Forest::generate(seed, &settings).unwrap();
    let mut r = Renderer::new(
        &settings.camera,
        settings.vehicle.altitude_m,
        &forest.appearance,
    )
    .unwrap();
    let mut frame = GrayFrame::new(320, 240);
    let mut hash = Sha256::new();
    for i in 0..20 {
        r.render(
            &forest,
            &pose(
                2.0 + 3.0 * i as f64,
                50.0 + i as f64 * 0.3,
                i as f64 * 7.0 - 60.0,
            ),
            &mut frame,
        );
        hash.update(&frame.data);
    }
    hash.finalize().into()
}

#[test]
fn same_seed_same_frames_other_seed_other_frames() {
    for variation in [false, true] {
        let a = frames_hash(11, variation);
        assert_eq!(a, frames_hash(11, variation));
        assert_ne!(a, frames_hash(12, variation));
    }
    assert_ne!(frames_hash(11, false), frames_hash(11, true));
}

#[test]
fn frame_has_the_camera_size_and_is_not_flat() {
    let settings = SimSettings::default();
    let forest = Forest::generate(1, &settings).unwrap();
    let (frame, _) = render(&forest, &settings, pose(2.0, 50.0, 0.0));
    assert_eq!(
        (frame.width, frame.height, frame.data.len()),
        (640, 360, 640 * 360)
    );
    let mean = frame.data.iter().map(|&v| v as f64).sum::<f64>() / frame.data.len() as f64;
    let var = frame
        .data
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / frame.data.len() as f64;
    assert!(var.sqrt() > 10.0, "frame contrast {}", var.sqrt());
}

/// Expected image width in pixels of a trunk of radius `r` whose axis lies `d` ahead on the
/// optical axis: its angular half-width is asin(r / d), so it spans |x| < f tan(asin(r / d)).
fn pinhole_width(f: f64, r: f64, d: f64) -> f64 {
    2.0 * f * (r / d).asin().tan()
}

#[test]
fn trunk_dead_ahead_has_the_pinhole_width_and_grows_when_near() {
    let settings = pinhole_320();
    let empty = Forest::from_trunks(vec![], &settings).unwrap();
    let mut last_width = 0.0;
    for (d, r) in [(20.0, 0.3), (10.0, 0.3), (5.0, 0.2), (2.0, 0.1)] {
        let forest = Forest::from_trunks(vec![Trunk::new(2.0 + d, 50.0, r)], &settings).unwrap();
        let (frame, renderer) = render(&forest, &settings, pose(2.0, 50.0, 0.0));
        let (bg, _) = render(&empty, &settings, pose(2.0, 50.0, 0.0));
        let f = renderer.focal_px();
        assert!((f - 160.0 / 46f64.to_radians().tan()).abs() < 1e-9);
        let expected = pinhole_width(f, r, d);
        let measured: f32 = renderer.coverage().iter().sum();
        assert!(
            (measured as f64 - expected).abs() <= 1.0,
            "d {d}: {measured} px, pinhole {expected}"
        );
        assert!(measured > last_width);
        last_width = measured;
        // The centre columns are fully covered; the two middle ones at depth d - r.
        for c in 158..162 {
            assert_eq!(renderer.coverage()[c], 1.0);
        }
        for c in 159..161 {
            let depth = renderer.column_depth()[c] as f64;
            assert!(
                depth >= d - r - 1e-4 && depth < d - r + 0.005,
                "d {d}: depth {depth}"
            );
        }
        // The trunk stands on the ground at depth d - r: rows above its base differ from the
        // empty forest in the centre column, rows below it are the same ground.
        let base = 120.0 + f * 1.5 / (d - r);
        let differ = (0..240)
            .filter(|&row| frame.get(160, row) != bg.get(160, row))
            .count();
        assert!(
            (differ as f64 - base.min(240.0)).abs() <= 2.0,
            "d {d}: {differ} rows, base {base}"
        );
        // Columns clear of the trunk are exactly the empty forest.
        let half = expected / 2.0 + 1.0;
        for c in (0..320).filter(|&c| ((c as f64 + 0.5) - 160.0).abs() > half) {
            for row in 0..240 {
                assert_eq!(frame.get(c, row), bg.get(c, row), "column {c} row {row}");
            }
        }
    }
}

#[test]
fn a_trunk_on_the_right_side_of_the_forest_is_on_the_right_of_the_image() {
    // At heading 0 the vehicle's right is +y.
    let settings = pinhole_320();
    let forest = Forest::from_trunks(vec![Trunk::new(10.0, 53.0, 0.3)], &settings).unwrap();
    let (_, r) = render(&forest, &settings, pose(2.0, 50.0, 0.0));
    let cols: Vec<usize> = (0..320).filter(|&c| r.coverage()[c] > 0.0).collect();
    assert!(
        !cols.is_empty() && cols.iter().all(|&c| c > 160),
        "{cols:?}"
    );
    // Its position: tan(bearing) = 3 / 8 maps to column 160 + f * 3 / 8.
    let centre = cols.iter().sum::<usize>() as f64 / cols.len() as f64 + 0.5;
    assert!(
        (centre - (160.0 + r.focal_px() * 3.0 / 8.0)).abs() < 2.0,
        "centre {centre}"
    );
    // Turned right (positive heading) towards it, it moves to the middle of the image.
    let (_, r2) = render(
        &forest,
        &settings,
        pose(2.0, 50.0, (3.0f64 / 8.0).atan().to_degrees()),
    );
    assert_eq!(r2.coverage()[160], 1.0);
}

#[test]
fn mirrored_forest_renders_a_mirrored_frame() {
    let settings = pinhole_320();
    let forest = Forest::generate(5, &settings).unwrap();
    let mirror = forest.mirrored_y();
    let other = Forest::generate(6, &settings).unwrap();
    for (x, y, h) in [(2.0, 50.0, 0.0), (40.0, 37.0, 12.0), (120.0, 71.5, -25.0)] {
        let (a, ra) = render(&forest, &settings, pose(x, y, h));
        let (b, rb) = render(&mirror, &settings, pose(x, 100.0 - y, -h));
        let (c, _) = render(&other, &settings, pose(x, y, h));
        let mismatched = (0..320)
            .filter(|&col| {
                let (da, db) = (ra.column_depth()[col], rb.column_depth()[319 - col]);
                !(da == db || (da - db).abs() < 1e-3)
            })
            .count();
        assert!(mismatched <= 2, "{mismatched} columns differ in depth");
        // Pixel by pixel, up to textures: block means of the mirrored frame match.
        let block_diff = |p: &GrayFrame, q: &GrayFrame, flip: bool| {
            let mut total = 0.0;
            for by in 0..15 {
                for bx in 0..20 {
                    let (mut s, mut t) = (0.0, 0.0);
                    for yy in 0..16 {
                        for xx in 0..16 {
                            let col = bx * 16 + xx;
                            s += p.get(col, by * 16 + yy) as f64;
                            t += q.get(if flip { 319 - col } else { col }, by * 16 + yy) as f64;
                        }
                    }
                    total += (s - t).abs() / 256.0;
                }
            }
            total / 300.0
        };
        let mirrored = block_diff(&a, &b, true);
        let unrelated = block_diff(&a, &c, false);
        assert!(
            mirrored < 10.0 && mirrored * 1.8 < unrelated,
            "mirrored {mirrored}, unrelated {unrelated}"
        );
    }
}

#[test]
fn rendering_reuses_the_frame_buffer() {
    let settings = pinhole_320();
    let forest = Forest::generate(2, &settings).unwrap();
    let mut r = Renderer::new(&settings.camera, 1.5, &forest.appearance).unwrap();
    let mut frame = GrayFrame::new(320, 240);
    let ptr = frame.data.as_ptr();
    r.render(&forest, &pose(30.0, 50.0, 5.0), &mut frame);
    assert_eq!(ptr, frame.data.as_ptr());
}

#[test]
fn the_default_camera_is_the_drones_640_by_360_at_81_degrees() {
    let settings = SimSettings::default();
    let forest = Forest::from_trunks(vec![], &settings).unwrap();
    let (frame, r) = render(&forest, &settings, pose(2.0, 50.0, 0.0));
    assert_eq!((frame.width, frame.height), (640, 360));
    assert!((r.focal_px() - 320.0 / 40.5f64.to_radians().tan()).abs() < 1e-9);
}

/// The column (OpenCV convention, pixel centres at integers) where the calibrated lens shows the
/// undistorted normalised x `x_u` in row `v`, by bisection on the calibration.
fn lens_column(x_u: f64, v: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 639.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if ARDRONE_FRONT.pixel_ray(mid, v).unwrap().0 < x_u {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn the_drone_lens_bends_a_trunk_as_its_calibration_says() {
    let settings = SimSettings {
        camera: CameraSettings {
            lens: Lens::ArdroneFront,
            ..CameraSettings::default()
        },
        ..SimSettings::default()
    };
    // Its field of view is the calibration's, about 70 degrees along the principal row.
    let hfov = settings.camera.view_hfov_deg();
    assert!((68.0..72.0).contains(&hfov), "{hfov}");
    let empty = Forest::from_trunks(vec![], &settings).unwrap();
    let forest = Forest::from_trunks(vec![Trunk::new(10.0, 53.0, 0.08)], &settings).unwrap();
    let (frame, _) = render(&forest, &settings, pose(2.0, 50.0, 0.0));
    let (bg, _) = render(&empty, &settings, pose(2.0, 50.0, 0.0));
    assert_eq!((frame.width, frame.height), (640, 360));
    // The trunk's axis is the vertical line x_u = 3 / 8 (its near side a little nearer).
    let mut columns = Vec::new();
    for v in [4usize, 40, 80, 120] {
        let differ: Vec<usize> = (0..640)
            .filter(|&u| (frame.get(u, v) as i32 - bg.get(u, v) as i32).abs() > 12)
            .collect();
        assert!(!differ.is_empty(), "row {v}: no trunk");
        let centre = differ.iter().sum::<usize>() as f64 / differ.len() as f64;
        let expected = lens_column(3.0 / 8.0, v as f64);
        assert!(
            (centre - expected).abs() < 1.5,
            "row {v}: trunk at column {centre}, calibration {expected}"
        );
        columns.push(centre);
    }
    // Barrel distortion: the straight trunk bows out towards the principal row (cy = 136).
    assert!(
        columns[3] - columns[0] > 4.0,
        "a straight trunk should bend: {columns:?}"
    );
}
