//! [`Session::open`]: reads and validates a session directory.

use super::csvline::{self, parse_field, parse_finite, parse_token, parse_yaw};
use super::labels::{read_labels, Label};
use super::meta::{SessionMeta, FORMAT};
use super::{frame_path_in, Warning, FLOWN_FILE, FLOWN_HEADER, FLOWN_HEADER_SIM};
use super::{FRAMES_DIR, META_FILE};
use crate::flight::SimPose;
use crate::image::GrayFrame;
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// One row of `flown.csv`: what was flown at a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FlownRow {
    /// The frame number (rows are numbered 0, 1, 2, ... without gaps).
    pub frame: usize,
    /// Seconds since the flight started.
    pub t_s: f64,
    /// The yaw command flown, in `[-1, 1]`.
    pub yaw_flown: f32,
    /// Who produced the command (`human`, `expert`, `model`, ...).
    pub source: String,
    /// The simulator's pose at the frame (simulator sessions only).
    pub pose: Option<SimPose>,
    /// The simulator's contact flag at the frame (false elsewhere).
    pub collided: bool,
}

/// A session directory, read and validated.
#[derive(Clone, Debug)]
pub struct Session {
    dir: PathBuf,
    /// The contents of `session.json`.
    pub meta: SessionMeta,
    flown: Vec<FlownRow>,
    labels: BTreeMap<usize, Label>,
    /// What was odd but skipped while reading (torn last lines, frames without rows, ...).
    pub warnings: Vec<Warning>,
}

impl Session {
    /// Reads and validates the session in `dir`.
    ///
    /// Errors (naming the file and line): no or malformed `session.json`, an unknown format
    /// version, a malformed header, a row with the wrong number of fields, an unparsable or
    /// non-finite number, a yaw or label outside `[-1, 1]`, duplicate, out-of-order or missing
    /// frame numbers, a row whose PNG does not exist (in a session with frames), a label for a
    /// frame that does not exist.
    /// Warnings (the row or file is skipped): a torn last line of `flown.csv` or `labels.csv`,
    /// frame PNGs without a row, leftover temporary files.
    pub fn open(dir: impl AsRef<Path>) -> Result<Session> {
        let dir = dir.as_ref().to_path_buf();
        let meta = read_meta(&dir)?;
        let mut warnings = Vec::new();
        let flown = read_flown(&dir, meta.frames, &mut warnings)?;
        if meta.frames {
            scan_frames(&dir, flown.len(), &mut warnings)?;
        }
        let labels = read_labels(&dir, flown.len(), &mut warnings)?;
        Ok(Session {
            dir,
            meta,
            flown,
            labels,
            warnings,
        })
    }

    /// The session directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The number of frames (rows of `flown.csv`).
    pub fn frame_count(&self) -> usize {
        self.flown.len()
    }

    /// Whether the session holds its frames (`frames/`); one written without them stores the
    /// features of some frames instead ([`Session::stored_features`]).
    pub fn has_frames(&self) -> bool {
        self.meta.frames
    }

    /// An error naming the session when it was written without its frames: `what` needs them
    /// (relabelling shows them, `features` and `predict` compute from them).
    pub fn require_frames(&self, what: &str) -> Result<()> {
        if self.meta.frames {
            return Ok(());
        }
        Err(Error::invalid(
            "session",
            format!(
                "{} was written without its frames (a `dagger --sim` run without \
                 --keep-frames), so {what} cannot read them; it stores the features of its kept \
                 frames, which `train` and `dagger --resume` use",
                self.dir.display()
            ),
        ))
    }

    /// The features the session stores in place of frames (`None` when it stores none).
    /// Errors name the file (see `docs/session-format.md`).
    pub fn stored_features(&self) -> Result<Option<super::StoredFeatures>> {
        super::stored::read(&self.dir, self.flown.len())
    }

    /// The PNG paths of all frames, in frame order (only frames with a `flown.csv` row).
    pub fn frame_paths(&self) -> Vec<PathBuf> {
        (0..self.frame_count())
            .map(|i| self.frame_path(i))
            .collect()
    }

