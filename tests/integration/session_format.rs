//! Sessions on disk: round trip through the writer and reader, and every malformed case.

use std::fs;
use std::io::Write;
use std::path::Path;
use sudav::flight::{Ending, Observation, Recorder, SimPose};
use sudav::image::GrayFrame;
use sudav::session::{
    Camera, LabelWriter, Pilot, Session, SessionMeta, SessionWriter, Source, FORMAT,
};
use sudav::Error;

const W: usize = 32;
const H: usize = 24;

fn frame(i: usize) -> GrayFrame {
    let mut f = GrayFrame::new(W, H);
    for y in 0..H {
        for x in 0..W {
            f.data[y * W + x] = ((i * 7 + x * 3 + y * 5) % 256) as u8;
        }
    }
    f
}

fn obs(i: usize) -> Observation {
    Observation {
        index: i,
        t_s: i as f64 / 15.0,
        frame: frame(i),
        pose: Some(SimPose {
            x_m: 2.0 + 0.1 * i as f64,
            y_m: 50.0 - 0.01 * i as f64,
            heading_rad: 0.003 * i as f64,
        }),
        heading_rad: None,
    }
}

fn meta(source: Source, pilot: Pilot) -> SessionMeta {
    let mut m = SessionMeta::new(
        source,
        Camera {
            width: W,
            height: H,
            hfov_deg: 92.0,
        },
        pilot,
    );
    m.seed = Some(7);
    m.vehicle = serde_json::json!({"speed_mps": 1.5});
    m
}

fn yaw(i: usize) -> f32 {
    ((i as f32) * 0.37).sin()
}

/// Writes a simulator session of `n` frames flown by the expert (so every frame is labelled).
fn write_session(dir: &Path, n: usize) {
    let mut w = SessionWriter::create(dir, meta(Source::Sim, Pilot::Expert), false).unwrap();
    for i in 0..n {
        w.write(&obs(i), yaw(i), i == n - 1).unwrap();
    }
    w.finish(Some(Ending::Collision)).unwrap();
}

fn open_err(dir: &Path) -> (std::path::PathBuf, usize, String) {
    match Session::open(dir) {
        Err(Error::Parse { path, line, reason }) => (path, line, reason),
        Err(e) => panic!("expected a parse error, got {e}"),
        Ok(_) => panic!("expected a parse error, the session opened"),
    }
}

fn append(path: &Path, text: &str) {
    let mut f = fs::OpenOptions::new().append(true).open(path).unwrap();
    f.write_all(text.as_bytes()).unwrap();
}

fn replace_line(path: &Path, line: usize, with: &str) {
    let text = fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[line - 1] = with.to_string();
    fs::write(path, lines.join("\n") + "\n").unwrap();
}

#[test]
fn round_trip_sim_session() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 12);
    let s = Session::open(&dir).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.frame_count(), 12);
    assert_eq!(s.meta.format, FORMAT);
    assert_eq!(s.meta.source, Source::Sim);
    assert_eq!(s.meta.seed, Some(7));
    assert_eq!(s.meta.pilot, Pilot::Expert);
    assert_eq!(s.meta.ending, Some(Ending::Collision));
    assert_eq!(s.meta.vehicle["speed_mps"], 1.5);
    assert_eq!(s.meta.created.len(), "2026-12-13T05:00:00Z".len());
    for i in 0..12 {
        assert_eq!(s.load_frame(i).unwrap(), frame(i), "frame {i}");
        let r = &s.flown()[i];
        let o = obs(i);
        assert_eq!(r.frame, i);
        assert_eq!(r.t_s, o.t_s, "t_s round-trips exactly");
        assert_eq!(r.yaw_flown, yaw(i), "yaw round-trips exactly");
        assert_eq!(r.pose, o.pose, "pose round-trips exactly");
        assert_eq!(r.collided, i == 11);
        assert_eq!(r.source, "expert");
        let l = &s.labels()[&i];
        assert_eq!(l.yaw, yaw(i));
        assert_eq!(l.labeller, "expert");
    }
    assert_eq!(s.first_unlabelled(), None);
    assert!(s.frame_path(3).ends_with("frames/000003.png"));
}

