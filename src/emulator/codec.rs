//! The bridge from the emulator to the drone codecs (`drone::at`, `drone::navdata`,
//! `drone::pave`, `drone::h264`): the emulator never encodes or parses wire formats itself.

use crate::drone::at::{self, AtCommand as Wire};
use crate::drone::h264::H264Encoder;
use crate::drone::navdata::{Demo, DroneTime, NavdataBuilder};
use crate::drone::pave::{PaveHeader, FRAME_IDR, FRAME_P};
use crate::Result;

use super::at_apply::{Cmd, SequencedCommand};
use super::state::{DemoValues, Pcmd};
use super::video::{EncodedInfo, EncoderFactory, FrameEncoder};

/// Sizes (option header included) of the navdata options of tags 0..=27 (§5.3).
pub const OPTION_SIZES: [u16; 28] = [
    148, 8, 52, 46, 16, 12, 88, 16, 24, 76, 56, 16, 44, 92, 108, 364, 328, 8, 40, 65, 12, 18, 75,
    56, 72, 32, 8, 12,
];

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
    /// The payload is MPEG-4 Visual (PaVE codec 3), not H.264 (codec 4).
    pub mpeg4: bool,
}

/// PaVE `video_codec` of MPEG-4 Visual (part 2), what the live stream of the MPEG-4 codecs is.
pub const PAVE_CODEC_MPEG4_VISUAL: u8 = 3;

/// A stand-in MPEG-4 Visual picture for the MPEG-4 codecs (the emulator has no MPEG-4 encoder):
/// the start codes of a visual object sequence, object layer and VOP (`00 00 01 B0`, `20`, `B6`)
/// for an I picture, a VOP alone for a P picture, then `len` zero-ish filler bytes. Not decodable
/// as H.264 (no H.264 NAL unit), which is what a client configured wrongly must notice.
pub fn mpeg4_visual_payload(idr: bool, frame_number: u32) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    if idr {
        out.extend_from_slice(&[0, 0, 1, 0xB0, 0x01, 0, 0, 1, 0x20, 0x08]);
    }
    out.extend_from_slice(&[0, 0, 1, 0xB6, if idr { 0x00 } else { 0x40 }]);
    out.extend_from_slice(&frame_number.to_be_bytes());
    out.resize(out.len() + 48, 0x55);
    out
}

/// The emulator's view of one parsed command.
fn convert(cmd: Wire) -> Cmd {
    match cmd {
        Wire::Ref { input } => Cmd::Ref(input),
        Wire::Pcmd {
            flag,
            roll,
            pitch,
            gaz,
            yaw,
        }
        | Wire::PcmdMag {
            flag,
            roll,
            pitch,
            gaz,
            yaw,
            ..
        } => Cmd::Pcmd(Pcmd {
            flag,
            roll,
            pitch,
            gaz,
            yaw,
        }),
        Wire::Ftrim => Cmd::Ftrim,
        Wire::Config { key, value } => Cmd::Config { key, value },
        Wire::ConfigIds {
            session,
            profile,
            application,
        } => Cmd::ConfigIds([session, profile, application]),
        Wire::Ctrl { mode, .. } => Cmd::Ctrl(mode),
        Wire::Comwdg => Cmd::Comwdg,
        Wire::Calib { device } => Cmd::Calib(device),
        Wire::Led { .. } | Wire::Anim { .. } | Wire::Other { .. } => Cmd::Ignored,
    }
}

/// The commands of one AT datagram that the emulator acts on, and how many lines were malformed.
pub fn parse_at(datagram: &[u8]) -> (Vec<SequencedCommand>, usize) {
    let mut bad = 0;
    let mut out = Vec::new();
    for r in at::parse_datagram(datagram) {
        match r {
            Ok((seq, cmd)) => out.push(SequencedCommand {
                seq,
                cmd: convert(cmd),
            }),
            Err(_) => bad += 1,
        }
    }
    (out, bad)
}

