//! The bridge from the emulator to the drone codecs (`drone::at`, `drone::navdata`,
//! `drone::pave`, `drone::h264`): the emulator never encodes or parses wire formats itself.

use super::at_apply::AtCommand;
use super::state::DemoValues;
use super::video::EncoderFactory;

/// One navdata packet to emit.
#[derive(Clone, Copy, Debug, Default)]
pub struct NavdataOut {
    /// State bits.
    pub state: u32,
    /// Sequence number.
    pub seq: u32,
    /// Demo option values, when the demo option is sent.
    pub demo: Option<DemoValues>,
    /// Time option value (`sec << 21 | usec`), when sent.
    pub time: Option<u32>,
    /// Further options (bit = 1 << tag, tags 2..=27) sent with zeroed contents.
    pub zero_options: u32,
}

/// One PaVE header to emit.
#[derive(Clone, Copy, Debug, Default)]
pub struct PaveOut {
    /// 64, or 68 with four zero bytes.
    pub header_size: u16,
    /// Payload bytes following the header.
    pub payload_size: u32,
    /// Displayed width (coded width is the same).
    pub width: u16,
    /// Displayed height (coded height rounded up to 16).
    pub height: u16,
    /// Frame number in this client's stream, from 1.
    pub frame_number: u32,
    /// Milliseconds since this client's stream started.
    pub timestamp_ms: u32,
    /// IDR (1) or P (3).
    pub idr: bool,
    /// SPS size for IDR records.
    pub sps_size: u8,
    /// PPS size for IDR records.
    pub pps_size: u8,
    /// Payload position in this client's stream.
    pub stream_position: u64,
}

/// The commands of one AT datagram that the emulator acts on, malformed ones left out.
pub fn parse_at(_datagram: &[u8]) -> Vec<AtCommand> {
    Vec::new()
}

/// Appends the navdata packet `n` (checksum option last) to `out`.
pub fn encode_navdata(_n: &NavdataOut, _out: &mut Vec<u8>) {}

/// Appends the PaVE header `p` to `out`.
pub fn encode_pave(_p: &PaveOut, _out: &mut Vec<u8>) {}

/// Encoders from the drone codecs' openh264 wrapper.
pub fn h264_encoders() -> EncoderFactory {
    Box::new(|_, _, _| Err(crate::Error::Link("H.264 encoder not available".into())))
}
