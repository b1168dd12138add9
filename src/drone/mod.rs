//! The Parrot AR.Drone 2.0: protocol codecs, client and a loopback emulator.

pub mod emulator;
