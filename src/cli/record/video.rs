//! `sudav record --video FILE --labels CSV -o DIR`: footage recorded elsewhere becomes a session.
//!
//! OpenCV's `VideoCapture` reads the file; each frame becomes a 320 x 240 gray frame the way the
//! drone's video does (8-bit BT.601 luma, then the same area-averaging resize), and the labels
//! come from the CSV (`frame,yaw` or `t_s,yaw`). Everything is checked before the session is
//! created: the CSV (numbers, range, duplicates) and the frame count of the video (one pass of
//! `grab`), so a bad input leaves no half-imported session behind.

use anyhow::{bail, Context};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture};
use std::collections::BTreeMap;
use std::path::Path;
use sudav::features::FeatureSpec;
use sudav::flight::Observation;
use sudav::image::mat::MatToFrame;
use sudav::image::GrayFrame;
use sudav::session::{Camera, Pilot, SessionMeta, SessionWriter, Source};

/// The `source` column of the imported frames' flown.csv rows (nothing was flown by sudav).
const ROW_SOURCE: &str = "video";
/// The labeller of the imported labels.
const LABELLER: &str = "human";

/// How the CSV names a frame.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Key {
    /// A 0-based frame index.
    Frame(usize),
    /// Seconds from the start of the video.
    Time(f64),
}

/// One label row of the CSV.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Row {
    line: usize,
    key: Key,
    yaw: f32,
}

/// Reads the labels CSV: a header `frame,yaw` or `t_s,yaw`, then `KEY,YAW` rows; blank lines
/// and `#` comments skipped. Errors name the file and the line.
fn read_csv(path: &Path) -> anyhow::Result<Vec<Row>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the labels {}", path.display()))?;
    let p = path.display();
    let mut rows = Vec::new();
    let mut by_time = None;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        let Some(time) = by_time else {
            by_time = Some(match fields.as_slice() {
                ["frame", "yaw"] => false,
                ["t_s", "yaw"] => true,
                _ => bail!(
                    "{p}:{line}: the header must be `frame,yaw` (0-based frame index) or \
                     `t_s,yaw` (seconds from the start of the video), not `{l}`"
                ),
            });
            continue;
        };
        let [key, yaw] = fields.as_slice() else {
            bail!(
                "{p}:{line}: expected 2 fields (key,yaw), found {}",
                fields.len()
            );
        };
        let key = if time {
            let t: f64 = key
                .parse()
                .map_err(|_| anyhow::anyhow!("{p}:{line}: t_s: cannot parse `{key}` as seconds"))?;
            if !(t.is_finite() && t >= 0.0) {
                bail!("{p}:{line}: t_s: {t} is not a time >= 0 s");
            }
            Key::Time(t)
        } else {
            Key::Frame(key.parse().map_err(|_| {
                anyhow::anyhow!(
                    "{p}:{line}: frame: cannot parse `{key}` as a frame index (0, 1, ...)"
                )
            })?)
        };
        let yaw: f32 = yaw
            .parse()
            .map_err(|_| anyhow::anyhow!("{p}:{line}: yaw: cannot parse `{yaw}` as a number"))?;
        if !(yaw.is_finite() && (-1.0..=1.0).contains(&yaw)) {
            bail!("{p}:{line}: yaw: {yaw} is outside [-1, 1]");
        }
        rows.push(Row { line, key, yaw });
    }
    if by_time.is_none() {
        bail!("{p}: empty: expected the header `frame,yaw` or `t_s,yaw`");
    }
    Ok(rows)
}

/// Opens the video; an error names the file.
fn open(path: &Path) -> anyhow::Result<VideoCapture> {
    let p = path.display();
    std::fs::metadata(path).with_context(|| format!("cannot read the video {p}"))?;
    let name = path
        .to_str()
        .with_context(|| format!("the video path {p} is not UTF-8 (OpenCV needs UTF-8)"))?;
    let cap = VideoCapture::from_file(name, videoio::CAP_ANY)
        .with_context(|| format!("cannot read the video {p}"))?;
    if !cap.is_opened().unwrap_or(false) {
        bail!("cannot read the video {p}: OpenCV cannot open it (not a video, or no codec for it)");
    }
    Ok(cap)
}

