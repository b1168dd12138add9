//! The on-disk session format that every command shares: writer, reader, validation.
//!
//! ```text
//! SESSION/
//!   session.json   format "sudav-session/1", source, camera, vehicle, seed, pilot, ...
//!   frames/        000000.png, 000001.png, ...  (8-bit gray)
//!   flown.csv      frame,t_s,yaw_flown,source[,x_m,y_m,heading_rad,collided]
//!   labels.csv     frame,yaw,labeller   (append-only; the last label of a frame wins)
//!   stored-features.npy, stored-features.json   the kept frames' features (sessions written
//!                  without frames/, `"frames": false` in session.json)
//! ```
//!
//! Writers are crash-safe against a killed process: files are written under a temporary name and
//! renamed, a frame's `flown.csv` row is appended (and flushed) only after its PNG is in place,
//! and every label is flushed as it is appended. [`Session::open`] validates all of it; see
//! `docs/session-format.md` for which defects are errors and which are warnings.

pub(crate) mod csvline;
mod labels;
mod meta;
mod reader;
mod stored;
mod writer;

pub use labels::{Label, LabelWriter};
pub use meta::{rfc3339_utc, Camera, Pilot, SessionMeta, Source, FORMAT};
pub use reader::{FlownRow, Session};
pub use stored::{StoredFeatures, STORED_FORMAT};
pub use writer::{stored_frame_bytes, SessionWriter};

use std::fmt;
use std::path::{Path, PathBuf};

/// The description file of a session.
pub const META_FILE: &str = "session.json";
/// The directory holding one PNG per frame.
pub const FRAMES_DIR: &str = "frames";
/// The flown commands, one row per frame.
pub const FLOWN_FILE: &str = "flown.csv";
/// The stored features of a session written without its frames (`stored`): one row per stored frame.
pub const FEATURES_FILE: &str = "stored-features.npy";
/// The index of [`FEATURES_FILE`]: the feature spec and the frame of each row.
pub const STORED_FILE: &str = "stored-features.json";
/// The labels, append-only.
pub const LABELS_FILE: &str = "labels.csv";
/// The header of `flown.csv` for drone and video sessions.
pub const FLOWN_HEADER: &str = "frame,t_s,yaw_flown,source";
/// The header of `flown.csv` for simulator sessions (with the pose).
pub const FLOWN_HEADER_SIM: &str = "frame,t_s,yaw_flown,source,x_m,y_m,heading_rad,collided";
/// The header of `labels.csv`.
pub const LABELS_HEADER: &str = "frame,yaw,labeller";

/// The file name of frame `i` inside `frames/`: six digits, zero-padded (`000042.png`).
pub fn frame_file_name(i: usize) -> String {
    format!("{i:06}.png")
}

/// The path of frame `i` of the session in `dir`.
pub fn frame_path_in(dir: &Path, i: usize) -> PathBuf {
    dir.join(FRAMES_DIR).join(frame_file_name(i))
}

/// Something odd in a session that did not stop it from loading (the row or file was skipped).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Warning {
    /// The file involved.
    pub path: PathBuf,
    /// 1-based line number, or 0 when not about a line.
    pub line: usize,
    /// What was wrong and what was done about it.
    pub reason: String,
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line > 0 {
            write!(f, "{}:{}: {}", self.path.display(), self.line, self.reason)
        } else {
            write!(f, "{}: {}", self.path.display(), self.reason)
        }
    }
}

/// A token usable in a CSV field of the session format: non-empty, no comma, quote or line break.
pub fn is_valid_token(s: &str) -> bool {
    !s.is_empty() && !s.contains([',', '"', '\n', '\r']) && s.trim() == s
}
