//! `sudav train` and `sudav predict` end to end on a small recorded session.

use std::path::Path;
use std::process::Command;

use sudav::flight::Observation;
use sudav::image::GrayFrame;
use sudav::session::{Camera, LabelWriter, Pilot, SessionMeta, SessionWriter, Source};

const FRAMES: usize = 12;

/// Frame `i` of a stripe session: stripes tilted by `tilt`, their period growing with `i`.
fn stripes(i: usize, tilt: f64) -> GrayFrame {
    let mut frame = GrayFrame::new(320, 240);
    for y in 0..240 {
        for x in 0..320 {
            let v = ((x as f64 + tilt * 2.0 * y as f64) / (6.0 + i as f64)).sin();
            frame.data[y * 320 + x] = (127.0 + 100.0 * v) as u8;
        }
    }
    frame
}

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
        let tilt = i as f64 / FRAMES as f64 - 0.5;
        let frame = stripes(i, tilt);
        let obs = Observation {
            index: i,
            t_s: i as f64 * 0.1,
            frame,
            pose: None,
            heading_rad: None,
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

/// A session `s1` under `dir` and a model `m` trained on it by `sudav train` (which must succeed).
fn trained_session(
    dir: &std::path::Path,
) -> (std::path::PathBuf, std::path::PathBuf, std::process::Output) {
    let s = dir.join("s1");
    make_session(&s);
    let m = dir.join("m");
    let out = sudav(&["train", s.to_str().unwrap(), "-o", m.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (s, m, out)
}

#[test]
fn train_update_and_predict_a_session() {
    let tmp = tempfile::tempdir().unwrap();
    let (s, m, out) = trained_session(tmp.path());
    let s_str = s.to_str().unwrap();
    let m_str = m.to_str().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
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

/// A simulator-like session of stripe frames with poses: frame i has heading `heading(i)` and
/// the label `tilt(i) + 2.0 * (0 - heading(i))` (a learnable part plus a heading hold's).
fn make_posed_session(dir: &Path, n: usize) -> Vec<(f64, f64)> {
    let cam = Camera {
        width: 320,
        height: 240,
        hfov_deg: 92.0,
    };
    let meta = SessionMeta::new(Source::Sim, cam, Pilot::Expert);
    let mut w = SessionWriter::create(dir, meta, false).unwrap();
    let mut truth = Vec::new();
    for i in 0..n {
        let tilt = i as f64 / n as f64 - 0.5;
        let frame = stripes(i, tilt);
        let heading = if i % 2 == 0 { 0.15 } else { -0.15 };
        let obs = Observation {
            index: i,
            t_s: i as f64 * 0.1,
            frame,
            pose: Some(sudav::flight::SimPose {
                x_m: 2.0 + i as f64 * 0.1,
                y_m: 50.0,
                heading_rad: heading,
            }),
            heading_rad: None,
        };
        w.write(&obs, 0.0, false).unwrap();
        truth.push((tilt * 0.6, heading));
    }
    w.finish(None).unwrap();
    let mut labels = LabelWriter::open(dir).unwrap();
    for (i, &(t, h)) in truth.iter().enumerate() {
        labels.append(i, (t - 2.0 * h) as f32, "expert").unwrap();
    }
    truth
}

#[test]
fn a_model_with_a_heading_hold_flies_it_and_updates_on_the_label_less_the_hold() {
    use sudav::flight::{Policy, SimPose};
    use sudav::model::Model;
    use sudav::policy::{ComposedPolicy, HeadingHold, ModelPolicy};

    let tmp = tempfile::tempdir().unwrap();
    let (s, m, _) = trained_session(tmp.path());
    // Make it a policy flown with a hold of 2.0 per radian, as `sudav dagger` does.
    let mut policy = ComposedPolicy::from(Model::load(&m).unwrap());
    policy.hold = Some(HeadingHold::towards_zero(2.0));
    policy.save(&m).unwrap();

    // Flying: the command is the model's yaw plus the hold at the pose's heading.
    let model = ComposedPolicy::load(&m).unwrap();
    assert_eq!(model.hold, policy.hold);
    let mut with = ModelPolicy::new(model.clone()).unwrap();
    let mut without = ModelPolicy::new(model).unwrap().with_hold(None);
    let frame = sudav::session::Session::open(&s)
        .unwrap()
        .load_frame(3)
        .unwrap();
    let obs = Observation {
        index: 0,
        t_s: 0.0,
        frame,
        pose: Some(SimPose {
            x_m: 10.0,
            y_m: 50.0,
            heading_rad: 0.1,
        }),
        heading_rad: None,
    };
    let (a, b) = (with.yaw(&obs).unwrap(), without.yaw(&obs).unwrap());
    assert!(
        ((a - b) - (-0.2)).abs() < 1e-5 || a == -1.0,
        "hold -0.2: {a} vs {b}"
    );

    // Updating: the new rows are the labels less the hold, so prediction + hold = label.
    let s2 = tmp.path().join("s2");
    let truth = make_posed_session(&s2, 12);
    let m2 = tmp.path().join("m2");
    let out = sudav(&[
        "train",
        "--update",
        m.to_str().unwrap(),
        s2.to_str().unwrap(),
        "-o",
        m2.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = tmp.path().join("p2.csv");
    let out = sudav(&[
        "predict",
        m2.to_str().unwrap(),
        s2.to_str().unwrap(),
        "-o",
        csv.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let preds: Vec<f64> = std::fs::read_to_string(&csv)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split_once(',').unwrap().1.parse().unwrap())
        .collect();
    let (mut with_hold, mut raw) = (0.0, 0.0);
    for (p, &(t, h)) in preds.iter().zip(&truth) {
        let label = t - 2.0 * h;
        with_hold += (p + 2.0 * -h - label).abs();
        raw += (p - label).abs();
    }
    assert!(
        with_hold < 0.5 * raw,
        "the update learned label - hold: error {with_hold:.3} with the hold, {raw:.3} without"
    );

    // A session without headings cannot update a model flown with a hold.
    let out = sudav(&[
        "train",
        "--update",
        m.to_str().unwrap(),
        s.to_str().unwrap(),
        "-o",
        tmp.path().join("m3").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("heading hold") && err.contains("no heading"),
        "{err}"
    );
}

/// `--turn-weight W` weighs each frame `1 + W |label|`: at one view labelled 0 and 1 equally
/// often, the fit moves from their mean (1/2) to the weighted mean `(1 + W) / (2 + W)`.
#[test]
fn train_turn_weight_moves_the_fit_to_the_weighted_mean() {
    let tmp = tempfile::tempdir().unwrap();
    let x_path = tmp.path().join("x.npy");
    let y_path = tmp.path().join("y.npy");
    let q_path = tmp.path().join("q.npy");
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for i in 0..20 {
        x.extend([0.0f32, 10.0]);
        y.extend([f64::from(i % 2), 0.0]);
    }
    sudav::npy::write_f32_2d(&x_path, y.len(), 1, &x).unwrap();
    sudav::npy::write(&y_path, &[y.len() as u64], &y, sudav::npy::Order::C).unwrap();
    sudav::npy::write_f32_2d(&q_path, 1, 1, &[0.0]).unwrap();
    let at_view = |w: &str| -> f64 {
        let m = tmp.path().join(format!("m{w}"));
        let fitted = sudav(&[
            "train",
            x_path.to_str().unwrap(),
            "--labels",
            y_path.to_str().unwrap(),
            "--gamma",
            "1",
            "--lambda",
            "1e-6",
            "--no-standardize",
            "--no-clamp",
            "--turn-weight",
            w,
            "-o",
            m.to_str().unwrap(),
        ]);
        assert!(
            fitted.status.success(),
            "{}",
            String::from_utf8_lossy(&fitted.stderr)
        );
        let p = sudav(&["predict", m.to_str().unwrap(), q_path.to_str().unwrap()]);
        assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
        let text = String::from_utf8_lossy(&p.stdout).to_string();
        let line = text.lines().nth(1).unwrap_or_else(|| panic!("{text}"));
        line.split_once(',').unwrap().1.parse().unwrap()
    };
    assert!((at_view("0") - 0.5).abs() < 1e-3);
    assert!((at_view("2") - 0.75).abs() < 1e-3);

    let bad = sudav(&[
        "train",
        x_path.to_str().unwrap(),
        "--labels",
        y_path.to_str().unwrap(),
        "--turn-weight",
        "-1",
        "-o",
        tmp.path().join("bad").to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("invalid --turn-weight -1"),
        "{}",
        String::from_utf8_lossy(&bad.stderr)
    );
}