/// The labels by frame index; errors (past the end, duplicates) name the CSV and the line.
fn assign(
    rows: &[Row],
    csv: &Path,
    video: &Path,
    frames: usize,
    fps: Option<f64>,
) -> anyhow::Result<BTreeMap<usize, (f32, usize)>> {
    let p = csv.display();
    let mut labels: BTreeMap<usize, (f32, usize)> = BTreeMap::new();
    for r in rows {
        let frame = match r.key {
            Key::Frame(i) => i,
            Key::Time(t) => {
                let Some(fps) = fps else {
                    bail!(
                        "{p}:{}: t_s needs the video's frame rate, but {} reports none: label by \
                         `frame,yaw` instead",
                        r.line,
                        video.display()
                    );
                };
                // The nearest frame: frame i is shown at i / fps seconds.
                let i = (t * fps).round();
                if i >= frames as f64 {
                    bail!(
                        "{p}:{}: t_s {t} s is past the end of the video {} ({frames} frames, \
                         {:.3} s at {fps} fps)",
                        r.line,
                        video.display(),
                        frames as f64 / fps
                    );
                }
                i as usize
            }
        };
        if frame >= frames {
            bail!(
                "{p}:{}: frame {frame} is past the end of the video {} ({frames} frames: 0 to {})",
                r.line,
                video.display(),
                frames.saturating_sub(1)
            );
        }
        if let Some((_, first)) = labels.insert(frame, (r.yaw, r.line)) {
            bail!(
                "{p}:{}: duplicate label for frame {frame} (already labelled on line {first})",
                r.line
            );
        }
    }
    Ok(labels)
}

/// Imports `video` with the labels of `csv` as the session `out`.
pub fn run(video: &Path, csv: &Path, out: &Path, force: bool) -> anyhow::Result<()> {
    let rows = read_csv(csv)?;
    let v = video.display();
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
    while cap
        .grab()
        .with_context(|| format!("cannot read the video {v}"))?
    {
        frames += 1;
    }
    drop(cap);
    if frames == 0 {
        bail!("cannot read the video {v}: no frame could be read from it");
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
    let mut writer = SessionWriter::create(out, meta, force)
        .with_context(|| format!("cannot create the session {}", out.display()))?;
    writer.set_row_source(ROW_SOURCE)?;

    // Second pass: decode, convert and write every frame.
    let mut cap = open(video)?;
    let mut mat = Mat::default();
    let mut to_frame = MatToFrame::default();
    for i in 0..frames {
        let got = cap
            .read(&mut mat)
            .with_context(|| format!("cannot read the video {v} at frame {i}"))?;
        if !got || mat.empty() {
            bail!("cannot read the video {v}: it ended at frame {i} on the second pass ({frames} frames on the first)");
        }
        let mut frame = GrayFrame::new(spec.width, spec.height);
        to_frame
            .convert(&mat, &mut frame)
            .with_context(|| format!("the video {v}, frame {i}"))?;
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
    }
    writer.finish(None)?;
    println!(
        "imported {frames} frames from {v} to {} ({} labelled, {} unlabelled{})",
        out.display(),
        labels.len(),
        frames - labels.len(),
        fps.map_or(String::new(), |f| format!(", {f} fps"))
    );
    Ok(())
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
        let rows = read_csv(&p).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].key, Key::Frame(3));
        assert_eq!((rows[1].line, rows[1].yaw), (5, -1.0));
        let p = csv("t.csv", "t_s,yaw\n0.26,0.1\n");
        let rows = read_csv(&p).unwrap();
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
            ("", "empty"),
        ] {
            let p = csv("bad.csv", text);
            let e = format!("{:#}", read_csv(&p).unwrap_err());
            assert!(e.contains("bad.csv") && e.contains(what), "{e}");
        }
        let p = csv("dup.csv", "frame,yaw\n1,0.5\n2,0\n1,0.1\n");
        let rows = read_csv(&p).unwrap();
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
