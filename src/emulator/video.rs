//! The emulated drone's camera stream: render the view (front camera through the simulator's
//! renderer at its camera size, 640 x 360 by default, bottom camera as the ground below), scale
//! it to the coded size when that differs (1280 x 720), encode it with a real H.264 encoder and
//! schedule IDR frames.

use std::sync::Arc;

use crate::flight::SimPose;
use crate::image::GrayFrame;
use crate::sim::{Forest, Renderer, SimSettings};
use crate::Result;

use super::world::Pose;
use crate::geometry::{heading_axes, Point2};

/// Width of the render buffer at start (the drone's 360p); each camera then draws its own size.
pub const RENDER_WIDTH: usize = 640;
/// Height of the render buffer at start.
pub const RENDER_HEIGHT: usize = 360;

/// A camera view of the world at a pose (the simulator's forward renderer implements this).
pub trait CameraView: Send {
    /// Renders the view from `pose` into `out` (the front camera resizes it to its camera's
    /// size; the bottom camera draws at `out`'s size).
    fn render(&mut self, pose: &Pose, out: &mut GrayFrame);
}

/// The front camera: the simulator's renderer, rebuilt when the altitude changes by 5 cm.
pub struct ForestCamera {
    forest: Arc<Forest>,
    settings: SimSettings,
    renderer: Option<(f64, Renderer)>,
}

impl ForestCamera {
    /// A front camera in `forest` with the simulator's camera settings (their size is what is
    /// encoded: the default 640 x 360 as it is at 360p).
    pub fn new(forest: Arc<Forest>, settings: SimSettings) -> Self {
        ForestCamera {
            forest,
            settings,
            renderer: None,
        }
    }
}

impl CameraView for ForestCamera {
    fn render(&mut self, pose: &Pose, out: &mut GrayFrame) {
        // On the ground the lens sits about 10 cm up.
        let z = pose.z_m.max(0.1);
        if self
            .renderer
            .as_ref()
            .is_none_or(|(rz, _)| (rz - z).abs() > 0.05)
        {
            match Renderer::new(&self.settings.camera, z, &self.forest.appearance) {
                Ok(r) => self.renderer = Some((z, r)),
                Err(_) => return,
            }
        }
        if let Some((_, r)) = self.renderer.as_mut() {
            let p = SimPose {
                x_m: pose.x_m,
                y_m: pose.y_m,
                heading_rad: pose.heading_rad,
            };
            r.render(&self.forest, &p, out);
        }
    }
}

/// What the encoder produced for one picture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EncodedInfo {
    /// The access unit is an IDR (starts with SPS and PPS).
    pub idr: bool,
    /// Size of the leading SPS NAL unit, start code included (0 if none).
    pub sps_size: u8,
    /// Size of the PPS NAL unit after it, start code included (0 if none).
    pub pps_size: u8,
}

/// An H.264 Constrained Baseline encoder taking gray pictures (the drone codecs' openh264
/// wrapper implements this).
pub trait FrameEncoder: Send {
    /// Encodes a `width x height` gray picture into Annex-B bytes appended to `out`; an IDR when
    /// `force_idr`.
    fn encode(
        &mut self,
        luma: &[u8],
        width: usize,
        height: usize,
        force_idr: bool,
        out: &mut Vec<u8>,
    ) -> Result<EncodedInfo>;
}

/// Builds an encoder for a picture size and frame rate.
pub type EncoderFactory = Box<dyn Fn(usize, usize, u32) -> Result<Box<dyn FrameEncoder>> + Send>;

/// The bottom camera: a procedural ground texture seen from the drone's altitude.
#[derive(Clone, Debug)]
pub struct GroundCamera {
    seed: u64,
}

impl GroundCamera {
    /// A ground camera whose texture depends on `seed`.
    pub fn new(seed: u64) -> Self {
        GroundCamera { seed }
    }

