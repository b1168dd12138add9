//! sudav: learn reactive obstacle avoidance for a small drone from a pilot's demonstrations.
//!
//! A forward camera frame becomes Radon, structure-tensor and Laws' mask features over sliding
//! windows ([`features`]); an RBF kernel ridge model maps them to a yaw command ([`model`]); DAgger
//! aggregates expert corrections of the model's own flights. Vehicles are the built-in forest
//! simulator ([`sim`]) and a Parrot AR.Drone 2.0 ([`drone`]); every flight runs through one loop
//! ([`flight`]) and is recorded as a session directory ([`session`]).

pub mod app;
pub mod atomic;
pub mod cpu;
pub mod drone;
pub mod emulator;
pub mod error;
pub mod features;
pub mod flight;
pub mod geometry;
pub mod image;
pub mod keys;
pub mod model;
pub mod npy;
pub mod policy;
pub mod relabel;
pub mod session;
pub mod sim;
pub mod stop;
pub mod tui;

pub use error::{Error, Result};
