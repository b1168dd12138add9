//! Footage recorded elsewhere as a session (`record --video FILE --labels CSV -o DIR`).
//!
//! OpenCV's `VideoCapture` reads the file; each frame becomes a 320 x 240 gray frame the way the
//! drone's video does (8-bit BT.601 luma, then the same area-averaging resize), and the labels
//! come from the CSV (`frame,yaw` or `t_s,yaw`, read by the session's CSV reader). Everything is
//! checked before the session is created: the CSV (numbers, range, duplicates) and the frame
//! count of the video (one pass of `grab`), so a bad input leaves no half-imported session.

use crate::features::FeatureSpec;
use crate::flight::Observation;
use crate::image::mat::MatToFrame;
use crate::image::GrayFrame;
use crate::session::csvline;
use crate::session::{Camera, Pilot, SessionMeta, SessionWriter, Source};
use crate::{Error, Result};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The `source` column of the imported frames' flown.csv rows (nothing was flown by sudav).
const ROW_SOURCE: &str = "video";
/// The labeller of the imported labels.
const LABELLER: &str = "human";

/// What to import.
#[derive(Clone, Debug)]
pub struct Options {
    /// The video file (anything OpenCV's VideoCapture reads).
    pub video: PathBuf,
    /// The labels CSV.
    pub labels: PathBuf,
    /// The session directory to write.
    pub output: PathBuf,
    /// Replace a session already there.
    pub overwrite: bool,
}

/// What was imported.
#[derive(Clone, Debug)]
pub struct Report {
    /// Frames of the video (all imported).
    pub frames: usize,
    /// Frames with a label.
    pub labelled: usize,
    /// The video's frame rate, if it reports one.
    pub fps: Option<f64>,
}

/// What the import tells its caller as it goes.
pub enum Event {
    /// Frame `i` was written.
    Frame(usize),
}

/// How the CSV names a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Key {
    /// A 0-based frame index.
    Frame(usize),
    /// Seconds from the start of the video.
    Time(f64),
}

/// One label row of the CSV.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// Its line in the CSV.
    pub line: usize,
    /// The frame it labels.
    pub key: Key,
    /// The label.
    pub yaw: f32,
}

/// Reads the labels CSV: a header `frame,yaw` or `t_s,yaw`, then `KEY,YAW` rows; blank lines
/// and `#` comments skipped. Errors name the file and the line.
pub fn read_labels(path: &Path) -> Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    if text
        .lines()
        .all(|l| l.trim().is_empty() || l.trim().starts_with('#'))
    {
        return Err(Error::parse(
            path,
            1,
            "empty: expected the header `frame,yaw` or `t_s,yaw`",
        ));
    }
    let (header, lines) = csvline::split_commented(path, &text)?;
    let time = match header.as_slice() {
        ["frame", "yaw"] => false,
        ["t_s", "yaw"] => true,
        _ => {
            let line = text
                .lines()
                .position(|l| !(l.trim().is_empty() || l.trim().starts_with('#')))
                .map_or(1, |i| i + 1);
            return Err(Error::parse(
                path,
                line,
                format!(
                    "the header must be `frame,yaw` (0-based frame index) or `t_s,yaw` (seconds \
                     from the start of the video), not `{}`",
                    header.join(",")
                ),
            ));
        }
    };
    let mut rows = Vec::with_capacity(lines.len());
    for l in &lines {
        let line = l.number;
        let [key, yaw] = l.fields.as_slice() else {
            return Err(Error::parse(
                path,
                line,
                format!("expected 2 fields (key,yaw), found {}", l.fields.len()),
            ));
        };
        let key = if time {
            let t: f64 = key.parse().map_err(|_| {
                Error::parse(path, line, format!("t_s: cannot parse `{key}` as seconds"))
            })?;
            if !(t.is_finite() && t >= 0.0) {
                return Err(Error::parse(
                    path,
                    line,
                    format!("t_s: {t} is not a time >= 0 s"),
                ));
            }
            Key::Time(t)
        } else {
            Key::Frame(key.parse().map_err(|_| {
                Error::parse(
                    path,
                    line,
                    format!("frame: cannot parse `{key}` as a frame index (0, 1, ...)"),
                )
            })?)
        };
        let yaw = csvline::parse_yaw(path, line, "yaw", yaw)?;
        rows.push(Row { line, key, yaw });
    }
    Ok(rows)
}

