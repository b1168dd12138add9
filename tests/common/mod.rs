//! Helpers shared by the test binaries (`mod common;` in each binary's root): a tiny fake drone
//! for the client tests and a loopback client for the emulator tests. Not tests by themselves.
// Each binary uses only some of the helpers.
#![allow(dead_code)]

pub mod cli;
pub mod drone_fake;
pub mod emulator;
pub mod sim;
