//! The drone client against an in-test fake drone on 127.0.0.1: handshake, AT stream, video,
//! take-off / flight / landing, and every safety rule.

use crate::common::drone_fake;

use drone_fake::{wait_until, Fake};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use sudav::drone::at::{self, AtCommand};
use sudav::drone::client::Drone;
use sudav::drone::navdata::{ctrl, state, NavdataBuilder};
use sudav::drone::safety::{LandReason, Motion};
use sudav::drone::vehicle::{DroneSettings, DroneVehicle};
use sudav::flight::{Ending, Step, Vehicle};

fn fly(fake: &Fake, drone: &Drone) {
    drone.wait_navdata(Duration::from_secs(3)).unwrap();
    drone.takeoff().unwrap();
    assert_eq!(fake.major(), ctrl::HOVERING);
    drone.set_motion(
        Some(Motion {
            pitch: -0.1,
            yaw: 0.3,
            ..Motion::default()
        }),
        None,
    );
    assert!(wait_until(1.0, || fake.major() == ctrl::FLYING));
}

#[test]
fn handshake_at_stream_and_navdata_warnings() {
    let fake = Fake::start(false);
    let t0 = Instant::now();
    let drone = Drone::connect(fake.config(false)).unwrap();
    let st = drone.wait_navdata(Duration::from_secs(3)).unwrap();
    assert!(wait_until(5.0, || drone.status().configured));
    assert_eq!(st.navdata.unwrap().demo.unwrap().battery_percent, 87);
    std::thread::sleep(Duration::from_millis(1000));
    // §4.2 order: CTRL 5, CONFIG navdata_demo, then CTRL 5 once the ACK was seen.
    let log: Vec<(u32, AtCommand)> = fake
        .ctl
        .log
        .lock()
        .unwrap()
        .iter()
        .map(|(_, s, c)| (*s, c.clone()))
        .collect();
    assert_eq!(
        log[0],
        (
            1,
            AtCommand::Ref {
                input: at::REF_BASE
            }
        )
    );
    assert_eq!(log[1], (2, AtCommand::hover()));
    assert!(
        log.windows(2).all(|w| w[1].0 == w[0].0 + 1),
        "sequence numbers step by one"
    );
    let pos = |f: &dyn Fn(&AtCommand) -> bool| log.iter().position(|(_, c)| f(c)).unwrap();
    let first_ctrl = pos(&|c| matches!(c, AtCommand::Ctrl { mode: 5, .. }));
    let config = pos(&|c| *c == AtCommand::config("general:navdata_demo", "TRUE").unwrap());
    let after = log[config..]
        .iter()
        .position(|(_, c)| matches!(c, AtCommand::Ctrl { mode: 5, .. }))
        .unwrap();
    assert!(first_ctrl < config && after > 0);
    // §4.3: the CONFIG is immediately preceded (next sequence number, same datagram) by a
    // CONFIG_IDS carrying sudav's own session, profile and application ids: the CRC-32 (zlib's)
    // of "sudav:session", "sudav" and "sudav:2.0" as the SDK's ardrone_gen_ids.c derives them.
    assert_eq!(
        log[config - 1],
        (
            log[config].0 - 1,
            AtCommand::ConfigIds {
                session: "b017d598".into(),
                profile: "aeefd0bf".into(),
                application: "94f3c597".into(),
            }
        ),
        "CONFIG_IDS right before CONFIG"
    );
    // The session is opened first, then every key waits for the ACK of the one before.
    let configs: Vec<&AtCommand> = log
        .iter()
        .map(|(_, c)| c)
        .filter(|c| matches!(c, AtCommand::Config { .. }))
        .collect();
    assert_eq!(
        configs[0],
        &AtCommand::config("custom:session_id", "b017d598").unwrap()
    );
    for key in [
        "video:video_codec",
        "video:video_channel",
        "control:altitude_max",
        "control:euler_angle_max",
        "control:flight_without_shell",
    ] {
        assert!(
            configs
                .iter()
                .any(|c| matches!(c, AtCommand::Config { key: k, .. } if k == key)),
            "{key} configured"
        );
    }
    let config_seqs: Vec<u32> = log
        .iter()
        .filter(|(_, c)| matches!(c, AtCommand::Config { .. }))
        .map(|(s, _)| *s)
        .collect();
    for w in config_seqs.windows(2) {
        assert!(
            log.iter().any(|(s, c)| *s > w[0]
                && *s < w[1]
                && matches!(c, AtCommand::Ctrl { mode: 5, .. })),
            "a CTRL 5 (ACK clear) between the CONFIGs {} and {}",
            w[0],
            w[1]
        );
    }
    {
        let raw = fake.ctl.log.lock().unwrap();
        assert_eq!(raw[config - 1].0, raw[config].0, "in the same datagram");
    }
    assert_eq!(
        log.iter()
            .filter(|(_, c)| matches!(c, AtCommand::ConfigIds { .. }))
            .count(),
        log.iter()
            .filter(|(_, c)| matches!(c, AtCommand::Config { .. }))
            .count(),
        "one CONFIG_IDS per CONFIG"
    );
    // Every datagram starts REF, PCMD; never a 2 s gap (the watchdog), here never 0.3 s.
    let grams = fake.ctl.datagrams.lock().unwrap().clone();
    let span = grams.last().unwrap().duration_since(grams[0]).as_secs_f64();
    assert!(
        grams.len() as f64 / span > 15.0,
        "{} datagrams in {span:.2} s",
        grams.len()
    );
    assert!(grams
        .windows(2)
        .all(|w| w[1].duration_since(w[0]) < Duration::from_millis(300)));
    assert!(fake.ctl.wakeups.load(Ordering::SeqCst) >= 1);
    assert_eq!(drone.status().warnings.total(), 0);
    // Malformed packets from the drone's port and a valid one from a foreign port are counted.
    let good = NavdataBuilder::new(state::NAVDATA_DEMO, 1_000_000).build();
    let mut bad_sum = good.clone();
    bad_sum[20] ^= 0xFF;
    let mut bad_magic = good.clone();
    bad_magic[3] = 0;
    fake.send_raw(&bad_sum);
    fake.send_raw(&bad_magic);
    fake.send_raw(&good[..10]);
    let mut with_bad_option = NavdataBuilder::new(0, 1_000_001).build();
    with_bad_option[18] = 2;
    fake.send_raw(&with_bad_option);
    let foreign = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    foreign.send_to(&good, fake.client().unwrap()).unwrap();
    assert!(wait_until(1.0, || drone.status().warnings.total() >= 5));
    let w = drone.status().warnings;
    assert_eq!(
        (
            w.bad_checksum,
            w.bad_magic,
            w.truncated,
            w.bad_option,
            w.foreign_source
        ),
        (1, 1, 1, 1, 1)
    );
    // None of them replaced the latest state.
    assert_eq!(
        drone
            .status()
            .navdata
            .unwrap()
            .demo
            .unwrap()
            .battery_percent,
        87
    );
    drone.shutdown().unwrap();
    assert!(t0.elapsed() < Duration::from_secs(10));
}

