//! A loopback AR.Drone 2.0 that flies in the simulated forest (see `docs/emulator.md`).

pub mod at_apply;
pub mod config;
pub mod state;
pub mod world;