/// The labels by frame index (with their CSV line); errors (past the end, duplicates) name the
/// CSV and the line. Time keys go to the nearest frame: frame i is shown at i / fps seconds.
pub fn assign(
    rows: &[Row],
    csv: &Path,
    video: &Path,
    frames: usize,
    fps: Option<f64>,
) -> Result<BTreeMap<usize, (f32, usize)>> {
    let mut labels: BTreeMap<usize, (f32, usize)> = BTreeMap::new();
    for r in rows {
        let frame = match r.key {
            Key::Frame(i) => i,
            Key::Time(t) => {
                let Some(fps) = fps else {
                    return Err(Error::parse(
                        csv,
                        r.line,
                        format!(
                            "t_s needs the video's frame rate, but {} reports none: label by \
                             `frame,yaw` instead",
                            video.display()
                        ),
                    ));
                };
                let i = (t * fps).round();
                if i >= frames as f64 {
                    return Err(Error::parse(
                        csv,
                        r.line,
                        format!(
                            "t_s {t} s is past the end of the video {} ({frames} frames, {:.3} s \
                             at {fps} fps)",
                            video.display(),
                            frames as f64 / fps
                        ),
                    ));
                }
                i as usize
            }
        };
        if frame >= frames {
            return Err(Error::parse(
                csv,
                r.line,
                format!(
                    "frame {frame} is past the end of the video {} ({frames} frames: 0 to {})",
                    video.display(),
                    frames.saturating_sub(1)
                ),
            ));
        }
        if let Some((_, first)) = labels.insert(frame, (r.yaw, r.line)) {
            return Err(Error::parse(
                csv,
                r.line,
                format!("duplicate label for frame {frame} (already labelled on line {first})"),
            ));
        }
    }
    Ok(labels)
}

/// An error reading the video `path`.
fn video_error(path: &Path, what: impl std::fmt::Display) -> Error {
    Error::Video {
        path: path.to_path_buf(),
        reason: what.to_string(),
    }
}

/// Opens the video; an error names the file.
fn open(path: &Path) -> Result<VideoCapture> {
    std::fs::metadata(path).map_err(|e| video_error(path, e))?;
    let name = path
        .to_str()
        .ok_or_else(|| video_error(path, "the path is not UTF-8 (OpenCV needs UTF-8)"))?;
    let cap = VideoCapture::from_file(name, videoio::CAP_ANY).map_err(|e| video_error(path, e))?;
    if !cap.is_opened().unwrap_or(false) {
        return Err(video_error(
            path,
            "OpenCV cannot open it (not a video, or no codec for it)",
        ));
    }
    Ok(cap)
}

