//! [`SessionWriter`]: records a flight as a session directory, crash-safe against a killed process.

use super::labels::{LabelWriter, LABEL_FILE_START};
use super::meta::{SessionMeta, Source, FORMAT};
use super::{frame_path_in, is_valid_token, FLOWN_FILE, FLOWN_HEADER, FLOWN_HEADER_SIM};
use super::{FEATURES_FILE, FRAMES_DIR, LABELS_FILE, META_FILE, STORED_FILE};
use crate::features::FeatureSpec;
use crate::flight::{Ending, Observation, Recorder};
use crate::image::GrayFrame;
use crate::{atomic, Error, Result};
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};
use std::fmt::Write as _;
use std::fs::{self, File, OpenOptions};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Writes a session: one PNG and one `flown.csv` row per frame, and `session.json`.
///
/// Order per frame: the PNG is written as `frames/.NNNNNN.png.tmp-PID` and renamed to its name, then
/// its `flown.csv` row is appended in one write (and, when the pilot is a demonstrator, its label
/// to `labels.csv`). A row therefore exists only for a complete frame.
///
/// A session whose `meta.frames` is false is written without `frames/`: the rows only, and the
/// features of the frames the caller keeps ([`SessionWriter::store_features`]).
pub struct SessionWriter {
    dir: PathBuf,
    meta: SessionMeta,
    flown: File,
    labels: Option<LabelWriter>,
    /// The pilot is a demonstrator: [`SessionWriter::write`] labels each frame with its command.
    auto_labels: bool,
    sim_columns: bool,
    row_source: String,
    frames: usize,
    png: Vec<u8>,
    line: String,
}

impl SessionWriter {
    /// Creates the session in `dir` (made if missing). An existing session there is an error
    /// unless `overwrite` is set, which removes the session's own files first (session.json,
    /// flown.csv, labels.csv, navdata.csv, frames/, the stored features, the feature cache
    /// features/, and the metrics.json, plot.png and plot.svg `fly -o` writes beside it),
    /// leaving anything else.
    ///
    /// When `meta.pilot` is a demonstrator (a person or the expert), each flown command is also
    /// appended to `labels.csv` as that frame's label, labelled by the pilot's token.
    pub fn create(dir: impl AsRef<Path>, meta: SessionMeta, overwrite: bool) -> Result<Self> {
        let dir = dir.as_ref().to_path_buf();
        if meta.format != FORMAT {
            return Err(Error::invalid(
                "session format",
                format!("`{}`, expected `{FORMAT}`", meta.format),
            ));
        }
        if meta.camera.width == 0 || meta.camera.height == 0 {
            return Err(Error::invalid(
                "camera",
                "width and height must be positive",
            ));
        }
        fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        let frames_dir = dir.join(FRAMES_DIR);
        let occupied = [
            META_FILE,
            FLOWN_FILE,
            LABELS_FILE,
            NAVDATA_FILE,
            FEATURES_FILE,
            STORED_FILE,
        ]
        .iter()
        .any(|f| dir.join(f).exists())
            || dir_has_entries(&frames_dir)?;
        if occupied {
            if !overwrite {
                return Err(Error::invalid(
                    "output directory",
                    format!(
                        "{} already holds a session: pass --overwrite to replace it",
                        dir.display()
                    ),
                ));
            }
            remove_session_files(&dir)?;
        }
        if meta.frames {
            fs::create_dir_all(&frames_dir).map_err(|e| Error::io(&frames_dir, e))?;
        }

        let sim_columns = meta.source == Source::Sim;
        let header = if sim_columns {
            FLOWN_HEADER_SIM
        } else {
            FLOWN_HEADER
        };
        let flown_path = dir.join(FLOWN_FILE);
        atomic::write(&flown_path, format!("{header}\n").as_bytes())?;
        atomic::write(&dir.join(LABELS_FILE), LABEL_FILE_START.as_bytes())?;
        let flown = OpenOptions::new()
            .append(true)
            .open(&flown_path)
            .map_err(|e| Error::io(&flown_path, e))?;
        let labels = if meta.pilot.is_demonstrator() {
            Some(LabelWriter::open(&dir)?)
        } else {
            None
        };
        let row_source = meta.pilot.token().to_string();
        write_meta(&dir, &meta)?;
        Ok(SessionWriter {
            dir,
            meta,
            flown,
            auto_labels: labels.is_some(),
            labels,
            sim_columns,
            row_source,
            frames: 0,
            png: Vec::new(),
            line: String::new(),
        })
    }

    /// The session directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The description written to `session.json`.
    pub fn meta(&self) -> &SessionMeta {
        &self.meta
    }

    /// Frames written so far (the next frame's number).
    pub fn frames_written(&self) -> usize {
        self.frames
    }

