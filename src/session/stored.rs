//! The features a session stores in place of its frames: `stored-features.npy` (one `f32` row
//! per stored frame) and `stored-features.json` (the spec that made them and the frame of each row).
//!
//! An unattended `dagger --sim` run keeps what it needs to resume and to train (features,
//! labels, poses) instead of a PNG per frame: about 30 times less disk, and no decoding or
//! extraction when it resumes or when `train` reads its sessions.

use super::{FEATURES_FILE, STORED_FILE};
use crate::features::FeatureSpec;
use crate::{atomic, npy, Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The format string of `stored-features.json`.
pub const STORED_FORMAT: &str = "sudav-stored-features/1";

/// `stored-features.json`.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Index {
    format: String,
    spec: FeatureSpec,
    frames: Vec<usize>,
}

/// The stored features of a session: the rows of some of its frames.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredFeatures {
    /// The feature spec that computed them.
    pub spec: FeatureSpec,
    /// The frame of each row, strictly increasing.
    pub frames: Vec<usize>,
    /// Row-major features, `frames.len() x spec.len()`.
    pub x: Vec<f32>,
}

impl StoredFeatures {
    /// The features of `frame`, if it is stored.
    pub fn row(&self, frame: usize) -> Option<&[f32]> {
        let d = self.spec.len();
        let r = self.frames.binary_search(&frame).ok()?;
        self.x.get(r * d..(r + 1) * d)
    }
}

/// Writes the stored features of the session in `dir` (the matrix first, the index last, each
/// atomically, so a reader finds either no index or an index whose matrix is complete).
pub(crate) fn write(dir: &Path, spec: &FeatureSpec, frames: &[usize], x: &[f32]) -> Result<()> {
    let d = spec.len();
    if x.len() != frames.len() * d || !frames.windows(2).all(|w| w[0] < w[1]) {
        return Err(Error::invalid(
            "stored features",
            format!(
                "{} values for {} frames of {d} features (frames must increase)",
                x.len(),
                frames.len()
            ),
        ));
    }
    npy::write_f32_2d(&dir.join(FEATURES_FILE), frames.len(), d, x)?;
    let index = Index {
        format: STORED_FORMAT.into(),
        spec: spec.clone(),
        frames: frames.to_vec(),
    };
    let text = serde_json::to_string(&index)
        .map_err(|e| Error::invalid("stored-features.json", e.to_string()))?;
    atomic::write_opts(
        &dir.join(STORED_FILE),
        (text + "\n").as_bytes(),
        atomic::Options::DURABLE,
    )
}

/// The stored features of the session in `dir` with `frame_count` frames; `None` when it
/// stores none (no `stored-features.json`). Errors name the file: a malformed index, an unknown
/// format, frames that do not increase or do not exist, a matrix of another shape.
pub(crate) fn read(dir: &Path, frame_count: usize) -> Result<Option<StoredFeatures>> {
    let index_path = dir.join(STORED_FILE);
    let text = match std::fs::read_to_string(&index_path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(&index_path, e)),
    };
    let index: Index = serde_json::from_str(&text)
        .map_err(|e| Error::parse(&index_path, e.line(), e.to_string()))?;
    if index.format != STORED_FORMAT {
        return Err(Error::parse(
            &index_path,
            0,
            format!(
                "unknown format `{}` (this sudav reads `{STORED_FORMAT}`)",
                index.format
            ),
        ));
    }
    index
        .spec
        .validate()
        .map_err(|e| Error::parse(&index_path, 0, format!("spec: {e}")))?;
    if let Some(w) = index.frames.windows(2).find(|w| w[0] >= w[1]) {
        return Err(Error::parse(
            &index_path,
            0,
            format!("frames must increase: {} then {}", w[0], w[1]),
        ));
    }
    if let Some(&last) = index.frames.last().filter(|&&f| f >= frame_count) {
        return Err(Error::parse(
            &index_path,
            0,
            format!("frame {last} is stored, but flown.csv has {frame_count} frames"),
        ));
    }
    let matrix_path = dir.join(FEATURES_FILE);
    let (rows, cols, x) = npy::read_f32_2d(&matrix_path)?;
    if rows != index.frames.len() || cols != index.spec.len() {
        return Err(Error::parse(
            &matrix_path,
            0,
            format!(
                "{rows} x {cols}, but {} lists {} frames of {} features",
                index_path.display(),
                index.frames.len(),
                index.spec.len()
            ),
        ));
    }
    Ok(Some(StoredFeatures {
        spec: index.spec,
        frames: index.frames,
        x,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> FeatureSpec {
        FeatureSpec::default()
    }

    #[test]
    fn round_trip_and_rows_by_frame() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| Error::io("tempdir", e))?;
        let d = spec().len();
        let x: Vec<f32> = (0..2 * d).map(|i| i as f32).collect();
        write(dir.path(), &spec(), &[0, 3], &x)?;
        let got = read(dir.path(), 5)?.ok_or_else(|| Error::invalid("test", "nothing stored"))?;
        assert_eq!(got.frames, vec![0, 3]);
        assert_eq!(got.row(3).map(|r| r[0]), Some(d as f32));
        assert_eq!(got.row(1), None);
        Ok(())
    }

    #[test]
    fn an_index_past_the_frames_or_another_shape_is_an_error_naming_the_file() -> Result<()> {
        let dir = tempfile::tempdir().map_err(|e| Error::io("tempdir", e))?;
        let d = spec().len();
        write(dir.path(), &spec(), &[0, 3], &vec![0.0; 2 * d])?;
        let past = read(dir.path(), 3).err().map(|e| e.to_string());
        assert!(
            past.as_deref()
                .is_some_and(|m| m.contains("stored-features.json") && m.contains("frame 3")),
            "{past:?}"
        );
        npy::write_f32_2d(&dir.path().join(FEATURES_FILE), 1, d, &vec![0.0; d])?;
        let shape = read(dir.path(), 5).err().map(|e| e.to_string());
        assert!(
            shape
                .as_deref()
                .is_some_and(|m| m.contains("stored-features.npy") && m.contains("1 x")),
            "{shape:?}"
        );
        assert!(read(
            tempfile::tempdir().map_err(|e| Error::io("t", e))?.path(),
            5
        )?
        .is_none());
        Ok(())
    }
}
