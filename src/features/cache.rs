//! The feature matrix of a session directory, cached beside it and keyed by the spec and the
//! frames so that a changed spec or a changed frame recomputes it.

use super::batch::{extract_session_paths, FeatureMatrix};
use super::FeatureSpec;
use crate::error::{Error, Result};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The cache key of a spec and a list of frames: sha256 over the spec JSON and each frame's
/// name, size and modification time (hex, first 16 bytes).
pub fn cache_key(spec: &FeatureSpec, paths: &[PathBuf]) -> Result<String> {
    let mut h = Sha256::new();
    let json =
        serde_json::to_string(spec).map_err(|e| Error::invalid("feature spec", e.to_string()))?;
    h.update(b"sudav-features/1\n");
    h.update(json.as_bytes());
    for p in paths {
        let meta = std::fs::metadata(p).map_err(|e| Error::io(p, e))?;
        let mtime = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        h.update(format!("\n{name}\t{}\t{mtime}", meta.len()).as_bytes());
    }
    let digest = h.finalize();
    Ok(digest[..16].iter().map(|b| format!("{b:02x}")).collect())
}

/// Where the cached matrix of a session lives for a key: `DIR/features/KEY.npy`.
pub fn cache_path(dir: &Path, key: &str) -> PathBuf {
    dir.join("features").join(format!("{key}.npy"))
}

/// A session's feature matrix, and why it could not be cached when it could not.
#[derive(Debug)]
pub struct Cached {
    /// The feature matrix.
    pub matrix: FeatureMatrix,
    /// The cache could not be written (a read-only or full disk): the matrix is right, but the
    /// next run computes it again. For the caller to show as a warning.
    pub not_cached: Option<Error>,
}

/// The feature matrix of the frames `paths` of session `dir` (one row per path, in order; each
/// frame `size`, the session camera's width and height, or an error naming it), read
/// from the cache when it matches the spec and the frames, else computed in parallel and cached;
/// `progress(n)` hears that `n` more frames are done (all of them at once on a cache hit). A
/// cache that cannot be written is not an error: [`Cached::not_cached`] says why.
///
/// `paths` should come from the validated session (`Session::frame_paths`), so that a PNG a
/// killed writer left without its `flown.csv` row never becomes a row.
///
/// ```no_run
/// use sudav::features::{cache::cached_features, FeatureSpec};
/// let paths = vec![std::path::PathBuf::from("session/frames/000000.png")];
/// let spec = FeatureSpec::default();
/// let m = cached_features("session".as_ref(), &paths, (320, 240), &spec, &|_| {}).unwrap();
/// if let Some(why) = &m.not_cached {
///     eprintln!("warning: features not cached: {why}");
/// }
/// println!("{} frames", m.matrix.rows);
/// ```
pub fn cached_features(
    dir: &Path,
    paths: &[PathBuf],
    size: (usize, usize),
    spec: &FeatureSpec,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Cached> {
    spec.validate()?;
    let key = cache_key(spec, paths)?;
    let path = cache_path(dir, &key);
    if path.exists() {
        if let Ok(m) = FeatureMatrix::load_npy(&path) {
            if m.rows == paths.len() && m.cols == spec.len() {
                progress(m.rows);
                return Ok(Cached {
                    matrix: m,
                    not_cached: None,
                });
            }
        }
    }
    let m = extract_session_paths(paths, size, spec, progress)?;
    let folder = dir.join("features");
    let saved = std::fs::create_dir_all(&folder)
        .map_err(|e| Error::io(&folder, e))
        .and_then(|()| m.save_npy(&path));
    Ok(Cached {
        matrix: m,
        not_cached: saved.err(),
    })
}