    /// Sets the `source` column of the following rows (default: the pilot's token), e.g. when a
    /// DAgger mixture hands control between model and expert.
    pub fn set_row_source(&mut self, source: &str) -> Result<()> {
        if !is_valid_token(source) {
            return Err(Error::invalid(
                "row source",
                format!("`{source}` (no commas, quotes or blanks)"),
            ));
        }
        self.row_source = source.to_string();
        Ok(())
    }

    /// Writes one frame and the command flown for it; returns the frame's number.
    ///
    /// `collided` is the simulator's contact flag at this frame (ignored for other sources).
    pub fn write(&mut self, obs: &Observation, yaw_flown: f32, collided: bool) -> Result<usize> {
        let label = self.auto_labels.then_some(yaw_flown);
        let labeller = self.row_source.clone();
        self.write_row(
            obs,
            yaw_flown,
            collided,
            label.map(|y| (y, labeller.as_str())),
        )
    }

    /// Writes one frame with its flown command and an explicit label (`None`: the frame stays
    /// unlabelled, whoever the pilot is), e.g. footage imported with labels for some frames.
    /// Returns the frame's number.
    pub fn write_with_label(
        &mut self,
        obs: &Observation,
        yaw_flown: f32,
        label: Option<(f32, &str)>,
    ) -> Result<usize> {
        if let Some((yaw, labeller)) = label {
            super::labels::check_label(yaw, labeller)?;
            if self.labels.is_none() {
                self.labels = Some(LabelWriter::open(&self.dir)?);
            }
        }
        self.write_row(obs, yaw_flown, false, label)
    }

    fn write_row(
        &mut self,
        obs: &Observation,
        yaw_flown: f32,
        collided: bool,
        label: Option<(f32, &str)>,
    ) -> Result<usize> {
        let frame = &obs.frame;
        let cam = self.meta.camera;
        if frame.width != cam.width
            || frame.height != cam.height
            || frame.data.len() != cam.width * cam.height
        {
            return Err(Error::invalid(
                "frame",
                format!(
                    "{}x{} does not match the session camera {}x{}",
                    frame.width, frame.height, cam.width, cam.height
                ),
            ));
        }
        if !yaw_flown.is_finite() || !(-1.0..=1.0).contains(&yaw_flown) {
            return Err(Error::invalid(
                "yaw command",
                format!("{yaw_flown} is outside [-1, 1]"),
            ));
        }
        if !obs.t_s.is_finite() {
            return Err(Error::invalid("frame time", format!("{}", obs.t_s)));
        }
        let i = self.frames;
        self.line.clear();
        // Writing to a String cannot fail.
        let _ = write!(self.line, "{i},{},{yaw_flown},{}", obs.t_s, self.row_source);
        if self.sim_columns {
            let Some(p) = obs.pose else {
                return Err(Error::invalid(
                    "observation",
                    "a simulator session needs the pose of every frame",
                ));
            };
            let _ = write!(
                self.line,
                ",{},{},{},{}",
                p.x_m,
                p.y_m,
                p.heading_rad,
                u8::from(collided)
            );
        }
        self.line.push('\n');

        if self.meta.frames {
            let path = frame_path_in(&self.dir, i);
            encode_png(frame, &mut self.png).map_err(|reason| Error::Image {
                path: path.clone(),
                reason,
            })?;
            // The frames directory is new or was emptied by `create`: no leftovers to sweep.
            atomic::write_opts(&path, &self.png, atomic::Options::FRESH)?;
        }
        let flown_path = self.dir.join(FLOWN_FILE);
        self.flown
            .write_all(self.line.as_bytes())
            .map_err(|e| Error::io(&flown_path, e))?;
        self.flown.flush().map_err(|e| Error::io(&flown_path, e))?;
        if let (Some(labels), Some((yaw, labeller))) = (&mut self.labels, label) {
            labels.append(i, yaw, labeller)?;
        }
        self.frames += 1;
        Ok(i)
    }

    /// Stores the features of `frames` (increasing frame numbers already written; `x` row-major,
    /// one row of `spec.len()` per frame), replacing any stored before: what a session without
    /// frames keeps for training and resuming (`stored-features.npy` and `.json`).
    pub fn store_features(
        &mut self,
        spec: &FeatureSpec,
        frames: &[usize],
        x: &[f32],
    ) -> Result<()> {
        if let Some(&last) = frames.last().filter(|&&f| f >= self.frames) {
            return Err(Error::invalid(
                "stored features",
                format!("frame {last}, but {} frames were written", self.frames),
            ));
        }
        super::stored::write(&self.dir, spec, frames, x)
    }