    /// The path of frame `i`'s PNG.
    pub fn frame_path(&self, i: usize) -> PathBuf {
        frame_path_in(&self.dir, i)
    }

    /// Decodes frame `i` (an 8-bit gray PNG; other PNG colour types are converted to gray).
    pub fn load_frame(&self, i: usize) -> Result<GrayFrame> {
        if i >= self.flown.len() {
            return Err(Error::invalid(
                "frame",
                format!("{i}: the session has {} frames", self.flown.len()),
            ));
        }
        self.require_frames("this command")?;
        let path = self.frame_path(i);
        let img = image::open(&path).map_err(|e| Error::Image {
            path: path.clone(),
            reason: e.to_string(),
        })?;
        let gray = img.into_luma8();
        let (w, h) = (gray.width() as usize, gray.height() as usize);
        let cam = self.meta.camera;
        if w != cam.width || h != cam.height {
            return Err(Error::Image {
                path,
                reason: format!(
                    "{w}x{h}, but session.json's camera is {}x{}",
                    cam.width, cam.height
                ),
            });
        }
        Ok(GrayFrame {
            width: w,
            height: h,
            data: gray.into_raw(),
        })
    }

    /// All rows of `flown.csv`, in frame order (`flown()[i].frame == i`).
    pub fn flown(&self) -> &[FlownRow] {
        &self.flown
    }

    /// The labels by frame (the last label of a frame in `labels.csv` wins).
    pub fn labels(&self) -> &BTreeMap<usize, Label> {
        &self.labels
    }

    /// The first frame without a label, if any (where a relabelling resumes).
    pub fn first_unlabelled(&self) -> Option<usize> {
        (0..self.flown.len()).find(|i| !self.labels.contains_key(i))
    }

    /// Re-reads `labels.csv` (after another process appended to it); new warnings are added.
    pub fn reload_labels(&mut self) -> Result<()> {
        self.labels = read_labels(&self.dir, self.flown.len(), &mut self.warnings)?;
        Ok(())
    }
}

fn read_meta(dir: &Path) -> Result<SessionMeta> {
    let path = dir.join(META_FILE);
    let text = fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| Error::parse(&path, e.line(), format!("not valid JSON: {e}")))?;
    match value.get("format").and_then(|f| f.as_str()) {
        Some(FORMAT) => {}
        Some(other) => {
            return Err(Error::parse(
                &path,
                0,
                format!("unknown format version `{other}` (this sudav reads `{FORMAT}`)"),
            ))
        }
        None => {
            return Err(Error::parse(
                &path,
                0,
                format!("no \"format\" string (expected `{FORMAT}`)"),
            ))
        }
    }
    serde_json::from_value(value).map_err(|e| Error::parse(&path, 0, e.to_string()))
}