#[test]
fn a_config_never_acknowledged_is_an_error_naming_the_key() {
    let fake = Fake::start(false);
    fake.set(&fake.ctl.ignore_config, true);
    let drone = Drone::connect(fake.config(false)).unwrap();
    let t0 = Instant::now();
    let err = drone
        .wait_navdata(Duration::from_secs(5))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("CONFIG custom:session_id = b017d598"),
        "the first key, named: {err}"
    );
    assert!(err.contains("state bit 6"), "{err}");
    assert!(
        t0.elapsed() < Duration::from_secs(4),
        "three tries of 500 ms"
    );
    let st = drone.status();
    assert!(!st.configured);
    assert_eq!(st.config_progress.0, 0);
    assert_eq!(st.warnings.config_timeouts, 3);
    let err = drone.takeoff().unwrap_err().to_string();
    assert!(err.contains("custom:session_id"), "no take-off: {err}");
    assert!(!fake.flying());
    drone.shutdown().unwrap();
}

#[test]
fn video_decodes_newest_frames_and_reconnects() {
    let fake = Fake::start(true);
    let drone = Drone::connect(fake.config(true)).unwrap();
    let f1 = drone
        .next_frame(0, Duration::from_secs(5))
        .expect("a first frame");
    assert_eq!(
        (f1.gray.width, f1.gray.height, f1.display),
        (320, 240, (640, 360))
    );
    assert!(f1.decoded >= f1.arrived);
    let f2 = drone.next_frame(f1.serial, Duration::from_secs(2)).unwrap();
    assert!(f2.frame_number > f1.frame_number && f2.serial > f1.serial);
    // The gray frame is the area-averaged gradient of the fake (brighter to the right).
    let row = &f2.gray.data[120 * 320..121 * 320];
    assert!(row[300] > row[10]);
    fake.set(&fake.ctl.drop_video, true);
    assert!(wait_until(5.0, || drone.status().video.connections >= 2));
    let f3 = drone.next_frame(f2.serial, Duration::from_secs(5)).unwrap();
    assert!(f3.serial > f2.serial);
    let st = drone.status();
    assert!(st.video.decode_latency.count > 0 && st.video.decode_errors == 0);
    drone.shutdown().unwrap();
}

