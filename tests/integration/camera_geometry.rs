//! The camera's geometry end to end: a trunk at a known bearing lands in the same column of the
//! features' 320 x 240 input whether the frame comes straight from the simulator or through the
//! emulator, its H.264 encoder, the PaVE stream and the drone client, and in the column the
//! drone camera's 81 degree pinhole puts it.

use std::sync::Arc;
use std::time::Duration;

use sudav::drone::client::{Drone, DroneConfig};
use sudav::emulator::{Emulator, EmulatorConfig, Ports};
use sudav::flight::Vehicle;
use sudav::image::GrayFrame;
use sudav::sim::{Forest, SimSettings, SimVehicle, Trunk};

/// The mean column of the pixels that stand out from their row's median in `rows` (the sky, where
/// the only thing drawn is the trunk), with the number of such pixels.
fn trunk_column(frame: &GrayFrame, rows: std::ops::Range<usize>) -> (f64, usize) {
    let (mut sum, mut n) = (0.0, 0usize);
    for r in rows {
        let row = &frame.data[r * frame.width..(r + 1) * frame.width];
        let mut sorted = row.to_vec();
        sorted.sort_unstable();
        let median = sorted[sorted.len() / 2] as i32;
        for (c, &p) in row.iter().enumerate() {
            if (p as i32 - median).abs() > 30 {
                sum += c as f64 + 0.5;
                n += 1;
            }
        }
    }
    (sum / n.max(1) as f64, n)
}

#[test]
fn a_trunk_at_a_known_bearing_is_in_the_same_input_column_from_the_simulator_and_the_drone_link() {
    let settings = SimSettings::default();
    assert_eq!(
        (
            settings.camera.width,
            settings.camera.height,
            settings.camera.hfov_deg
        ),
        (640, 360, 81.0),
        "the default camera is the drone's"
    );
    // 8 m ahead and 3 m to the right of the start pose (2, 50), heading 0 (+y is right).
    let (ahead_m, right_m) = (8.0, 3.0);
    let forest = Forest::from_trunks(
        vec![Trunk::new(2.0 + ahead_m, 50.0 + right_m, 0.3)],
        &settings,
    )
    .unwrap();
    // The pinhole puts the axis at 320 + f tan(bearing) of 640 columns, f = 320 / tan(40.5 deg);
    // the stretch halves it.
    let f = 320.0 / 40.5f64.to_radians().tan();
    let expected = (320.0 + f * right_m / ahead_m) / 2.0;

    let mut vehicle = SimVehicle::new(Arc::new(forest.clone()), &settings).unwrap();
    let frame = vehicle.observe().unwrap().frame;
    assert_eq!((frame.width, frame.height), (320, 240));
    let (sim_col, n) = trunk_column(&frame, 4..60);
    assert!(n > 200, "the trunk shows in the sky rows ({n} pixels)");
    assert!(
        (sim_col - expected).abs() < 1.0,
        "simulator: column {sim_col}, pinhole {expected}"
    );

    let emu = Emulator::start(EmulatorConfig {
        ports: Ports::ephemeral(),
        forest: Some(Arc::new(forest)),
        sim: settings,
        ..EmulatorConfig::default()
    })
    .unwrap();
    let p = emu.ports();
    assert!(p.ip.is_loopback(), "loopback only");
    let drone = Drone::connect(DroneConfig {
        address: p.ip,
        at_port: p.at,
        navdata_port: p.navdata,
        video_port: p.video,
        ..DroneConfig::default()
    })
    .unwrap();
    // A few frames in, past the first IDR's start-up.
    let mut serial = 0;
    let mut last = None;
    for _ in 0..5 {
        let f = drone
            .next_frame(serial, Duration::from_secs(20))
            .expect("a video frame from the emulator");
        serial = f.serial;
        last = Some(f);
    }
    let video = last.unwrap();
    assert_eq!(video.display, (640, 360), "the emulator streams 360p");
    assert_eq!((video.gray.width, video.gray.height), (320, 240));
    let (link_col, n) = trunk_column(&video.gray, 4..60);
    assert!(n > 200, "the trunk shows through the link ({n} pixels)");
    assert!(
        (link_col - sim_col).abs() < 1.0,
        "through the emulator, H.264 and the client: column {link_col}, straight: {sim_col}"
    );
}