#[test]
fn drone_session_without_pose_and_model_pilot_has_no_labels() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    let mut w = SessionWriter::create(
        &dir,
        meta(Source::Drone, Pilot::Model { path: "m".into() }),
        false,
    )
    .unwrap();
    let mut o = obs(0);
    o.pose = None;
    Recorder::record(&mut w, &o, 0.5).unwrap();
    w.finish(None).unwrap();
    let text = fs::read_to_string(dir.join("flown.csv")).unwrap();
    assert_eq!(text, "frame,t_s,yaw_flown,source\n0,0,0.5,model\n");
    let mut s = Session::open(&dir).unwrap();
    assert_eq!(s.frame_count(), 1);
    assert!(s.labels().is_empty());
    assert_eq!(s.first_unlabelled(), Some(0));
    let mut lw = LabelWriter::open(&dir).unwrap();
    lw.append(0, -0.25, "human").unwrap();
    lw.append(0, 0.75, "human").unwrap();
    s.reload_labels().unwrap();
    assert_eq!(s.labels()[&0].yaw, 0.75, "the later label wins");
    assert_eq!(s.labels()[&0].line, 3);
}

#[test]
fn refuses_to_overwrite_unless_asked() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 3);
    fs::write(dir.join("notes.txt"), "keep me").unwrap();
    let err = SessionWriter::create(&dir, meta(Source::Sim, Pilot::Expert), false)
        .err()
        .unwrap();
    assert!(err.to_string().contains("already holds a session"), "{err}");
    assert_eq!(Session::open(&dir).unwrap().frame_count(), 3, "untouched");
    let w = SessionWriter::create(&dir, meta(Source::Sim, Pilot::Expert), true).unwrap();
    drop(w);
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.frame_count(), 0);
    assert!(!dir.join("frames/000000.png").exists());
    assert_eq!(
        fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "keep me",
        "other files stay"
    );
    // An existing empty directory is fine.
    let empty = tmp.path().join("empty");
    fs::create_dir(&empty).unwrap();
    SessionWriter::create(&empty, meta(Source::Sim, Pilot::Expert), false).unwrap();
}

#[test]
fn writer_rejects_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let mut w = SessionWriter::create(
        tmp.path().join("s"),
        meta(Source::Sim, Pilot::Expert),
        false,
    )
    .unwrap();
    assert!(w.write(&obs(0), f32::NAN, false).is_err());
    assert!(w.write(&obs(0), 1.5, false).is_err());
    let mut o = obs(0);
    o.frame = GrayFrame::new(W + 1, H);
    assert!(w.write(&o, 0.0, false).is_err());
    let mut o = obs(0);
    o.pose = None;
    assert!(
        w.write(&o, 0.0, false).is_err(),
        "sim sessions need the pose"
    );
    assert_eq!(w.frames_written(), 0);
    assert!(w.set_row_source("a,b").is_err());
    let mut lw = LabelWriter::open(tmp.path().join("s")).unwrap();
    assert!(lw.append(0, 1.01, "human").is_err());
    assert!(lw.append(0, 0.0, "").is_err());
}

#[test]
fn unknown_format_version_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 2);
    let p = dir.join("session.json");
    let text = fs::read_to_string(&p)
        .unwrap()
        .replace(FORMAT, "sudav-session/2");
    fs::write(&p, text).unwrap();
    let (path, _, reason) = open_err(&dir);
    assert!(path.ends_with("session.json"));
    assert!(
        reason.contains("unknown format version `sudav-session/2`"),
        "{reason}"
    );
    fs::write(&p, "{\n  \"source\": \n").unwrap();
    let (_, line, reason) = open_err(&dir);
    assert!(reason.contains("not valid JSON"), "{reason}");
    assert!(line >= 2);
    fs::write(&p, "{\"source\": \"sim\"}").unwrap();
    let (_, _, reason) = open_err(&dir);
    assert!(reason.contains("no \"format\""), "{reason}");
}

#[test]
fn missing_session_json_is_an_io_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let err = Session::open(tmp.path()).err().unwrap();
    assert!(err.to_string().contains("session.json"), "{err}");
}

#[test]
fn row_whose_frame_png_is_missing_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 5);
    fs::remove_file(dir.join("frames/000003.png")).unwrap();
    let (path, line, reason) = open_err(&dir);
    assert!(path.ends_with("flown.csv"));
    assert_eq!(line, 5, "frame 3 is on line 5");
    assert!(reason.contains("000003.png does not exist"), "{reason}");
}

#[test]
fn gap_in_frame_numbers_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 5);
    let p = dir.join("flown.csv");
    let text = fs::read_to_string(&p).unwrap();
    let kept: Vec<&str> = text
        .lines()
        .enumerate()
        .filter(|(i, _)| *i != 3)
        .map(|(_, l)| l)
        .collect();
    fs::write(&p, kept.join("\n") + "\n").unwrap();
    let (_, line, reason) = open_err(&dir);
    assert_eq!(line, 4);
    assert!(reason.contains("frame 2 is missing"), "{reason}");
}

