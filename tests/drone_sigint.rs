//! Ctrl-C (SIGINT) while flying lands the drone, in its own process (the signal is process-wide).

mod common;

use common::drone_fake;

use drone_fake::{wait_until, Fake};
use std::time::Duration;
use sudav::drone::client::{interrupt_requested, Drone};
use sudav::drone::safety::LandReason;

#[test]
fn sigint_while_flying_lands() {
    let fake = Fake::start(false);
    let drone = Drone::connect(fake.config(false)).unwrap();
    drone.wait_navdata(Duration::from_secs(3)).unwrap();
    drone.takeoff().unwrap();
    assert!(fake.flying());
    // SAFETY: raising a signal whose handler sudav installed (an atomic store).
    assert_eq!(unsafe { libc::raise(libc::SIGINT) }, 0);
    assert!(interrupt_requested());
    assert!(wait_until(2.0, || !fake.flying()));
    assert_eq!(drone.status().safety_landing, Some(LandReason::Interrupted));
    assert!(drone.takeoff().is_err(), "nothing takes off after Ctrl-C");
}
