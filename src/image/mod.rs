//! The 8-bit gray frame type that vehicles produce, sessions store and features read, and the
//! conversion of any image to it.
//!
//! - [`input`]: the one conversion of a camera frame into the features' 320 x 240 input.
//! - [`resize`]: the one area-averaging resize.
//! - [`mat`]: OpenCV `Mat`s (decoded video) to gray frames, the one Mat-to-gray conversion.

pub mod input;
pub mod mat;
pub mod resize;

pub use input::{FeatureInput, INPUT_HEIGHT, INPUT_WIDTH};

/// An 8-bit gray image, row-major, `width * height` bytes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GrayFrame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major pixel values.
    pub data: Vec<u8>,
}

impl GrayFrame {
    /// A black frame of the given size.
    pub fn new(width: usize, height: usize) -> Self {
        GrayFrame {
            width,
            height,
            data: vec![0; width * height],
        }
    }

    /// The pixel at column `x`, row `y`.
    pub fn get(&self, x: usize, y: usize) -> u8 {
        self.data[y * self.width + x]
    }
}

use crate::error::{Error, Result};
use opencv::core::{Mat, Size};
use opencv::prelude::*;
use resize::AreaResize;
use std::path::{Path, PathBuf};

/// Something that can become a gray frame of a given size (see [`convert`]).
pub trait FrameSource {
    /// Gray luma in `0.0 ..= 255.0`, row-major, with its width and height.
    fn luma(&self) -> Result<(usize, usize, Vec<f32>)>;

    /// An 8-bit gray frame of exactly `width x height`, when the source already is one.
    fn as_gray_frame(&self, _width: usize, _height: usize) -> Option<GrayFrame> {
        None
    }
}

/// BT.601 luma of an 8-bit RGB triple.
#[inline]
pub fn bt601(r: f32, g: f32, b: f32) -> f32 {
    0.299 * r + 0.587 * g + 0.114 * b
}

impl FrameSource for GrayFrame {
    fn luma(&self) -> Result<(usize, usize, Vec<f32>)> {
        Ok((
            self.width,
            self.height,
            self.data.iter().map(|&v| v as f32).collect(),
        ))
    }

    fn as_gray_frame(&self, width: usize, height: usize) -> Option<GrayFrame> {
        (self.width == width && self.height == height).then(|| self.clone())
    }
}

impl FrameSource for image::DynamicImage {
    fn luma(&self) -> Result<(usize, usize, Vec<f32>)> {
        let (w, h) = (self.width() as usize, self.height() as usize);
        let data = match self {
            image::DynamicImage::ImageLuma8(g) => g.as_raw().iter().map(|&v| v as f32).collect(),
            image::DynamicImage::ImageLumaA8(g) => g.pixels().map(|p| p.0[0] as f32).collect(),
            image::DynamicImage::ImageRgb8(rgb) => rgb
                .pixels()
                .map(|p| bt601(p.0[0] as f32, p.0[1] as f32, p.0[2] as f32))
                .collect(),
            image::DynamicImage::ImageRgba8(rgb) => rgb
                .pixels()
                .map(|p| bt601(p.0[0] as f32, p.0[1] as f32, p.0[2] as f32))
                .collect(),
            image::DynamicImage::ImageLuma16(g) => g
                .as_raw()
                .iter()
                .map(|&v| v as f32 * (255.0 / 65535.0))
                .collect(),
            other => other
                .to_rgb32f()
                .pixels()
                .map(|p| 255.0 * bt601(p.0[0], p.0[1], p.0[2]))
                .collect(),
        };
        Ok((w, h, data))
    }

    fn as_gray_frame(&self, width: usize, height: usize) -> Option<GrayFrame> {
        match self {
            image::DynamicImage::ImageLuma8(g)
                if g.width() as usize == width && g.height() as usize == height =>
            {
                Some(GrayFrame {
                    width,
                    height,
                    data: g.as_raw().clone(),
                })
            }
            _ => None,
        }
    }
}

/// Decodes an image file; errors name the file.
fn decode(path: &Path) -> Result<image::DynamicImage> {
    let err = |reason: String| Error::Image {
        path: path.to_path_buf(),
        reason,
    };
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.len() == 0 {
        return Err(err("empty file (0 bytes)".into()));
    }
    let img = image::ImageReader::open(path)
        .map_err(|e| Error::io(path, e))?
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?
        .decode()
        .map_err(|e| err(e.to_string()))?;
    if img.width() == 0 || img.height() == 0 {
        return Err(err("empty image (0 pixels)".into()));
    }
    Ok(img)
}