#[test]
fn duplicate_frame_number_is_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 4);
    let p = dir.join("flown.csv");
    replace_line(&p, 4, "1,0.2,0.1,expert,1,2,3,0");
    let (_, line, reason) = open_err(&dir);
    assert_eq!(line, 4);
    assert!(
        reason.contains("duplicate frame 1 (first at line 3)"),
        "{reason}"
    );
}

#[test]
fn unparsable_numbers_are_errors_naming_file_line_and_value() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 4);
    let p = dir.join("flown.csv");
    let good = fs::read_to_string(&p).unwrap();
    for (bad, needle) in [
        ("1,0.07,abc,expert,1,2,3,0", "yaw_flown: cannot parse `abc`"),
        (
            "1,NaN,0.1,expert,1,2,3,0",
            "t_s: `NaN` is not a finite number",
        ),
        ("x1,0.07,0.1,expert,1,2,3,0", "frame: cannot parse `x1`"),
        (
            "1,0.07,0.1,expert,1,2,zz,0",
            "heading_rad: cannot parse `zz`",
        ),
        ("1,0.07,0.1,expert,1,2,3,maybe", "collided: `maybe`"),
        ("1,0.07,0.1,expert,1,2,3", "expected 8 fields, found 7"),
        (
            "1,0.07,1.2,expert,1,2,3,0",
            "yaw_flown: 1.2 is outside [-1, 1]",
        ),
    ] {
        fs::write(&p, &good).unwrap();
        replace_line(&p, 3, bad);
        let err = Session::open(&dir).err().unwrap().to_string();
        assert!(err.contains("flown.csv:3: "), "{err}");
        assert!(err.contains(needle), "{bad}: {err}");
    }
    fs::write(&p, good.replacen("frame,t_s", "frame,time", 1)).unwrap();
    let (_, line, reason) = open_err(&dir);
    assert_eq!(line, 1);
    assert!(reason.contains("header is `frame,time"), "{reason}");
}

#[test]
fn labels_outside_range_or_for_missing_frames_are_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 4);
    let p = dir.join("labels.csv");
    let good = fs::read_to_string(&p).unwrap();
    for (bad, needle) in [
        ("2,-1.5,human\n", "yaw: -1.5 is outside [-1, 1]"),
        ("2,inf,human\n", "yaw: `inf` is not a finite number"),
        ("2,x,human\n", "yaw: cannot parse `x`"),
        (
            "9,0.5,human\n",
            "label for frame 9, but the session has 4 frames",
        ),
        ("2,0.5\n", "expected 3 fields"),
    ] {
        fs::write(&p, &good).unwrap();
        append(&p, bad);
        append(&p, "1,0.5,human\n");
        let (path, line, reason) = open_err(&dir);
        assert!(path.ends_with("labels.csv"));
        assert_eq!(line, 6, "{bad}");
        assert!(reason.contains(needle), "{bad}: {reason}");
    }
}

#[test]
fn a_killed_writers_temporary_frame_is_a_leftover_warning() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 2);
    // The name the one atomic writer gives frame 2 while it is being written.
    let t = sudav::atomic::temporary_path(&dir.join("frames/000002.png"));
    fs::write(&t, b"half").unwrap();
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.frame_count(), 2);
    let w: Vec<String> = s.warnings.iter().map(|w| w.to_string()).collect();
    let name = t.file_name().unwrap().to_string_lossy().into_owned();
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains(&format!("1 leftover temporary file(s) ignored ({name})")),
        "{w:?}"
    );
    assert!(name.starts_with(".000002.png.tmp-"), "{name}");
}