    fn texture(&self, gx: i64, gy: i64) -> u8 {
        let mut h = (gx as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (gy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ self.seed.wrapping_mul(0x1656_67B1_9E37_79F9);
        h ^= h >> 29;
        h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 32;
        60 + (h % 90) as u8
    }
}

impl CameraView for GroundCamera {
    fn render(&mut self, pose: &Pose, out: &mut GrayFrame) {
        // 64-degree field of view straight down; 5 cm ground cells.
        let half_w = (pose.z_m.max(0.05) * (32f64).to_radians().tan()).max(0.01);
        let per_px = 2.0 * half_w / out.width as f64;
        let (forward_axis, right_axis) = heading_axes(pose.heading_rad);
        let position = Point2::new(pose.x_m, pose.y_m);
        for row in 0..out.height {
            let fwd = (out.height as f64 / 2.0 - row as f64) * per_px;
            for col in 0..out.width {
                let right = (col as f64 - out.width as f64 / 2.0) * per_px;
                let g = position + forward_axis * fwd + right_axis * right;
                let v = self.texture((g.x / 0.05).floor() as i64, (g.y / 0.05).floor() as i64);
                out.data[row * out.width + col] = v;
            }
        }
    }
}

/// Precomputed bilinear scaling from the rendered size to the coded size.
#[derive(Clone, Debug, Default)]
struct Scaler {
    src: (usize, usize),
    dst: (usize, usize),
    xs: Vec<(usize, usize, u16)>,
    ys: Vec<(usize, usize, u16)>,
}

impl Scaler {
    fn taps(src: usize, dst: usize) -> Vec<(usize, usize, u16)> {
        (0..dst)
            .map(|i| {
                let f =
                    ((i as f64 + 0.5) * src as f64 / dst as f64 - 0.5).clamp(0.0, (src - 1) as f64);
                let i0 = f.floor() as usize;
                let i1 = (i0 + 1).min(src - 1);
                (i0, i1, ((f - i0 as f64) * 256.0).round() as u16)
            })
            .collect()
    }

    fn prepare(&mut self, src: (usize, usize), dst: (usize, usize)) {
        if self.dst != dst || self.src != src || self.xs.is_empty() {
            self.src = src;
            self.dst = dst;
            self.xs = Self::taps(src.0, dst.0);
            self.ys = Self::taps(src.1, dst.1);
        }
    }

    fn scale(&self, src: &GrayFrame, out: &mut [u8]) {
        let w = src.width;
        if (src.width, src.height) != self.src || out.len() < self.dst.0 * self.dst.1 {
            return;
        }
        for (row, &(y0, y1, fy)) in self.ys.iter().enumerate() {
            let fy = u32::from(fy);
            let line = &mut out[row * self.dst.0..(row + 1) * self.dst.0];
            for (o, &(x0, x1, fx)) in line.iter_mut().zip(&self.xs) {
                let fx = u32::from(fx);
                let p = |x: usize, y: usize| u32::from(src.data[y * w + x]);
                let top = p(x0, y0) * (256 - fx) + p(x1, y0) * fx;
                let bottom = p(x0, y1) * (256 - fx) + p(x1, y1) * fx;
                *o = ((top * (256 - fy) + bottom * fy + 32768) >> 16) as u8;
            }
        }
    }
}

/// One encoded picture ready to be wrapped in PaVE.
#[derive(Clone, Debug, Default)]
pub struct EncodedPicture {
    /// Annex-B access unit.
    pub payload: Vec<u8>,
    /// IDR (SPS + PPS + slice) or P.
    pub idr: bool,
    /// Displayed width.
    pub width: u16,
    /// Displayed height.
    pub height: u16,
    /// Size of the SPS NAL unit (with its start code) at the start of an IDR payload.
    pub sps_size: u8,
    /// Size of the PPS NAL unit (with its start code) after the SPS.
    pub pps_size: u8,
    /// An MPEG-4 Visual picture (a `video:video_codec` whose live stream is MPEG-4), not H.264.
    pub mpeg4: bool,
}

/// Render, scale, encode: one call per frame; buffers are reused.
pub struct VideoPipeline {
    front: Box<dyn CameraView>,
    bottom: GroundCamera,
    factory: EncoderFactory,
    encoder: Option<(usize, usize, u32, Box<dyn FrameEncoder>)>,
    rendered: GrayFrame,
    scaled: Vec<u8>,
    scaler: Scaler,
    idr_interval_frames: u32,
    since_idr: u32,
}

impl VideoPipeline {
    /// A pipeline rendering the front view with `front`, the bottom view from `seed`, encoding
    /// with encoders from `factory`, an IDR at least every `idr_interval_frames`.
    pub fn new(
        front: Box<dyn CameraView>,
        seed: u64,
        factory: EncoderFactory,
        idr_interval_frames: u32,
    ) -> Self {
        VideoPipeline {
            front,
            bottom: GroundCamera::new(seed),
            factory,
            encoder: None,
            rendered: GrayFrame::new(RENDER_WIDTH, RENDER_HEIGHT),
            scaled: Vec::new(),
            scaler: Scaler::default(),
            idr_interval_frames: idr_interval_frames.max(1),
            since_idr: 0,
        }
    }

    /// Renders camera `channel` (0 front, 1 bottom) at `pose`, encodes it at `size` and `fps`
    /// into `out`; an IDR when `force_idr`, at the interval, or after a size change.
    pub fn next_frame(
        &mut self,
        pose: &Pose,
        channel: u32,
        size: (u16, u16),
        fps: u32,
        force_idr: bool,
        out: &mut EncodedPicture,
    ) -> Result<()> {
        let (w, h) = (usize::from(size.0), usize::from(size.1));
        let mut force = force_idr || self.since_idr + 1 >= self.idr_interval_frames;
        if self
            .encoder
            .as_ref()
            .is_none_or(|(ew, eh, ef, _)| (*ew, *eh, *ef) != (w, h, fps))
        {
            self.encoder = Some((w, h, fps, (self.factory)(w, h, fps)?));
            force = true;
        }
        if channel == 1 {
            self.bottom.render(pose, &mut self.rendered);
        } else {
            self.front.render(pose, &mut self.rendered);
        }
        self.scaler
            .prepare((self.rendered.width, self.rendered.height), (w, h));
        self.scaled.resize(w * h, 0);
        self.scaler.scale(&self.rendered, &mut self.scaled);
        out.payload.clear();
        let info = match self.encoder.as_mut() {
            Some((_, _, _, enc)) => enc.encode(&self.scaled, w, h, force, &mut out.payload)?,
            None => return Err(crate::Error::Link("video encoder missing".into())),
        };
        self.since_idr = if info.idr { 0 } else { self.since_idr + 1 };
        out.idr = info.idr;
        out.width = size.0;
        out.height = size.1;
        out.sps_size = if info.idr { info.sps_size } else { 0 };
        out.pps_size = if info.idr { info.pps_size } else { 0 };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaler_keeps_flat_fields_and_edges() {
        let mut src = GrayFrame::new(4, 2);
        src.data = vec![0, 0, 200, 200, 0, 0, 200, 200];
        let mut s = Scaler::default();
        s.prepare((4, 2), (8, 4));
        let mut out = vec![0; 32];
        s.scale(&src, &mut out);
        assert_eq!(&out[0..8], &[0, 0, 0, 50, 150, 200, 200, 200]);
        assert_eq!(&out[0..8], &out[24..32]);
    }

    #[test]
    fn ground_camera_moves_with_the_drone() {
        let mut cam = GroundCamera::new(7);
        let mut a = GrayFrame::new(32, 24);
        let mut b = GrayFrame::new(32, 24);
        let p = Pose {
            x_m: 3.0,
            y_m: 4.0,
            z_m: 1.0,
            heading_rad: 0.0,
        };
        cam.render(&p, &mut a);
        cam.render(&Pose { x_m: 3.5, ..p }, &mut b);
        assert_ne!(a.data, b.data);
        cam.render(&p, &mut b);
        assert_eq!(a.data, b.data);
    }
}
