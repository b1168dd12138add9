//! OpenCV `Mat`s (decoded video frames, images a caller holds) as gray frames: the one
//! Mat-to-gray conversion, OpenCV's BT.601 `cvtColor`.

use super::input::FeatureInput;
use super::{FrameSource, GrayFrame};
use crate::{Error, Result};
use opencv::core::{Mat, CV_8U};
use opencv::prelude::*;

fn cv(e: opencv::Error) -> Error {
    Error::invalid("OpenCV Mat", e.to_string())
}

/// The 8-bit gray, continuous version of `mat` (8-bit gray, BGR or BGRA): BT.601 luma by
/// OpenCV's `cvtColor` into `buf`, or `mat` itself when it already is gray and continuous.
pub fn gray<'a>(mat: &'a Mat, buf: &'a mut Mat) -> Result<&'a Mat> {
    if mat.empty() {
        return Err(Error::invalid("OpenCV Mat", "empty"));
    }
    if mat.depth() != CV_8U {
        return Err(Error::invalid(
            "OpenCV Mat",
            format!(
                "depth {} (need 8-bit gray, BGR or BGRA), type {}",
                mat.depth(),
                mat.typ()
            ),
        ));
    }
    let code = match mat.channels() {
        1 => None,
        3 => Some(opencv::imgproc::COLOR_BGR2GRAY),
        4 => Some(opencv::imgproc::COLOR_BGRA2GRAY),
        n => {
            return Err(Error::invalid(
                "OpenCV Mat",
                format!("{n} channels (need 1, 3 BGR or 4 BGRA)"),
            ))
        }
    };
    match code {
        Some(code) => {
            opencv::imgproc::cvt_color_def(mat, buf, code).map_err(cv)?;
            Ok(&*buf)
        }
        None if mat.is_continuous() => Ok(mat),
        None => {
            *buf = mat.try_clone().map_err(cv)?;
            Ok(&*buf)
        }
    }
}

/// Turns decoded frames into gray frames of a fixed size the way the drone's video is: 8-bit
/// BT.601 luma ([`gray`]), then [`FeatureInput`]. Keeps its buffers, so a stream of frames of one
/// size allocates nothing per frame.
#[derive(Default)]
pub struct MatToFrame {
    gray: Mat,
    to_input: FeatureInput,
}

impl MatToFrame {
    /// Converts `mat` into `out` (its size is the target size).
    pub fn convert(&mut self, mat: &Mat, out: &mut GrayFrame) -> Result<()> {
        let src = gray(mat, &mut self.gray)?;
        let (w, h) = (src.cols() as usize, src.rows() as usize);
        let stride = src.step1_def().map_err(cv)?;
        self.to_input
            .convert_raw(src.data_bytes().map_err(cv)?, w, h, stride, out);
        Ok(())
    }
}

impl FrameSource for Mat {
    fn luma(&self) -> Result<(usize, usize, Vec<f32>)> {
        let mut buf = Mat::default();
        let g = gray(self, &mut buf)?;
        let (w, h) = (g.cols() as usize, g.rows() as usize);
        let data = g
            .data_bytes()
            .map_err(cv)?
            .iter()
            .map(|&v| v as f32)
            .collect();
        Ok((w, h, data))
    }
}
