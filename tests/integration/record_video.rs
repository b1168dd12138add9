//! `sudav record --video FILE --labels CSV -o DIR`: a small MJPG video written here with OpenCV's
//! VideoWriter is imported as a session (frame count, content, labels, unlabelled frames), by
//! frame index and by time; and every bad input is a clear error naming the file and line.

use opencv::core::{Mat, Rect, Scalar, Size, CV_8UC3};
use opencv::prelude::*;
use opencv::videoio::VideoWriter;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use sudav::session::{Session, Source};

const W: i32 = 160;
const H: i32 = 120;
const FRAMES: usize = 10;

/// Writes FRAMES frames at 10 fps: even frames bright on the left half, odd ones on the right.
fn write_video(path: &Path) {
    let fourcc = VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
    let mut w =
        VideoWriter::new(path.to_str().unwrap(), fourcc, 10.0, Size::new(W, H), true).unwrap();
    assert!(w.is_opened().unwrap(), "OpenCV can write MJPG .avi");
    for i in 0..FRAMES {
        let mut m = Mat::new_rows_cols_with_default(H, W, CV_8UC3, Scalar::all(10.0)).unwrap();
        let x = if i % 2 == 0 { 0 } else { W / 2 };
        opencv::imgproc::rectangle(
            &mut m,
            Rect::new(x, 0, W / 2, H),
            Scalar::all(240.0),
            -1,
            opencv::imgproc::LINE_8,
            0,
        )
        .unwrap();
        w.write(&m).unwrap();
    }
    w.release().unwrap();
}

fn import(video: &Path, labels: &Path, out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
        .args(["record", "--video"])
        .arg(video)
        .arg("--labels")
        .arg(labels)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn mean(f: &sudav::image::GrayFrame, x0: usize, x1: usize) -> f64 {
    let mut sum = 0u64;
    for y in 0..f.height {
        for x in x0..x1 {
            sum += u64::from(f.get(x, y));
        }
    }
    sum as f64 / ((x1 - x0) * f.height) as f64
}

#[test]
fn a_video_with_labels_becomes_a_session() {
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("flight.avi");
    write_video(&video);
    let labels = write(
        tmp.path(),
        "labels.csv",
        "frame,yaw\n0,0.5\n# a comment\n3,-0.25\n9,1\n",
    );
    let dir = tmp.path().join("s");
    let out = import(&video, &labels, &dir);
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{log}");
    assert!(log.contains("imported 10 frames"), "{log}");
    assert!(log.contains("3 labelled, 7 unlabelled"), "{log}");

    let s = Session::open(&dir).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.meta.source, Source::Video);
    assert_eq!(s.meta.vehicle["video_file"], video.display().to_string());
    assert_eq!(s.meta.vehicle["video_frames"], 10);
    assert_eq!(s.frame_count(), FRAMES);
    for i in 0..FRAMES {
        let f = s.load_frame(i).unwrap();
        assert_eq!((f.width, f.height), (320, 240));
        let (left, right) = (mean(&f, 0, 150), mean(&f, 170, 320));
        if i % 2 == 0 {
            assert!(left > 200.0 && right < 50.0, "frame {i}: {left} {right}");
        } else {
            assert!(right > 200.0 && left < 50.0, "frame {i}: {left} {right}");
        }
    }
    let got: Vec<(usize, f32)> = s.labels().iter().map(|(&i, l)| (i, l.yaw)).collect();
    assert_eq!(got, vec![(0, 0.5), (3, -0.25), (9, 1.0)]);
    assert!(s.labels().values().all(|l| l.labeller == "human"));
    assert_eq!(
        s.first_unlabelled(),
        Some(1),
        "unlabelled frames stay unlabelled"
    );
    assert!(s.flown().iter().all(|r| r.source == "video"));
    assert!((s.flown()[5].t_s - 0.5).abs() < 1e-9, "frame i at i / fps");

    // By time: the nearest frame (10 fps: 0.31 s -> frame 3, 0.86 s -> frame 9).
    let by_time = write(tmp.path(), "t.csv", "t_s,yaw\n0.31,0.2\n0.86,-1\n");
    let dir2 = tmp.path().join("t");
    let out = import(&video, &by_time, &dir2);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = Session::open(&dir2).unwrap();
    let got: Vec<(usize, f32)> = s.labels().iter().map(|(&i, l)| (i, l.yaw)).collect();
    assert_eq!(got, vec![(3, 0.2), (9, -1.0)]);

    // An existing session is not overwritten without --force.
    let again = import(&video, &labels, &dir);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("already holds a session"));
}

#[test]
fn bad_input_is_a_clear_error_naming_the_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let video = tmp.path().join("v.avi");
    write_video(&video);
    let cases = [
        (
            "frame,yaw\n1,0.5\n2,abc\n",
            "bad.csv:3: yaw: cannot parse `abc` as a number",
        ),
        (
            "frame,yaw\n2,1.5\n",
            "bad.csv:2: yaw: 1.5 is outside [-1, 1]",
        ),
        ("frame,yaw\nx,0\n", "bad.csv:2: frame: cannot parse `x`"),
        (
            "frame,yaw\n10,0\n",
            "bad.csv:2: frame 10 is past the end of the video",
        ),
        (
            "frame,yaw\n4,0\n5,0\n4,0.1\n",
            "bad.csv:4: duplicate label for frame 4 (already labelled on line 2)",
        ),
        (
            "t_s,yaw\n0.2,0\n0.21,0\n",
            "bad.csv:3: duplicate label for frame 2",
        ),
        (
            "t_s,yaw\n2.5,0\n",
            "bad.csv:2: t_s 2.5 s is past the end of the video",
        ),
        ("yaw\n", "bad.csv:1: the header must be `frame,yaw`"),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let csv = write(tmp.path(), "bad.csv", text);
        let dir = tmp.path().join(format!("bad{i}"));
        let out = import(&video, &csv, &dir);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "case {i}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(want),
            "case {i}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(
            !dir.join("session.json").exists(),
            "case {i}: nothing imported"
        );
    }
    // Unreadable videos name the file.
    let ok = write(tmp.path(), "ok.csv", "frame,yaw\n0,0\n");
    let junk = write(tmp.path(), "junk.avi", "this is not a video\n");
    for v in [junk, tmp.path().join("missing.avi")] {
        let out = import(&v, &ok, &tmp.path().join("j"));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(
            err.contains(&format!("cannot read the video {}", v.display())),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    // A missing labels file names it.
    let out = import(
        &video,
        &tmp.path().join("nolabels.csv"),
        &tmp.path().join("n"),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nolabels.csv"), "{err}");
}