#[test]
fn vehicle_takes_off_flies_with_yaw_and_lands() {
    let fake = Fake::start(true);
    let settings = DroneSettings {
        config: fake.config(true),
        forward_pitch: 0.2,
        ..DroneSettings::default()
    };
    let mut v = DroneVehicle::connect(settings).unwrap();
    let t0 = Instant::now();
    v.takeoff().unwrap();
    let cmds = fake.since(t0);
    let ftrim = cmds.iter().position(|c| *c == AtCommand::Ftrim).unwrap();
    let takeoff = cmds
        .iter()
        .position(|c| {
            *c == AtCommand::Ref {
                input: at::REF_TAKEOFF,
            }
        })
        .unwrap();
    assert!(ftrim < takeoff, "FTRIM on the ground before take-off");
    let t1 = Instant::now();
    for _ in 0..5 {
        let obs = v.observe().unwrap();
        assert_eq!((obs.frame.width, obs.frame.height), (320, 240));
        assert_eq!(v.command(0.5).unwrap(), Step::Continue);
    }
    std::thread::sleep(Duration::from_millis(100));
    let want = AtCommand::pcmd(0.0, -0.2, 0.0, 0.5);
    assert!(fake.since(t1).contains(&want), "forward pitch + yaw sent");
    assert_eq!(fake.major(), ctrl::FLYING);
    let lat = v.status().frame_to_pcmd;
    assert!(lat.count >= 1 && lat.max_s < 1.0, "{lat:?}");
    // q lands and ends the flight.
    let key = sudav::keys::KeyEvent::press(sudav::keys::Key::Char('q'));
    let action = sudav::policy::keyboard::drone_key(&key);
    assert_eq!(action, Some(sudav::drone::vehicle::KeyAction::Land));
    v.stop_handle().land();
    let obs = v.observe().unwrap();
    assert!(obs.index >= 5);
    assert_eq!(v.command(0.0).unwrap(), Step::Done(Ending::Stopped));
    assert!(!fake.flying());
    assert_eq!(
        fake.refs_since(Instant::now() - Duration::from_millis(100))
            .last(),
        Some(&at::REF_BASE)
    );
}

