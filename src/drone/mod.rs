//! The Parrot AR.Drone 2.0: wire formats (AT commands, navdata, PaVE video), H.264 decoding and
//! encoding, and the client that flies the drone safely (see `docs/ardrone2-protocol.md`).

pub mod at;
pub mod client;
pub mod h264;
pub mod navdata;
pub mod navlog;
pub mod pave;
pub mod safety;
pub mod setup;
pub mod vehicle;

/// Default drone address (the drone is the Wi-Fi access point).
pub const DEFAULT_ADDRESS: &str = "192.168.1.1";
/// Default UDP port of AT commands on the drone.
pub const AT_PORT: u16 = 5556;
/// Default UDP port of navdata on the drone.
pub const NAVDATA_PORT: u16 = 5554;
/// Default TCP port of the video stream on the drone.
pub const VIDEO_PORT: u16 = 5555;
