//! Many frames at once: rayon over frames, one workspace per worker, a row per frame.

use super::{FeatureSpec, Workspace};
use crate::error::{Error, Result};
use crate::image::{load_frame, GrayFrame};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// A frames x features matrix of `f32`, row-major (one row per frame, in frame order).
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureMatrix {
    /// Number of frames.
    pub rows: usize,
    /// Features per frame.
    pub cols: usize,
    /// Row-major values, `rows * cols`.
    pub data: Vec<f32>,
}

impl FeatureMatrix {
    /// Row `i` (the features of frame `i`).
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    /// Writes the matrix as a `rows x cols` `float32` `.npy` file (atomically).
    pub fn save_npy(&self, path: &Path) -> Result<()> {
        crate::npy::write_f32_2d(path, self.rows, self.cols, &self.data)
    }

    /// Reads a matrix from a 2-D `float32` `.npy` file.
    pub fn load_npy(path: &Path) -> Result<Self> {
        let (rows, cols, data) = crate::npy::read_f32_2d(path)?;
        Ok(FeatureMatrix { rows, cols, data })
    }
}

/// Runs `frame(i)` -> features for every row in parallel, telling `progress` of each row.
fn extract_with<F>(
    rows: usize,
    spec: &FeatureSpec,
    progress: &(dyn Fn(usize) + Sync),
    frame: F,
) -> Result<FeatureMatrix>
where
    F: Fn(usize, &mut Workspace, &mut [f32]) -> Result<()> + Sync,
{
    let proto = Workspace::new(spec)?;
    let cols = spec.len();
    let mut data = vec![0.0f32; rows * cols];
    if rows > 0 {
        // One frame per item, so rayon balances the threads frame by frame; a workspace is
        // cloned once per piece of work rayon splits off, not per frame.
        data.par_chunks_mut(cols).enumerate().try_for_each_init(
            || proto.clone(),
            |ws, (i, out)| {
                frame(i, ws, out)?;
                progress(1);
                Ok::<(), Error>(())
            },
        )?;
    }
    Ok(FeatureMatrix { rows, cols, data })
}

/// Features of in-memory frames (each of the spec's size), in parallel; `progress(n)` hears
/// that `n` more frames are done (from the worker threads).
///
/// ```
/// use sudav::features::{extract_frames, FeatureSpec};
/// use sudav::image::GrayFrame;
/// let frames = vec![GrayFrame::new(320, 240); 3];
/// let m = extract_frames(&frames, &FeatureSpec::default(), &|_| {}).unwrap();
/// assert_eq!((m.rows, m.cols), (3, 2646));
/// ```
pub fn extract_frames(
    frames: &[GrayFrame],
    spec: &FeatureSpec,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<FeatureMatrix> {
    extract_with(frames.len(), spec, progress, |i, ws, out| {
        ws.extract(&frames[i], out)
    })
}

/// Features of image files (any size or colour, converted per the spec), in parallel; an
/// unreadable or empty file is an error naming it. `progress(n)` hears that `n` more are done.
///
/// ```no_run
/// use sudav::features::{extract_paths, FeatureSpec};
/// let paths = vec![std::path::PathBuf::from("frame.png")];
/// let m = extract_paths(&paths, &FeatureSpec::default(), &|_| {}).unwrap();
/// println!("{} x {}", m.rows, m.cols);
/// ```
pub fn extract_paths(
    paths: &[PathBuf],
    spec: &FeatureSpec,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<FeatureMatrix> {
    extract_with(paths.len(), spec, progress, |i, ws, out| {
        let frame = load_frame(&paths[i], spec.width, spec.height)?;
        ws.extract(&frame, out)
    })
}

/// [`extract_paths`] of a session's frames, each of which must be `size` (the session camera's
/// width and height): one of another size is an error naming it and both sizes.
pub fn extract_session_paths(
    paths: &[PathBuf],
    size: (usize, usize),
    spec: &FeatureSpec,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<FeatureMatrix> {
    extract_with(paths.len(), spec, progress, |i, ws, out| {
        let frame = crate::image::load_session_frame(&paths[i], size, spec.width, spec.height)?;
        ws.extract(&frame, out)
    })
}