fn read_flown(dir: &Path, frames: bool, warnings: &mut Vec<Warning>) -> Result<Vec<FlownRow>> {
    let path = dir.join(FLOWN_FILE);
    let bytes = fs::read(&path).map_err(|e| Error::io(&path, e))?;
    let text = String::from_utf8(bytes).map_err(|e| {
        Error::parse(
            &path,
            0,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })?;
    let (header, lines) = csvline::split(&path, &text)?;
    let sim = if header.join(",") == FLOWN_HEADER_SIM {
        true
    } else {
        csvline::check_header(&path, &header, &FLOWN_HEADER.split(',').collect::<Vec<_>>())
            .map_err(|_| {
                Error::parse(
                    &path,
                    1,
                    format!(
                        "header is `{}`, expected `{FLOWN_HEADER}` or `{FLOWN_HEADER_SIM}`",
                        header.join(",")
                    ),
                )
            })?;
        false
    };
    let mut rows: Vec<FlownRow> = Vec::with_capacity(lines.len());
    let mut row_lines: Vec<usize> = Vec::with_capacity(lines.len());
    for l in lines {
        let row = match parse_row(&path, l.number, &l.fields, sim) {
            Ok(r) => r,
            Err(e) if l.unterminated => {
                warnings.push(Warning {
                    path: path.clone(),
                    line: l.number,
                    reason: format!(
                        "torn last line skipped (a killed writer?): {}",
                        csvline::reason(&e)
                    ),
                });
                continue;
            }
            Err(e) => return Err(e),
        };
        let expected = rows.len();
        if row.frame < expected {
            let first = row_lines[row.frame];
            let what = format!("duplicate frame {} (first at line {first})", row.frame);
            return Err(Error::parse(&path, l.number, what));
        }
        if row.frame > expected {
            let missing = if row.frame == expected + 1 {
                format!("frame {expected} is missing")
            } else {
                format!("frames {expected}..{} are missing", row.frame - 1)
            };
            return Err(Error::parse(
                &path,
                l.number,
                format!(
                    "frame {}: {missing} (frames are numbered 0, 1, 2, ...)",
                    row.frame
                ),
            ));
        }
        let png = frame_path_in(dir, row.frame);
        if frames && !png.is_file() {
            return Err(Error::parse(
                &path,
                l.number,
                format!("frame {}: {} does not exist", row.frame, png.display()),
            ));
        }
        row_lines.push(l.number);
        rows.push(row);
    }
    Ok(rows)
}

fn parse_row(path: &Path, line: usize, f: &[&str], sim: bool) -> Result<FlownRow> {
    let n = if sim { 8 } else { 4 };
    if f.len() != n {
        return Err(Error::parse(
            path,
            line,
            format!("expected {n} fields, found {}", f.len()),
        ));
    }
    let frame: usize = parse_field(path, line, "frame", f[0])?;
    let t_s = parse_finite(path, line, "t_s", f[1])?;
    let yaw_flown = parse_yaw(path, line, "yaw_flown", f[2])?;
    parse_token(path, line, "source", f[3])?;
    let (pose, collided) = if sim {
        let pose = SimPose {
            x_m: parse_finite(path, line, "x_m", f[4])?,
            y_m: parse_finite(path, line, "y_m", f[5])?,
            heading_rad: parse_finite(path, line, "heading_rad", f[6])?,
        };
        let collided = match f[7] {
            "0" | "false" => false,
            "1" | "true" => true,
            other => {
                return Err(Error::parse(
                    path,
                    line,
                    format!("collided: `{other}` is not 0 or 1"),
                ));
            }
        };
        (Some(pose), collided)
    } else {
        (None, false)
    };
    Ok(FlownRow {
        frame,
        t_s,
        yaw_flown,
        source: f[3].to_string(),
        pose,
        collided,
    })
}

/// Warns about files in `frames/` that no row refers to (a crash between rename and append).
fn scan_frames(dir: &Path, rows: usize, warnings: &mut Vec<Warning>) -> Result<()> {
    let frames = dir.join(FRAMES_DIR);
    let entries = match fs::read_dir(&frames) {
        Ok(it) => it,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && rows == 0 => return Ok(()),
        Err(e) => return Err(Error::io(&frames, e)),
    };
    let mut orphans: Vec<String> = Vec::new();
    let mut temps: Vec<String> = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(&frames, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        // `.NAME.tmp-PID` from a killed writer; `NAME.tmp` from sudav before the one scheme.
        if crate::atomic::is_temporary(&name) || name.ends_with(".tmp") {
            temps.push(name);
        } else if let Some(stem) = name.strip_suffix(".png") {
            if let Ok(i) = stem.parse::<usize>() {
                if i >= rows {
                    orphans.push(name);
                }
            }
        }
    }
    orphans.sort();
    temps.sort();
    if !orphans.is_empty() {
        warnings.push(Warning {
            path: frames.clone(),
            line: 0,
            reason: format!(
                "{} frame file(s) without a row in flown.csv ignored ({}{})",
                orphans.len(),
                orphans[0],
                if orphans.len() > 1 { ", ..." } else { "" }
            ),
        });
    }
    if !temps.is_empty() {
        warnings.push(Warning {
            path: frames,
            line: 0,
            reason: format!(
                "{} leftover temporary file(s) ignored ({})",
                temps.len(),
                temps[0]
            ),
        });
    }
    Ok(())
}
