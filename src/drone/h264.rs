//! H.264 in-process: a decoder for PaVE payloads (Annex-B access units) that starts at an IDR,
//! crops to the displayed size and area-averages the luma to the feature frame size; and an
//! encoder (both via the `openh264` crate) that the emulator streams with.

use crate::image::FeatureInput;
use crate::image::GrayFrame;
use crate::{Error, Result};
use openh264::decoder::Decoder;
use openh264::encoder::{
    BitRate, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, RateControlMode,
};
use openh264::formats::{YUVSlices, YUVSource};
use openh264::OpenH264API;

/// NAL unit type of an IDR slice.
pub const NAL_IDR: u8 = 5;
/// NAL unit type of a sequence parameter set.
pub const NAL_SPS: u8 = 7;
/// NAL unit type of a picture parameter set.
pub const NAL_PPS: u8 = 8;

fn codec_err(what: &str, err: openh264::Error) -> Error {
    Error::Link(format!("H.264 {what}: {err}"))
}

/// NAL unit types in an Annex-B buffer, in order.
pub fn nal_types(annex_b: &[u8]) -> impl Iterator<Item = u8> + '_ {
    openh264::nal_units(annex_b).filter_map(|nal| {
        // Each unit starts with `00 00 01` (a 4-byte start code's first zero ends the previous one).
        let i = nal.windows(3).position(|w| w == [0, 0, 1])?;
        nal.get(i + 3).map(|b| b & 0x1F)
    })
}

/// Whether an Annex-B buffer holds an IDR slice.
pub fn contains_idr(annex_b: &[u8]) -> bool {
    nal_types(annex_b).any(|t| t == NAL_IDR)
}

/// Decodes PaVE payloads: waits for an IDR, then decodes each access unit at once (no delay).
pub struct H264Decoder {
    decoder: Decoder,
    synced: bool,
    luma: Vec<u8>,
    width: usize,
    height: usize,
    to_input: FeatureInput,
    decoded: u64,
    skipped: u64,
    errors: u64,
}

impl H264Decoder {
    /// A new decoder, waiting for an IDR.
    pub fn new() -> Result<Self> {
        let decoder = Decoder::new().map_err(|e| codec_err("decoder", e))?;
        Ok(H264Decoder {
            decoder,
            synced: false,
            luma: Vec::new(),
            width: 0,
            height: 0,
            to_input: FeatureInput::default(),
            decoded: 0,
            skipped: 0,
            errors: 0,
        })
    }

    /// Decodes one access unit shown at `display` (width, height); `idr` is the PaVE frame type
    /// said IDR. Returns whether a new picture is ready in [`H264Decoder::luma`]. Payloads before
    /// the first IDR are skipped; after a decoding error it waits for the next IDR again.
    pub fn decode(&mut self, payload: &[u8], idr: bool, display: (usize, usize)) -> Result<bool> {
        if !self.synced {
            if !(idr || contains_idr(payload)) {
                self.skipped += 1;
                return Ok(false);
            }
            self.synced = true;
        }
        let picture = match self.decoder.decode(payload) {
            Ok(p) => p,
            Err(e) => {
                self.synced = false;
                self.errors += 1;
                return Err(codec_err("decoding", e));
            }
        };
        let Some(yuv) = picture else { return Ok(false) };
        let (w, h) = yuv.dimensions();
        let stride = yuv.strides().0;
        let (cw, ch) = if display.0 > 0 && display.1 > 0 {
            (display.0.min(w), display.1.min(h))
        } else {
            (w, h)
        };
        let y = yuv.y();
        self.luma.resize(cw * ch, 0);
        for r in 0..ch {
            let src = y.get(r * stride..r * stride + cw);
            if let Some(src) = src {
                self.luma[r * cw..(r + 1) * cw].copy_from_slice(src);
            }
        }
        self.width = cw;
        self.height = ch;
        self.decoded += 1;
        Ok(true)
    }

    /// The last decoded luma plane, cropped: (pixels, width, height).
    pub fn luma(&self) -> (&[u8], usize, usize) {
        (&self.luma, self.width, self.height)
    }

    /// Turns the last decoded luma into the features' input `out` (its size is the target size)
    /// by [`FeatureInput`], as every camera frame is.
    pub fn gray_into(&mut self, out: &mut GrayFrame) {
        let (w, h) = (self.width, self.height);
        self.to_input.convert_raw(&self.luma, w, h, w, out);
    }

    /// Decodes one access unit and returns it as a `width` x `height` gray frame, if one is ready.
    pub fn decode_gray(
        &mut self,
        payload: &[u8],
        idr: bool,
        display: (usize, usize),
        width: usize,
        height: usize,
    ) -> Result<Option<GrayFrame>> {
        if !self.decode(payload, idr, display)? {
            return Ok(None);
        }
        let mut out = GrayFrame::new(width, height);
        self.gray_into(&mut out);
        Ok(Some(out))
    }

    /// Whether the decoder has seen an IDR since the start or the last error.
    pub fn synced(&self) -> bool {
        self.synced
    }

    /// Pictures decoded so far.
    pub fn decoded(&self) -> u64 {
        self.decoded
    }