/// The navdata packet `n` (checksum option last).
pub fn encode_navdata(n: &NavdataOut) -> Vec<u8> {
    let mut b = NavdataBuilder::new(n.state, n.seq);
    if let Some(d) = n.demo {
        let mut demo = Demo::new((d.ctrl_state >> 16) as u16, (d.ctrl_state & 0xFFFF) as u16);
        demo.battery_percent = d.battery_pct;
        demo.theta_mdeg = d.theta_mdeg;
        demo.phi_mdeg = d.phi_mdeg;
        demo.psi_mdeg = d.psi_mdeg;
        demo.altitude_mm = d.altitude_mm;
        demo.vx = d.vx_mm_s;
        demo.vy = d.vy_mm_s;
        demo.vz = d.vz_mm_s;
        b = b.demo(&demo);
    }
    if let Some(t) = n.time {
        b = b.time(DroneTime(t));
    }
    let zeros = [0u8; 512];
    for (tag, size) in OPTION_SIZES.iter().enumerate().skip(2) {
        if n.zero_options & (1 << tag) != 0 {
            b = b.option(tag as u16, &zeros[..usize::from(*size) - 4]);
        }
    }
    b.build()
}

/// The PaVE header `p` (64 or 68 bytes).
pub fn encode_pave(p: &PaveOut) -> Vec<u8> {
    let h = PaveHeader {
        header_size: p.header_size,
        payload_size: p.payload_size,
        encoded_width: p.width,
        encoded_height: p.height.div_ceil(16) * 16,
        display_width: p.width,
        display_height: p.height,
        frame_number: p.frame_number,
        timestamp_ms: p.timestamp_ms,
        video_codec: if p.mpeg4 {
            PAVE_CODEC_MPEG4_VISUAL
        } else {
            crate::drone::pave::CODEC_H264
        },
        frame_type: if p.idr { FRAME_IDR } else { FRAME_P },
        stream_byte_position_lw: p.stream_position as u32,
        stream_byte_position_uw: (p.stream_position >> 32) as u32,
        stream_id: if p.width > 640 { 2 } else { 1 },
        header1_size: if p.idr { p.sps_size } else { 0 },
        header2_size: if p.idr { p.pps_size } else { 0 },
        ..PaveHeader::default()
    };
    h.to_bytes()
}

/// An openh264 encoder through the drone codecs' wrapper; IDRs only when asked.
struct OpenH264(H264Encoder);

impl FrameEncoder for OpenH264 {
    fn encode(
        &mut self,
        luma: &[u8],
        _w: usize,
        _h: usize,
        force_idr: bool,
        out: &mut Vec<u8>,
    ) -> Result<EncodedInfo> {
        if force_idr {
            self.0.force_idr();
        }
        let f = self.0.encode_gray(luma)?;
        out.extend_from_slice(&f.data);
        Ok(EncodedInfo {
            idr: f.is_idr,
            sps_size: u8::try_from(f.sps_size).unwrap_or(u8::MAX),
            pps_size: u8::try_from(f.pps_size).unwrap_or(u8::MAX),
        })
    }
}

