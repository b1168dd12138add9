//! `labels.csv`: the expert's yaw per frame, append-only; a later label for a frame wins.

use super::csvline::{self, parse_field, parse_token, parse_yaw};
use super::{is_valid_token, Warning, LABELS_FILE, LABELS_HEADER};
use crate::{atomic, Error, Result};
use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// What a new, empty `labels.csv` holds.
pub(crate) const LABEL_FILE_START: &str = "frame,yaw,labeller\n";

/// The label of one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    /// The yaw command the labeller gave, in `[-1, 1]`.
    pub yaw: f32,
    /// Who gave it (`human`, `expert`, ...).
    pub labeller: String,
    /// The line of `labels.csv` it came from (1-based).
    pub line: usize,
}

/// Appends labels to a session's `labels.csv`, each written and flushed at once.
pub struct LabelWriter {
    path: PathBuf,
    file: File,
    line: String,
}

/// Checks a label before it is written: `yaw` finite in `[-1, 1]`, `labeller` a valid token.
pub(crate) fn check_label(yaw: f32, labeller: &str) -> Result<()> {
    if !yaw.is_finite() || !(-1.0..=1.0).contains(&yaw) {
        return Err(Error::invalid("label", format!("{yaw} is outside [-1, 1]")));
    }
    if !is_valid_token(labeller) {
        return Err(Error::invalid(
            "labeller",
            format!("`{labeller}` (no commas, quotes or blanks)"),
        ));
    }
    Ok(())
}

impl LabelWriter {
    /// Opens `labels.csv` of the session in `dir` for appending (created with its header if
    /// missing). A torn last line left by a killed writer is cut off first (kept, with a line end
    /// added, if it is a complete label).
    pub fn open(dir: impl AsRef<Path>) -> Result<Self> {
        let path = dir.as_ref().join(LABELS_FILE);
        if !path.exists() {
            atomic::write(&path, LABEL_FILE_START.as_bytes())?;
        }
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        repair_tail(&path, &mut file)?;
        Ok(LabelWriter {
            path,
            file,
            line: String::new(),
        })
    }

    /// Appends the label `yaw` of `frame` by `labeller` and flushes it to the file.
    pub fn append(&mut self, frame: usize, yaw: f32, labeller: &str) -> Result<()> {
        check_label(yaw, labeller)?;
        self.line.clear();
        self.line.push_str(&format!("{frame},{yaw},{labeller}\n"));
        self.file
            .write_all(self.line.as_bytes())
            .map_err(|e| Error::io(&self.path, e))?;
        self.file.flush().map_err(|e| Error::io(&self.path, e))
    }

    /// Syncs the file to the disk (labels are already in the OS after each append).
    pub fn sync(&mut self) -> Result<()> {
        self.file.sync_all().map_err(|e| Error::io(&self.path, e))
    }
}

/// Makes sure the file ends with a line end: a torn tail is removed, a complete one terminated.
fn repair_tail(path: &Path, file: &mut File) -> Result<()> {
    let io = |e| Error::io(path, e);
    let len = file.metadata().map_err(io)?.len();
    if len == 0 {
        file.write_all(LABEL_FILE_START.as_bytes()).map_err(io)?;
        return Ok(());
    }
    // Read back at most the last few KiB to find the last line end.
    let back = len.min(4096);
    file.seek(SeekFrom::Start(len - back)).map_err(io)?;
    let mut tail = Vec::with_capacity(back as usize);
    file.read_to_end(&mut tail).map_err(io)?;
    if tail.last() == Some(&b'\n') {
        return Ok(());
    }
    let start = tail.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1);
    let fragment = String::from_utf8_lossy(&tail[start..]).into_owned();
    let is_header = len - back + start as u64 == 0;
    if is_header
        || parse_label_fields(
            path,
            0,
            &fragment.split(',').map(str::trim).collect::<Vec<_>>(),
        )
        .is_ok()
    {
        file.write_all(b"\n").map_err(io)?;
    } else {
        file.set_len(len - back + start as u64).map_err(io)?;
    }
    Ok(())
}

fn parse_label_fields(path: &Path, line: usize, f: &[&str]) -> Result<(usize, f32, String)> {
    if f.len() != 3 {
        return Err(Error::parse(
            path,
            line,
            format!("expected 3 fields (frame,yaw,labeller), found {}", f.len()),
        ));
    }
    let frame: usize = parse_field(path, line, "frame", f[0])?;
    let yaw = parse_yaw(path, line, "yaw", f[1])?;
    let labeller = parse_token(path, line, "labeller", f[2])?;
    Ok((frame, yaw, labeller.to_string()))
}

/// Reads `labels.csv` (missing = no labels) of a session with `frame_count` frames.
pub(crate) fn read_labels(
    dir: &Path,
    frame_count: usize,
    warnings: &mut Vec<Warning>,
) -> Result<BTreeMap<usize, Label>> {
    let path = dir.join(LABELS_FILE);
    let text = match fs::read(&path) {
        Ok(bytes) => String::from_utf8(bytes).map_err(|e| {
            Error::parse(
                &path,
                0,
                format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
            )
        })?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(BTreeMap::new()),
        Err(e) => return Err(Error::io(&path, e)),
    };
    let (header, lines) = csvline::split(&path, &text)?;
    csvline::check_header(
        &path,
        &header,
        &LABELS_HEADER.split(',').collect::<Vec<_>>(),
    )?;
    let mut labels = BTreeMap::new();
    for l in lines {
        let (frame, yaw, labeller) = match parse_label_fields(&path, l.number, &l.fields) {
            Ok(v) => v,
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
        if frame >= frame_count {
            return Err(Error::parse(
                &path,
                l.number,
                format!("label for frame {frame}, but the session has {frame_count} frames"),
            ));
        }
        labels.insert(
            frame,
            Label {
                yaw,
                labeller,
                line: l.number,
            },
        );
    }
    Ok(labels)
}