    /// Records how the flight ended in `session.json` and syncs the files to disk. A
    /// simulator flight that ended in a collision has its last frame (the one whose command
    /// flew into the trunk) marked `collided` in `flown.csv`.
    pub fn finish(&mut self, ending: Option<Ending>) -> Result<()> {
        self.meta.ending = ending;
        let flown_path = self.dir.join(FLOWN_FILE);
        if ending == Some(Ending::Collision) && self.sim_columns && self.frames > 0 {
            mark_last_collided(&flown_path)?;
        }
        self.flown
            .sync_all()
            .map_err(|e| Error::io(&flown_path, e))?;
        if let Some(labels) = &mut self.labels {
            labels.sync()?;
        }
        write_meta(&self.dir, &self.meta)
    }
}

impl Recorder for SessionWriter {
    /// Writes the frame with `collided = false` (the loop stops at a collision; `finish` records it).
    fn record(&mut self, obs: &Observation, yaw: f32) -> Result<()> {
        self.write(obs, yaw, false).map(|_| ())
    }
}

/// Sets the `collided` field of the last row of `flown.csv` to `1` in place: the row ends in
/// `,0\n` (the writer's own), and the one byte is overwritten, so a killed process leaves the
/// row either as it was or marked.
fn mark_last_collided(path: &Path) -> Result<()> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let mut f = OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    let len = f.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut tail = [0u8; 3];
    if len < 3 {
        return Err(Error::invalid("flown.csv", "no row to mark as collided"));
    }
    f.seek(SeekFrom::Start(len - 3))
        .and_then(|_| f.read_exact(&mut tail))
        .map_err(|e| Error::io(path, e))?;
    match &tail {
        b",1\n" => Ok(()),
        b",0\n" => f
            .seek(SeekFrom::Start(len - 2))
            .and_then(|_| f.write_all(b"1"))
            .and_then(|_| f.sync_all())
            .map_err(|e| Error::io(path, e)),
        _ => Err(Error::invalid(
            "flown.csv",
            format!(
                "{}: the last row does not end in a collided field",
                path.display()
            ),
        )),
    }
}

/// The bytes a frame takes in a session's `frames/` (its PNG, as [`SessionWriter`] encodes it):
/// for estimating what a run will write before it starts.
pub fn stored_frame_bytes(frame: &GrayFrame) -> Result<usize> {
    let mut png = Vec::new();
    encode_png(frame, &mut png).map_err(|reason| Error::Image {
        path: PathBuf::from(FRAMES_DIR),
        reason,
    })?;
    Ok(png.len())
}

/// Encodes an 8-bit gray PNG into `out` (cleared first).
fn encode_png(frame: &GrayFrame, out: &mut Vec<u8>) -> std::result::Result<(), String> {
    out.clear();
    let enc = PngEncoder::new_with_quality(&mut *out, CompressionType::Fast, FilterType::Adaptive);
    enc.write_image(
        &frame.data,
        frame.width as u32,
        frame.height as u32,
        ExtendedColorType::L8,
    )
    .map_err(|e| e.to_string())
}

/// Writes `session.json` atomically.
pub(crate) fn write_meta(dir: &Path, meta: &SessionMeta) -> Result<()> {
    let path = dir.join(META_FILE);
    let mut text = serde_json::to_string_pretty(meta)
        .map_err(|e| Error::invalid("session.json", e.to_string()))?;
    text.push('\n');
    atomic::write(&path, text.as_bytes())
}

fn dir_has_entries(dir: &Path) -> Result<bool> {
    match fs::read_dir(dir) {
        Ok(mut it) => Ok(it.next().is_some()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(Error::io(dir, e)),
    }
}

/// Removes a session's own files (and their temporaries, also those of older sudav versions,
/// `NAME.tmp`) from `dir`, nothing else.
fn remove_session_files(dir: &Path) -> Result<()> {
    for name in [
        META_FILE,
        FLOWN_FILE,
        LABELS_FILE,
        NAVDATA_FILE,
        METRICS_FILE,
        PLOT_FILE,
        PLOT_SVG_FILE,
        FEATURES_FILE,
        STORED_FILE,
    ] {
        atomic::sweep(&dir.join(name));
        for suffix in ["", ".tmp"] {
            let p = dir.join(format!("{name}{suffix}"));
            match fs::remove_file(&p) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(Error::io(&p, e)),
            }
        }
    }
    for sub in [FRAMES_DIR, FEATURES_DIR] {
        let path = dir.join(sub);
        match fs::remove_dir_all(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(Error::io(&path, e)),
        }
    }
    Ok(())
}

/// `navdata.csv` of drone sessions (written by `crate::drone::navlog`).
const NAVDATA_FILE: &str = "navdata.csv";
/// The flight's metrics and top-down plot that `fly -o` writes beside a simulator session.
const METRICS_FILE: &str = "metrics.json";
/// See [`METRICS_FILE`].
const PLOT_FILE: &str = "plot.png";
/// See [`METRICS_FILE`]: the plot as SVG (the PNG shows the same).
const PLOT_SVG_FILE: &str = "plot.svg";
/// The session's feature cache (`crate::features::cache`).
const FEATURES_DIR: &str = "features";
