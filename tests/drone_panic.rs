//! A panic while flying lands the drone (the panic hook and the Drop impl), in its own process
//! because the interrupt it raises is process-wide.

mod common;

use common::drone_fake;

use drone_fake::{wait_until, Fake};
use std::time::Duration;
use sudav::drone::client::Drone;
use sudav::drone::navdata::ctrl;

#[test]
fn a_panic_while_flying_lands() {
    let fake = Fake::start(false);
    let config = fake.config(false);
    let pilot = std::thread::spawn(move || {
        let drone = Drone::connect(config).unwrap();
        drone.wait_navdata(Duration::from_secs(3)).unwrap();
        drone.takeoff().unwrap();
        panic!("a bug in the pilot");
    });
    assert!(pilot.join().is_err());
    assert!(!fake.flying());
    assert!(wait_until(1.0, || fake.major() == ctrl::LANDED));
}
