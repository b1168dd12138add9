//! The one conversion of a camera frame into the features' input: the whole frame area-averaged
//! to 320 x 240, whatever camera took it (the simulator's, the drone's H.264 stream, an imported
//! video).
//!
//! The drone's front camera streams 640 x 360 (16:9); the features read 320 x 240 (4:3). The frame
//! is **stretched** (each axis area-averaged on its own, 2 x 1.5 source pixels per input pixel),
//! not centre-cropped: a crop to 4:3 would cut the 81 degree horizontal view to about 65 degrees,
//! and the narrow field of view is what Ross et al. name as a main difficulty of flying by a
//! monocular camera. The stretch makes trunks look narrower than they are, but training and
//! flight see frames through the same function, so the model learns the stretched look.

use super::resize::AreaResize;
use super::GrayFrame;

/// Width of the features' input frame, pixels.
pub const INPUT_WIDTH: usize = 320;
/// Height of the features' input frame, pixels.
pub const INPUT_HEIGHT: usize = 240;

/// Converts camera frames of any size into 320 x 240 feature-input frames. Keeps its weight
/// tables, so a stream of frames of one size allocates nothing per frame.
///
/// ```
/// use sudav::image::{FeatureInput, GrayFrame};
/// // A 640 x 360 frame, dark on its left half: the input is dark on its left half too.
/// let mut cam = GrayFrame::new(640, 360);
/// for row in cam.data.chunks_mut(640) {
///     row[320..].fill(200);
/// }
/// let mut input = GrayFrame::new(0, 0);
/// FeatureInput::default().convert(&cam, &mut input);
/// assert_eq!((input.width, input.height), (320, 240));
/// assert_eq!((input.get(159, 100), input.get(160, 100)), (0, 200));
/// ```
#[derive(Debug, Default)]
pub struct FeatureInput {
    resize: AreaResize,
}

impl FeatureInput {
    /// Converts `frame` into `out` (made 320 x 240). A frame already 320 x 240 is copied.
    pub fn convert(&mut self, frame: &GrayFrame, out: &mut GrayFrame) {
        if out.width != INPUT_WIDTH || out.height != INPUT_HEIGHT {
            *out = GrayFrame::new(INPUT_WIDTH, INPUT_HEIGHT);
        }
        self.convert_raw(&frame.data, frame.width, frame.height, frame.width, out);
    }

    /// Converts the `width` x `height` 8-bit luma `src` (rows `stride` bytes apart) into `out`,
    /// whose size is the target: 320 x 240, or the input size of a model whose feature spec
    /// has another. A source of the target size is copied; one too small for its size gives a
    /// black frame.
    pub fn convert_raw(
        &mut self,
        src: &[u8],
        width: usize,
        height: usize,
        stride: usize,
        out: &mut GrayFrame,
    ) {
        let fits = width > 0 && height > 0 && src.len() >= (height - 1) * stride + width;
        if (width, height) == (out.width, out.height) && fits {
            out.data.resize(width * height, 0);
            for (r, row) in out.data.chunks_exact_mut(width).enumerate() {
                row.copy_from_slice(&src[r * stride..r * stride + width]);
            }
            return;
        }
        self.resize.resize(src, width, height, stride, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_640_by_360_frame_is_stretched_by_area_averages() {
        // Columns 2k and 2k + 1 average into input column k; rows 3j, 3j + 1, 3j + 2 into
        // input rows 2j (weights 1, 0.5) and 2j + 1 (0.5, 1).
        let mut cam = GrayFrame::new(640, 360);
        for (i, p) in cam.data.iter_mut().enumerate() {
            let (x, y) = (i % 640, i / 640);
            *p = if y % 3 == 1 {
                90
            } else if x % 2 == 0 {
                0
            } else {
                60
            };
        }
        let mut out = GrayFrame::new(0, 0);
        FeatureInput::default().convert(&cam, &mut out);
        assert_eq!((out.width, out.height), (320, 240));
        // Row 0: rows 0 (weight 1) and 1 (0.5): (30 * 1 + 90 * 0.5) / 1.5 = 50.
        assert!(
            out.data[..320].iter().all(|&v| v == 50),
            "{:?}",
            &out.data[..4]
        );
        // Row 1: rows 1 (0.5) and 2 (1): the same.
        assert!(out.data[320..640].iter().all(|&v| v == 50));
    }

    #[test]
    fn an_input_sized_frame_is_copied_and_a_stride_is_honoured() {
        let mut src = vec![7u8; 330 * 240];
        for r in 0..240 {
            for c in 0..320 {
                src[r * 330 + c] = ((r * 3 + c) % 251) as u8;
            }
        }
        let mut out = GrayFrame::new(320, 240);
        FeatureInput::default().convert_raw(&src, 320, 240, 330, &mut out);
        assert_eq!(out.get(17, 9), (9 * 3 + 17) as u8);
        assert_eq!(out.get(319, 239), ((239 * 3 + 319) % 251) as u8);
    }

    #[test]
    fn it_agrees_with_the_general_conversion_of_image_files() {
        // A features file made from a 640 x 360 PNG (image::convert) sees what a flight sees.
        let mut cam = GrayFrame::new(640, 360);
        let mut x: u32 = 12345;
        for p in cam.data.iter_mut() {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
            *p = (x >> 24) as u8;
        }
        let mut out = GrayFrame::new(0, 0);
        FeatureInput::default().convert(&cam, &mut out);
        assert_eq!(out, crate::image::convert(&cam, 320, 240).unwrap());
    }
}