    /// Payloads skipped while waiting for an IDR.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Decoding errors so far.
    pub fn errors(&self) -> u64 {
        self.errors
    }
}

/// One encoded access unit.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct EncodedFrame {
    /// Annex-B bytes (start codes `00 00 00 01`); empty when the encoder skipped the frame.
    pub data: Vec<u8>,
    /// Whether it is an IDR (SPS + PPS + IDR slice).
    pub is_idr: bool,
    /// Size of the leading SPS NAL, start code included (0 if none): PaVE `header1_size`.
    pub sps_size: usize,
    /// Size of the PPS NAL after it, start code included (0 if none): PaVE `header2_size`.
    pub pps_size: usize,
}

/// Encodes frames to H.264 Constrained Baseline Annex-B, with an IDR every `idr_every` frames.
pub struct H264Encoder {
    encoder: Encoder,
    width: usize,
    height: usize,
    idr_every: u32,
    count: u64,
    yuv: Vec<u8>,
}

impl H264Encoder {
    /// An encoder for `width` x `height` (even) frames at `fps`, `bitrate_bps`, IDR every
    /// `idr_every` frames (at least 1).
    pub fn new(
        width: usize,
        height: usize,
        fps: f32,
        bitrate_bps: u32,
        idr_every: u32,
    ) -> Result<Self> {
        if width == 0 || height == 0 || !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return Err(Error::invalid(
                "encoder size",
                format!("{width}x{height} must be even and non-zero"),
            ));
        }
        let idr_every = idr_every.max(1);
        let config = EncoderConfig::new()
            .bitrate(BitRate::from_bps(bitrate_bps))
            .max_frame_rate(FrameRate::from_hz(fps))
            .rate_control_mode(RateControlMode::Bufferbased)
            .skip_frames(false)
            .intra_frame_period(IntraFramePeriod::from_num_frames(idr_every));
        let encoder = Encoder::with_api_config(OpenH264API::from_source(), config)
            .map_err(|e| codec_err("encoder", e))?;
        let yuv = vec![128u8; width * height * 3 / 2];
        Ok(H264Encoder {
            encoder,
            width,
            height,
            idr_every,
            count: 0,
            yuv,
        })
    }

    /// Frame size (width, height).
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Encodes a gray frame (`width * height` luma bytes; chroma neutral).
    pub fn encode_gray(&mut self, luma: &[u8]) -> Result<EncodedFrame> {
        let n = self.width * self.height;
        if luma.len() != n {
            return Err(Error::invalid(
                "gray frame",
                format!("{} bytes, expected {n}", luma.len()),
            ));
        }
        self.yuv[..n].copy_from_slice(luma);
        self.yuv[n..].iter_mut().for_each(|v| *v = 128);
        let (w, h) = (self.width, self.height);
        let q = w * h / 4;
        let (y, uv) = self.yuv.split_at(n);
        let (u, v) = uv.split_at(q);
        let src = YUVSlices::new((y, u, v), (w, h), (w, w / 2, w / 2));
        Self::encode_source(&mut self.encoder, &mut self.count, self.idr_every, &src)
    }

    /// Encodes an I420 frame (planes `y`: w*h, `u`, `v`: w/2*h/2).
    pub fn encode_yuv(&mut self, y: &[u8], u: &[u8], v: &[u8]) -> Result<EncodedFrame> {
        let (w, h) = (self.width, self.height);
        if y.len() != w * h || u.len() != w * h / 4 || v.len() != w * h / 4 {
            return Err(Error::invalid(
                "I420 frame",
                format!("planes do not match {w}x{h}"),
            ));
        }
        let src = YUVSlices::new((y, u, v), (w, h), (w, w / 2, w / 2));
        Self::encode_source(&mut self.encoder, &mut self.count, self.idr_every, &src)
    }

    fn encode_source(
        encoder: &mut Encoder,
        count: &mut u64,
        idr_every: u32,
        src: &YUVSlices<'_>,
    ) -> Result<EncodedFrame> {
        if *count > 0 && (*count).is_multiple_of(u64::from(idr_every)) {
            encoder.force_intra_frame();
        }
        *count += 1;
        let stream = encoder.encode(src).map_err(|e| codec_err("encoding", e))?;
        let mut out = EncodedFrame {
            is_idr: stream.frame_type() == FrameType::IDR,
            ..Default::default()
        };
        for l in 0..stream.num_layers() {
            let Some(layer) = stream.layer(l) else {
                continue;
            };
            for n in 0..layer.nal_count() {
                let Some(nal) = layer.nal_unit(n) else {
                    continue;
                };
                let kind = nal_types(nal).next();
                if kind == Some(NAL_SPS) && out.sps_size == 0 && out.data.is_empty() {
                    out.sps_size = nal.len();
                } else if kind == Some(NAL_PPS)
                    && out.pps_size == 0
                    && out.data.len() == out.sps_size
                {
                    out.pps_size = nal.len();
                }
                out.data.extend_from_slice(nal);
            }
        }
        Ok(out)
    }

    /// Forces the next frame to be an IDR.
    pub fn force_idr(&mut self) {
        self.encoder.force_intra_frame();
    }
}