/// Imports the video of `opts` with its labels as a session; `on_event` hears each frame.
pub fn run(opts: &Options, on_event: &mut dyn FnMut(Event)) -> Result<Report> {
    let (video, csv, out) = (&opts.video, &opts.labels, &opts.output);
    let rows = read_labels(csv)?;
    // First pass: the exact frame count (the container's count is only an estimate).
    let mut cap = open(video)?;
    let fps = cap
        .get(videoio::CAP_PROP_FPS)
        .ok()
        .filter(|f| f.is_finite() && *f > 0.0);
    let (src_w, src_h) = (
        cap.get(videoio::CAP_PROP_FRAME_WIDTH).unwrap_or(0.0),
        cap.get(videoio::CAP_PROP_FRAME_HEIGHT).unwrap_or(0.0),
    );
    let backend = cap.get_backend_name().unwrap_or_default();
    let mut frames = 0usize;
    while cap.grab().map_err(|e| video_error(video, e))? {
        frames += 1;
    }
    drop(cap);
    if frames == 0 {
        return Err(video_error(video, "no frame could be read from it"));
    }
    let labels = assign(&rows, csv, video, frames, fps)?;

    let spec = FeatureSpec::default();
    let camera = Camera {
        width: spec.width,
        height: spec.height,
        ..Camera::default()
    };
    let pilot = Pilot::Human {
        device: Some("video".into()),
    };
    let mut meta = SessionMeta::new(Source::Video, camera, pilot);
    meta.vehicle = serde_json::json!({
        "video_file": video.display().to_string(),
        "labels_file": csv.display().to_string(),
        "video_frames": frames,
        "video_fps": fps,
        "video_width": src_w,
        "video_height": src_h,
        "opencv_backend": backend,
        "labelled_frames": labels.len(),
    });
    let mut writer = SessionWriter::create(out, meta, opts.overwrite)?;
    writer.set_row_source(ROW_SOURCE)?;

    // Second pass: decode, convert and write every frame.
    let mut cap = open(video)?;
    let mut mat = Mat::default();
    let mut to_frame = MatToFrame::default();
    for i in 0..frames {
        let got = cap
            .read(&mut mat)
            .map_err(|e| video_error(video, format!("at frame {i}: {e}")))?;
        if !got || mat.empty() {
            return Err(video_error(
                video,
                format!(
                    "it ended at frame {i} on the second pass ({frames} \
                     frames on the first)"
                ),
            ));
        }
        let mut frame = GrayFrame::new(spec.width, spec.height);
        to_frame
            .convert(&mat, &mut frame)
            .map_err(|e| video_error(video, format!("frame {i}: {e}")))?;
        let t_s = match fps {
            Some(fps) => i as f64 / fps,
            None => cap.get(videoio::CAP_PROP_POS_MSEC).unwrap_or(0.0) / 1000.0,
        };
        let obs = Observation {
            index: i,
            t_s,
            frame,
            pose: None,
            heading_rad: None,
        };
        let label = labels.get(&i).map(|&(yaw, _)| yaw);
        // What was flown in the footage is unknown: the label stands for it, 0 without one.
        writer.write_with_label(&obs, label.unwrap_or(0.0), label.map(|y| (y, LABELLER)))?;
        on_event(Event::Frame(i));
    }
    writer.finish(None)?;
    Ok(Report {
        frames,
        labelled: labels.len(),
        fps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn csv(name: &str, text: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("sudav-video-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn csv_forms_and_errors_name_the_line() {
        let p = csv("ok.csv", "# comment\nframe,yaw\n0,0.5\n\n 3 , -1\n");
        let rows = read_labels(&p).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].key, Key::Frame(3));
        assert_eq!((rows[1].line, rows[1].yaw), (5, -1.0));
        let p = csv("t.csv", "t_s,yaw\n0.26,0.1\n");
        let rows = read_labels(&p).unwrap();
        let map = assign(&rows, &p, Path::new("v.avi"), 10, Some(10.0)).unwrap();
        assert_eq!(
            map.keys().copied().collect::<Vec<_>>(),
            vec![3],
            "nearest frame"
        );
        for (text, what) in [
            ("frame,yaw\n1,abc\n", ":2: yaw: cannot parse `abc`"),
            ("frame,yaw\n1,1.5\n", ":2: yaw: 1.5 is outside [-1, 1]"),
            ("frame,yaw\n-1,0.5\n", ":2: frame: cannot parse `-1`"),
            ("frame,yaw\n1,0.5,x\n", ":2: expected 2 fields"),
            ("f,y\n", ":1: the header must be"),
            ("# only\n\nf,y\n", ":3: the header must be"),
            ("", "empty"),
        ] {
            let p = csv("bad.csv", text);
            let e = read_labels(&p).unwrap_err().to_string();
            assert!(e.contains("bad.csv") && e.contains(what), "{e}");
        }
        let p = csv("dup.csv", "frame,yaw\n1,0.5\n2,0\n1,0.1\n");
        let rows = read_labels(&p).unwrap();
        let e = assign(&rows, &p, Path::new("v.avi"), 10, None).unwrap_err();
        assert!(
            e.to_string()
                .contains("dup.csv:4: duplicate label for frame 1 (already labelled on line 2)"),
            "{e}"
        );
        let e = assign(&rows, &p, Path::new("v.avi"), 2, None).unwrap_err();
        assert!(
            e.to_string()
                .contains("dup.csv:3: frame 2 is past the end of the video v.avi (2 frames"),
            "{e}"
        );
    }
}