/// Encoders from the drone codecs' openh264 wrapper (1 Mbit/s at 360p, 4 Mbit/s at 720p, as
/// the drone's default and AUT's maximum).
pub fn h264_encoders() -> EncoderFactory {
    Box::new(|w, h, fps| {
        let bitrate = if w > 640 { 4_000_000 } else { 1_000_000 };
        let enc = H264Encoder::new(w, h, fps as f32, bitrate, 100_000)?;
        Ok(Box::new(OpenH264(enc)) as Box<dyn FrameEncoder>)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(s: &str) -> Vec<u8> {
        s.split_whitespace()
            .filter_map(|b| u8::from_str_radix(b, 16).ok())
            .collect()
    }

    #[test]
    fn demo_packet_matches_vector_9_3() {
        let n = NavdataOut {
            state: 0x0F80_0481,
            seq: 1234,
            demo: Some(DemoValues {
                ctrl_state: 0x0004_0000,
                battery_pct: 87,
                theta_mdeg: 1500.0,
                phi_mdeg: -2500.0,
                psi_mdeg: 90000.0,
                altitude_mm: 1000,
                vx_mm_s: 120.5,
                vy_mm_s: -30.25,
                vz_mm_s: 0.0,
            }),
            ..NavdataOut::default()
        };
        let b = encode_navdata(&n);
        assert_eq!(b.len(), 172);
        let mut want = hex(
            "88 77 66 55 81 04 80 0f d2 04 00 00 00 00 00 00 00 00 94 00 00 00 04 00 57 00 00 00 00 80 bb 44
             00 40 1c c5 00 c8 af 47 e8 03 00 00 00 00 f1 42 00 00 f2 c1",
        );
        want.resize(0x70, 0);
        want.extend(hex(
            "03 00 00 00 00 00 80 3f 00 00 00 00 00 00 00 00 00 00 00 00 00 00 80 3f",
        ));
        want.extend(hex(
            "00 00 00 00 00 00 00 00 00 00 00 00 00 00 80 3f 00 00 00 00 00 00 00 00",
        ));
        want.extend(hex("00 00 00 00 ff ff 08 00 02 0f 00 00"));
        assert_eq!(b, want);
    }

    #[test]
    fn time_and_zero_options_have_their_sizes() {
        let n = NavdataOut {
            state: 0x0F80_0481,
            seq: 1235,
            time: Some((5 << 21) | 250_000),
            ..NavdataOut::default()
        };
        let want = hex(
            "88 77 66 55 81 04 80 0f d3 04 00 00 00 00 00 00 01 00 08 00 90 d0 a3 00 ff ff 08 00 b1 05 00 00",
        );
        assert_eq!(encode_navdata(&n), want, "§9.4");
        let all = NavdataOut {
            zero_options: 0x0FFF_FFFC,
            ..n
        };
        let b = encode_navdata(&all);
        let p = crate::drone::navdata::parse(&b);
        let Ok(p) = p else { panic!("{p:?}") };
        assert_eq!(p.tags, (1..28).collect::<Vec<u16>>());
        let total: usize = OPTION_SIZES[1..].iter().map(|s| usize::from(*s)).sum();
        assert_eq!(b.len(), 16 + total + 8);
    }

    #[test]
    fn pave_header_matches_vector_9_5_a() {
        let p = PaveOut {
            header_size: 64,
            payload_size: 6,
            width: 640,
            height: 360,
            frame_number: 1,
            timestamp_ms: 1000,
            idr: true,
            ..PaveOut::default()
        };
        let mut want = hex(
            "50 61 56 45 02 04 40 00 06 00 00 00 80 02 70 01 80 02 68 01 01 00 00 00 e8 03 00 00 01 00 01 00
             00 00 00 00 00 00 00 00 01 00 01 00 00 00 00 00",
        );
        want.resize(64, 0);
        assert_eq!(encode_pave(&p), want);
        let b = encode_pave(&PaveOut {
            header_size: 68,
            idr: false,
            frame_number: 2,
            timestamp_ms: 1033,
            ..p
        });
        assert_eq!(b.len(), 68);
        assert_eq!(&b[6..8], &[0x44, 0]);
        assert_eq!(b[30], 3);
        // The MPEG-4 codecs: codec byte 3 (MPEG4 visual) at offset 5, no SPS/PPS sizes.
        let m = encode_pave(&PaveOut { mpeg4: true, ..p });
        assert_eq!((m[4], m[5]), (2, 3));
        assert_eq!(encode_pave(&p)[5], 4, "H.264");
        let payload = mpeg4_visual_payload(true, 7);
        assert_eq!(&payload[..4], &[0, 0, 1, 0xB0]);
        assert!(
            !payload.windows(4).any(|w| w == [0, 0, 0, 1]),
            "no H.264 start code"
        );
    }

    #[test]
    fn at_lines_become_emulator_commands() {
        let (cmds, bad) = parse_at(
            b"AT*REF=21,290717696\rAT*PCMD_MAG=9,1,1056964608,0,0,0,0,0\rAT*CTRL=7,0\rAT*LED=17,0,1073741824,3\rjunk\r",
        );
        assert_eq!(bad, 1);
        assert_eq!(
            cmds[0],
            SequencedCommand {
                seq: 21,
                cmd: Cmd::Ref(290717696)
            }
        );
        assert_eq!(
            cmds[1],
            SequencedCommand {
                seq: 9,
                cmd: Cmd::Pcmd(Pcmd {
                    flag: 1,
                    roll: 0.5,
                    ..Pcmd::default()
                })
            }
        );
        assert_eq!(
            cmds[2],
            SequencedCommand {
                seq: 7,
                cmd: Cmd::Ctrl(0)
            }
        );
        assert_eq!(cmds[3].cmd, Cmd::Ignored);
    }
}