#[test]
fn torn_last_lines_are_warnings_and_the_rows_skipped() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 4);
    append(&dir.join("flown.csv"), "4,0.26,0.3,exp");
    append(&dir.join("labels.csv"), "3,0.");
    // The writer had renamed frame 4 but was killed while appending its row.
    fs::copy(dir.join("frames/000000.png"), dir.join("frames/000004.png")).unwrap();
    fs::write(dir.join("frames/000005.png.tmp"), b"half").unwrap();
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.frame_count(), 4);
    assert_eq!(s.labels().len(), 4);
    let w: Vec<String> = s.warnings.iter().map(|w| w.to_string()).collect();
    assert_eq!(w.len(), 4, "{w:?}");
    assert!(
        w[0].contains("flown.csv:6: torn last line skipped"),
        "{w:?}"
    );
    assert!(
        w[1].contains("1 frame file(s) without a row in flown.csv ignored (000004.png)"),
        "{w:?}"
    );
    assert!(
        w[2].contains("leftover temporary file(s) ignored (000005.png.tmp)"),
        "{w:?}"
    );
    assert!(
        w[3].contains("labels.csv:6: torn last line skipped"),
        "{w:?}"
    );

    // A new label writer cuts the torn label off, so the file stays valid after appending.
    let mut lw = LabelWriter::open(&dir).unwrap();
    lw.append(2, -0.5, "human").unwrap();
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.labels()[&2].yaw, -0.5);
    assert_eq!(s.warnings.len(), 3, "no torn label any more");
    assert!(fs::read_to_string(dir.join("labels.csv"))
        .unwrap()
        .ends_with("\n2,-0.5,human\n"));
}

#[test]
fn complete_last_line_without_newline_is_kept() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 4);
    append(&dir.join("labels.csv"), "3,0.25,human");
    let s = Session::open(&dir).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.labels()[&3].yaw, 0.25);
    let mut lw = LabelWriter::open(&dir).unwrap();
    lw.append(1, 0.125, "human").unwrap();
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.labels()[&3].yaw, 0.25);
    assert_eq!(s.labels()[&1].yaw, 0.125);
}

#[test]
fn frame_with_wrong_size_fails_to_load_with_its_path() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 2);
    image::GrayImage::new(10, 10)
        .save(dir.join("frames/000001.png"))
        .unwrap();
    let s = Session::open(&dir).unwrap();
    let err = s.load_frame(1).err().unwrap().to_string();
    assert!(err.contains("000001.png") && err.contains("10x10"), "{err}");
    fs::write(dir.join("frames/000000.png"), b"not a png").unwrap();
    let err = s.load_frame(0).err().unwrap().to_string();
    assert!(err.contains("000000.png"), "{err}");
    assert!(s.load_frame(2).is_err());
}

#[test]
fn a_session_without_frames_keeps_its_rows_labels_and_stored_features() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    let mut m = meta(Source::Sim, Pilot::Expert);
    m.frames = false;
    let mut w = SessionWriter::create(&dir, m, false).unwrap();
    for i in 0..7 {
        w.write(&obs(i), yaw(i), false).unwrap();
    }
    let spec = sudav::features::FeatureSpec::default();
    let d = spec.len();
    let x: Vec<f32> = (0..3 * d).map(|v| v as f32 * 0.5).collect();
    // A frame not yet written cannot be stored.
    assert!(w
        .store_features(&spec, &[0, 3, 7], &vec![0.0; 3 * d])
        .is_err());
    w.store_features(&spec, &[0, 3, 6], &x).unwrap();
    w.finish(Some(Ending::ReachedEnd)).unwrap();
    assert!(!dir.join("frames").exists());
    let text = fs::read_to_string(dir.join("session.json")).unwrap();
    assert!(text.contains("\"frames\": false"), "{text}");

    let s = Session::open(&dir).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert!(!s.has_frames());
    assert_eq!((s.frame_count(), s.labels().len()), (7, 7));
    assert_eq!(s.flown()[6].pose, obs(6).pose);
    let stored = s.stored_features().unwrap().unwrap();
    assert_eq!(stored.frames, vec![0, 3, 6]);
    assert_eq!(stored.row(3).unwrap(), &x[d..2 * d]);
    assert_eq!(stored.spec, spec);
    // What needs the pixels says the session has none, naming it.
    let e = s.load_frame(2).unwrap_err().to_string();
    assert!(
        e.contains(&dir.display().to_string()) && e.contains("without its frames"),
        "{e}"
    );

    // A session written with frames (no "frames" key) reads as before, and overwriting a
    // frameless one removes its stored features.
    let mut w = SessionWriter::create(&dir, meta(Source::Sim, Pilot::Expert), true).unwrap();
    w.write(&obs(0), yaw(0), false).unwrap();
    w.finish(None).unwrap();
    assert!(
        !dir.join("stored-features.npy").exists() && !dir.join("stored-features.json").exists()
    );
    let s = Session::open(&dir).unwrap();
    assert!(s.has_frames() && s.stored_features().unwrap().is_none());
    assert!(!fs::read_to_string(dir.join("session.json"))
        .unwrap()
        .contains("\"frames\""));
}