#[test]
fn navdata_silence_hovers_at_half_a_second_and_lands_at_two() {
    let fake = Fake::start(false);
    let drone = Drone::connect(fake.config(false)).unwrap();
    fly(&fake, &drone);
    let w0 = fake.ctl.wakeups.load(Ordering::SeqCst);
    let t0 = Instant::now();
    fake.set(&fake.ctl.navdata_on, false);
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        fake.pcmd_flags_since(t0).contains(&1),
        "still flying before 0.5 s"
    );
    std::thread::sleep(Duration::from_millis(500));
    let t1 = Instant::now();
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        fake.pcmd_flags_since(t1).iter().all(|&f| f == 0),
        "hover after 0.5 s"
    );
    assert!(
        fake.refs_since(t1).iter().all(|&r| r == at::REF_TAKEOFF),
        "still in the air"
    );
    assert!(
        fake.ctl.wakeups.load(Ordering::SeqCst) >= w0 + 5,
        "wake-up re-sent"
    );
    std::thread::sleep(Duration::from_millis(1300));
    let t2 = Instant::now();
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        fake.refs_since(t2).iter().all(|&r| r == at::REF_BASE),
        "land after 2 s"
    );
    assert_eq!(drone.status().safety_landing, Some(LandReason::NavdataLost));
    fake.set(&fake.ctl.navdata_on, true);
    assert!(wait_until(2.0, || !fake.flying()));
    drone.land().unwrap();
}

#[test]
fn video_silence_hovers_until_it_returns() {
    let fake = Fake::start(true);
    let drone = Drone::connect(fake.config(true)).unwrap();
    drone.next_frame(0, Duration::from_secs(5)).unwrap();
    drone.set_needs_video(true);
    fly(&fake, &drone);
    fake.set(&fake.ctl.video_on, false);
    std::thread::sleep(Duration::from_millis(700));
    let t1 = Instant::now();
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        fake.pcmd_flags_since(t1).iter().all(|&f| f == 0),
        "hover while video is silent"
    );
    assert!(fake.refs_since(t1).iter().all(|&r| r == at::REF_TAKEOFF));
    fake.set(&fake.ctl.video_on, true);
    assert!(
        wait_until(3.0, || fake.major() == ctrl::FLYING),
        "progressive again once video returns"
    );
    assert!(drone.status().safety_landing.is_none());
    drone.land().unwrap();
}

#[test]
fn low_battery_lands_and_refuses_takeoff() {
    let fake = Fake::start(false);
    let drone = Drone::connect(fake.config(false)).unwrap();
    fly(&fake, &drone);
    fake.set(&fake.ctl.low_battery, true);
    assert!(wait_until(2.0, || !fake.flying()));
    assert_eq!(drone.status().safety_landing, Some(LandReason::LowBattery));
    let err = drone.takeoff().unwrap_err().to_string();
    assert!(err.contains("battery"), "{err}");
}

#[test]
fn emergency_sends_bit_8_until_the_state_changes() {
    let fake = Fake::start(false);
    let drone = Drone::connect(fake.config(false)).unwrap();
    fly(&fake, &drone);
    let t0 = Instant::now();
    drone.emergency();
    assert!(wait_until(2.0, || drone.status().state()
        & state::EMERGENCY
        != 0));
    std::thread::sleep(Duration::from_millis(200));
    let refs = fake.refs_since(t0);
    assert!(refs.contains(&at::REF_EMERGENCY), "{refs:?}");
    assert_eq!(
        refs.last(),
        Some(&at::REF_BASE),
        "bit 8 released after bit 31 changed"
    );
    assert!(!fake.flying());
    let err = drone.takeoff().unwrap_err().to_string();
    assert!(err.contains("emergency"), "{err}");
}

#[test]
fn interrupt_and_drop_land_the_drone() {
    let fake = Fake::start(false);
    let drone = Drone::connect(fake.config(false)).unwrap();
    fly(&fake, &drone);
    drone.interrupt();
    assert!(wait_until(2.0, || !fake.flying()));
    assert_eq!(drone.status().safety_landing, Some(LandReason::Interrupted));
    // Dropped while flying: lands before the drop returns.
    fly(&fake, &drone);
    drop(drone);
    assert!(!fake.flying());
    assert_eq!(fake.major(), ctrl::LANDED);
}
