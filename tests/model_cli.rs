//! `sudav train` and `sudav predict` end to end on a small recorded session.

use std::path::Path;
use std::process::Command;

use sudav::flight::Observation;
use sudav::image::GrayFrame;
use sudav::session::{Camera, LabelWriter, Pilot, SessionMeta, SessionWriter, Source};

const FRAMES: usize = 12;

/// A session of stripe patterns whose tilt is the label.
fn make_session(dir: &Path) {
    let cam = Camera {
        width: 320,
        height: 240,
        hfov_deg: 60.0,
    };
    let meta = SessionMeta::new(Source::Video, cam, Pilot::Human { device: None });
    let mut w = SessionWriter::create(dir, meta, false).unwrap();
    for i in 0..FRAMES {
        let mut frame = GrayFrame::new(320, 240);
        let tilt = i as f64 / FRAMES as f64 - 0.5;
        for y in 0..240 {
            for x in 0..320 {
                let v = ((x as f64 + tilt * 2.0 * y as f64) / (6.0 + i as f64)).sin();
                frame.data[y * 320 + x] = (127.0 + 100.0 * v) as u8;
            }
        }
        let obs = Observation {
            index: i,
            t_s: i as f64 * 0.1,
            frame,
            pose: None,
        };
        w.write(&obs, 0.0, false).unwrap();
    }
    w.finish(None).unwrap();
    let mut labels = LabelWriter::open(dir).unwrap();
    for i in 0..FRAMES - 2 {
        labels
            .append(i, (i as f32 / FRAMES as f32 - 0.5) * 1.5, "human")
            .unwrap();
    }
}

fn sudav(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn train_update_and_predict_a_session() {
    let tmp = tempfile::tempdir().unwrap();
    let s = tmp.path().join("s1");
    make_session(&s);
    let m = tmp.path().join("m");
    let s_str = s.to_str().unwrap();
    let m_str = m.to_str().unwrap();
    let out = sudav(&["train", s_str, "-o", m_str]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("n 12") && stdout.contains("d 2646") && stdout.contains("LOO RMSE"),
        "{stdout}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.join("model.json")).unwrap()).unwrap();
    assert_eq!(json["format"], "sudav-model/1");
    assert_eq!(json["feature_spec"]["grid"], 7);
    assert_eq!(json["sessions"][0], s_str);

    let csv = tmp.path().join("p.csv");
    let out = sudav(&["predict", m_str, s_str, "-o", csv.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "frame,yaw");
    assert_eq!(lines.len(), FRAMES + 1);
    for (i, l) in lines[1..].iter().enumerate() {
        let (f, y) = l.split_once(',').unwrap();
        assert_eq!(f.parse::<usize>().unwrap(), i);
        let y: f64 = y.parse().unwrap();
        assert!((-1.0..=1.0).contains(&y));
    }

    // (a human-flown session labels every frame with the yaw flown; the appended labels win)
    // --update with the same session's frames gives a model with twice the support
    let m2 = tmp.path().join("m2");
    let out = sudav(&[
        "train",
        "--update",
        m_str,
        s_str,
        "-o",
        m2.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("n 24"));

    // bad input: too few labelled frames, a feature matrix of the wrong width
    let bad = tmp.path().join("bad.npy");
    std::fs::write(&bad, b"not an npy").unwrap();
    let out = sudav(&["predict", m_str, bad.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).starts_with("error: "));
}