impl FrameSource for Path {
    fn luma(&self) -> Result<(usize, usize, Vec<f32>)> {
        decode(self)?.luma()
    }
}

/// Converts an image (`image` crate buffer, OpenCV `Mat`, [`GrayFrame`], or a PNG/JPEG file path)
/// to an 8-bit gray frame of `width x height`: BT.601 luma, then area averaging when shrinking
/// ([`AreaResize`], OpenCV `INTER_AREA` semantics), bilinear when growing in either direction
/// (OpenCV `INTER_LINEAR`), rounded to 8 bits. A source already of that size and 8-bit gray is
/// copied.
///
/// ```
/// let rgb = image::DynamicImage::ImageRgb8(image::RgbImage::from_pixel(640, 480, image::Rgb([255, 0, 0])));
/// let frame = sudav::image::convert(&rgb, 320, 240).unwrap();
/// assert_eq!((frame.width, frame.height), (320, 240));
/// assert_eq!(frame.get(10, 10), 76); // 0.299 * 255
/// ```
pub fn convert<S: FrameSource + ?Sized>(src: &S, width: usize, height: usize) -> Result<GrayFrame> {
    if let Some(f) = src.as_gray_frame(width, height) {
        return Ok(f);
    }
    let (sw, sh, luma) = src.luma()?;
    if sw == 0 || sh == 0 || luma.len() != sw * sh {
        return Err(Error::invalid(
            "image",
            format!("empty or inconsistent image ({sw} x {sh})"),
        ));
    }
    let resized = if (sw, sh) == (width, height) {
        luma
    } else if width <= sw && height <= sh {
        let mut out = Vec::new();
        AreaResize::default().resize_f32(&luma, (sw, sh), (width, height), &mut out);
        out
    } else {
        bilinear(&luma, sw, sh, width, height)?
    };
    Ok(GrayFrame {
        width,
        height,
        data: resized
            .iter()
            .map(|&v| v.round().clamp(0.0, 255.0) as u8)
            .collect(),
    })
}

/// Bilinear resize (OpenCV `INTER_LINEAR`) of row-major luma, for growing.
fn bilinear(luma: &[f32], sw: usize, sh: usize, dw: usize, dh: usize) -> Result<Vec<f32>> {
    let cv = |e: opencv::Error| Error::invalid("image resize", e.to_string());
    let src = Mat::new_rows_cols_with_data(sh as i32, sw as i32, luma).map_err(cv)?;
    let mut dst = Mat::default();
    opencv::imgproc::resize(
        &src,
        &mut dst,
        Size::new(dw as i32, dh as i32),
        0.0,
        0.0,
        opencv::imgproc::INTER_LINEAR,
    )
    .map_err(cv)?;
    let out: &[f32] = dst.data_typed().map_err(cv)?;
    Ok(out.to_vec())
}

/// Reads a PNG/JPEG file as a `width x height` frame ([`convert`]); an unreadable or empty file is
/// an [`Error::Image`] or [`Error::Io`] naming the file.
pub fn load_frame(path: &Path, width: usize, height: usize) -> Result<GrayFrame> {
    let img = decode(path)?;
    convert(&img, width, height).map_err(|e| Error::Image {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

/// [`load_frame`] of a session's frame, which must be `size` (its camera's width and height):
/// another size is an [`Error::Image`] naming the file and both sizes, as
/// `Session::load_frame` says it.
pub fn load_session_frame(
    path: &Path,
    size: (usize, usize),
    width: usize,
    height: usize,
) -> Result<GrayFrame> {
    let img = decode(path)?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    if (w, h) != size {
        return Err(Error::Image {
            path: path.to_path_buf(),
            reason: format!(
                "{w}x{h}, but session.json's camera is {}x{}",
                size.0, size.1
            ),
        });
    }
    convert(&img, width, height).map_err(|e| Error::Image {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

impl FrameSource for PathBuf {
    fn luma(&self) -> Result<(usize, usize, Vec<f32>)> {
        self.as_path().luma()
    }
}
