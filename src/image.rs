//! The 8-bit gray frame type that vehicles produce, sessions store and features read.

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
use crate::features::FeatureSpec;
use opencv::core::{Mat, Size, CV_8UC1, CV_8UC3, CV_8UC4};
use opencv::prelude::*;
use std::path::{Path, PathBuf};

/// Something that can become a frame of a feature spec's size (see [`to_spec_frame`]).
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

impl FrameSource for Mat {
    fn luma(&self) -> Result<(usize, usize, Vec<f32>)> {
        let cv = |e: opencv::Error| Error::invalid("OpenCV Mat", e.to_string());
        if self.empty() {
            return Err(Error::invalid("OpenCV Mat", "empty"));
        }
        let channels = match self.typ() {
            t if t == CV_8UC1 => 1,
            t if t == CV_8UC3 => 3,
            t if t == CV_8UC4 => 4,
            t => {
                return Err(Error::invalid(
                    "OpenCV Mat",
                    format!("type {t} (need 8UC1, 8UC3 BGR or 8UC4 BGRA)"),
                ))
            }
        };
        let (w, h) = (self.cols() as usize, self.rows() as usize);
        let owned;
        let mat = if self.is_continuous() {
            self
        } else {
            owned = self.try_clone().map_err(cv)?;
            &owned
        };
        let bytes = mat.data_bytes().map_err(cv)?;
        let data = match channels {
            1 => bytes.iter().map(|&v| v as f32).collect(),
            _ => bytes
                .chunks_exact(channels)
                .map(|p| bt601(p[2] as f32, p[1] as f32, p[0] as f32))
                .collect(),
        };
        Ok((w, h, data))
    }
}

/// Decodes an image file; errors name the file.
fn decode(path: &Path) -> Result<image::DynamicImage> {
    let err = |reason: String| Error::Image {
        path: path.to_path_buf(),
        reason,
    };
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

/// Converts any source to an 8-bit gray frame of `width x height`: BT.601 luma, then area
/// averaging when shrinking (OpenCV `INTER_AREA`), bilinear when growing in either direction
/// (`INTER_LINEAR`), rounded to 8 bits. A source already of that size and 8-bit gray is copied.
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
    } else {
        resize(&luma, sw, sh, width, height)?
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

fn resize(luma: &[f32], sw: usize, sh: usize, dw: usize, dh: usize) -> Result<Vec<f32>> {
    let cv = |e: opencv::Error| Error::invalid("image resize", e.to_string());
    let src = Mat::new_rows_cols_with_data(sh as i32, sw as i32, luma).map_err(cv)?;
    let mut dst = Mat::default();
    let interp = if dw <= sw && dh <= sh {
        opencv::imgproc::INTER_AREA
    } else {
        opencv::imgproc::INTER_LINEAR
    };
    opencv::imgproc::resize(
        &src,
        &mut dst,
        Size::new(dw as i32, dh as i32),
        0.0,
        0.0,
        interp,
    )
    .map_err(cv)?;
    let out: &[f32] = dst.data_typed().map_err(cv)?;
    Ok(out.to_vec())
}

/// Converts an image (`image` crate buffer, OpenCV `Mat`, [`GrayFrame`], or a PNG/JPEG file path)
/// to the 8-bit gray frame that `spec` reads: BT.601 luma, resized to the spec's size by area
/// averaging when shrinking and bilinearly when growing.
///
/// ```
/// use sudav::features::FeatureSpec;
/// let rgb = image::DynamicImage::ImageRgb8(image::RgbImage::from_pixel(640, 480, image::Rgb([255, 0, 0])));
/// let frame = sudav::image::to_spec_frame(&rgb, &FeatureSpec::default()).unwrap();
/// assert_eq!((frame.width, frame.height), (320, 240));
/// assert_eq!(frame.get(10, 10), 76); // 0.299 * 255
/// ```
pub fn to_spec_frame<S: FrameSource + ?Sized>(src: &S, spec: &FeatureSpec) -> Result<GrayFrame> {
    convert(src, spec.width, spec.height)
}

/// Reads a PNG/JPEG file as a frame of the spec's size; an unreadable or empty file is an
/// [`Error::Image`] or [`Error::Io`] naming the file.
pub fn load_spec_frame(path: &Path, spec: &FeatureSpec) -> Result<GrayFrame> {
    let img = decode(path)?;
    convert(&img, spec.width, spec.height).map_err(|e| Error::Image {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })
}

impl FrameSource for PathBuf {
    fn luma(&self) -> Result<(usize, usize, Vec<f32>)> {
        self.as_path().luma()
    }
}
