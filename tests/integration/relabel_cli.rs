//! `sudav relabel` end to end in a real pseudo-terminal: keys in, screen and labels.csv out;
//! resuming after a kill; and `--expert` labelling without a person.

use crate::common::sim::sim_session_with;
use expectrl::{Eof, Regex};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;
use sudav::features::{extract_paths, FeatureSpec};
use sudav::flight::{Step, Vehicle};
use sudav::model::{FitOptions, KernelRidge};
use sudav::session::{Pilot, Session, SessionWriter};
use sudav::sim::{Forest, OracleExpert, SimSettings, SimVehicle};

/// The binary under test (`SUDAV_BIN` overrides it: see tests/integration/record_cli.rs).
fn bin() -> String {
    std::env::var("SUDAV_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_sudav").to_string())
}

const FRAMES: usize = 8;

/// A "model-flown" simulator session of 8 frames (no labels) and a model fitted on its frames.
fn fixture(root: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let settings = SimSettings::default();
    let forest = Arc::new(Forest::generate(4, &settings).unwrap());
    let mut v = SimVehicle::new(forest, &settings).unwrap();
    let dir = root.join("flight");
    let meta =
        sudav::app::fly_forests::sim_session_meta(&settings, 4, Pilot::Model { path: "m".into() })
            .unwrap();
    let mut w = SessionWriter::create(&dir, meta, false).unwrap();
    for i in 0..FRAMES {
        let obs = v.observe().unwrap();
        let yaw = if i % 2 == 0 { 0.25 } else { -0.25 };
        w.write(&obs, yaw, false).unwrap();
        assert_eq!(v.command(yaw).unwrap(), Step::Continue);
    }
    w.finish(None).unwrap();
    let s = Session::open(&dir).unwrap();
    let spec = FeatureSpec::default();
    let paths: Vec<_> = (0..FRAMES).map(|i| s.frame_path(i)).collect();
    let x = extract_paths(&paths, &spec, &|_| {}).unwrap();
    let y: Vec<f64> = (0..FRAMES).map(|i| (i as f64 / 10.0) - 0.3).collect();
    let opts = FitOptions {
        spec: Some(spec),
        ..FitOptions::default()
    };
    let (model, _) = KernelRidge::fit(&x.data, x.cols, &y, None, &opts).unwrap();
    let mdir = root.join("model");
    model.save(&mdir).unwrap();
    (dir, mdir)
}

/// `sudav relabel DIR --expert` without a terminal, which must succeed.
fn relabel_expert(dir: &Path) -> std::process::Output {
    crate::common::cli::succeeded(
        Command::new(bin())
            .arg("relabel")
            .arg(dir)
            .arg("--expert")
            .stdin(Stdio::null())
            .output()
            .unwrap(),
    )
}

fn spawn(dir: &Path, model: &Path) -> expectrl::session::Session {
    let mut cmd = Command::new(bin());
    cmd.arg("relabel").arg(dir).arg("--model").arg(model);
    let mut p = expectrl::Session::spawn(cmd).unwrap();
    p.get_process_mut().set_window_size(110, 40).unwrap();
    p.set_expect_timeout(Some(Duration::from_secs(30)));
    p
}

#[test]
fn an_expert_relabels_in_a_pty_and_resumes_after_a_kill() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, mdir) = fixture(tmp.path());
    let mut p = spawn(&dir, &mdir);
    p.expect("frame 0/7").unwrap();
    p.expect(Regex("model  [+-][01]\\.[0-9]{2} \\[")).unwrap();
    p.expect("\u{2580}").unwrap();
    p.send("\x1b[C").unwrap(); // right: +0.1
    p.expect("expert +0.10").unwrap();
    p.send("\r").unwrap(); // Enter saves frame 0
    p.expect("frame 1/7").unwrap();
    p.send("a").unwrap(); // accept the model's yaw for frame 1
    p.expect("frame 2/7").unwrap();
    p.send("s").unwrap(); // skip frame 2
    p.expect("frame 3/7").unwrap();
    p.send("\x7f").unwrap(); // Backspace: back to frame 2
    p.expect("frame 2/7").unwrap();
    p.send("-0.5").unwrap();
    p.expect("typing: -0.5_").unwrap();
    p.send("\r").unwrap();
    p.expect("frame 3/7").unwrap();
    p.send("?").unwrap();
    p.expect("accept the model's yaw as the label").unwrap();
    p.send("j6\r").unwrap();
    p.expect("frame 6/7").unwrap();
    p.send("q").unwrap();
    p.expect(Eof).unwrap();

    let s = Session::open(&dir).unwrap();
    let l = s.labels();
    assert_eq!(l.len(), 3, "{l:?}");
    assert_eq!(l[&0].yaw, 0.1);
    assert_eq!(l[&0].labeller, "human");
    assert!(l[&1].yaw.abs() <= 1.0);
    assert_eq!(l[&2].yaw, -0.5);

    // A new relabel resumes at the first unlabelled frame (3); a label saved just before a
    // SIGKILL is on disk.
    let mut p = spawn(&dir, &mdir);
    p.expect("resumed at frame 3").unwrap();
    p.expect("frame 3/7").unwrap();
    p.send("\x1b[D\r").unwrap();
    p.expect("frame 4/7").unwrap();
    let pid = p.get_process().pid().as_raw();
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    std::thread::sleep(Duration::from_millis(200));
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.labels().len(), 4);
    assert!(s.labels()[&3].yaw.is_finite());
    assert_eq!(s.first_unlabelled(), Some(4));
}

#[test]
fn expert_labels_every_frame_without_a_person() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, _) = fixture(tmp.path());
    relabel_expert(&dir);
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.labels().len(), FRAMES);
    let settings = SimSettings::default();
    let mut expert =
        OracleExpert::new(Arc::new(Forest::generate(4, &settings).unwrap()), &settings).unwrap();
    for r in s.flown() {
        let l = &s.labels()[&r.frame];
        assert_eq!(l.labeller, "expert");
        assert_eq!(
            l.yaw,
            expert.command_at(&r.pose.unwrap()),
            "frame {}",
            r.frame
        );
    }
    // Again: nothing to add.
    let out = relabel_expert(&dir);
    assert!(String::from_utf8_lossy(&out.stdout).contains("labelled 0 frames"));
    // Without a terminal the interactive relabel refuses clearly.
    let out = Command::new(bin())
        .arg("relabel")
        .arg(&dir)
        .args(["--model", "nowhere"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs a terminal"));
}

#[test]
fn an_expert_with_side_memory_relabels_every_frame_in_flight_order() {
    // The expert keeps the side it chose, so its label at a frame depends on the frames before:
    // a relabel that resumes after earlier expert labels must still replay them in order.
    let mut settings = SimSettings::default();
    settings.expert.visible.as_mut().unwrap().side_memory = 0.15;
    let forest = Forest::generate(4, &settings).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("flight");
    let mut pilot = OracleExpert::new(Arc::new(forest.clone()), &settings).unwrap();
    sim_session_with(&dir, forest.clone(), &settings, &mut pilot, 400);
    // The truth: one expert through the saved poses in order; and the first frame where the
    // memory changes the label (an expert without it).
    let mut stateless = settings.clone();
    stateless.expert.visible.as_mut().unwrap().side_memory = 0.0;
    let forest = Arc::new(forest);
    let mut in_order = OracleExpert::new(forest.clone(), &settings).unwrap();
    let mut fresh = OracleExpert::new(forest, &stateless).unwrap();
    let s = Session::open(&dir).unwrap();
    let poses: Vec<_> = s.flown().iter().map(|r| r.pose.unwrap()).collect();
    let truth: Vec<f32> = poses.iter().map(|p| in_order.command_at(p)).collect();
    let k = (0..poses.len())
        .find(|&i| truth[i] != fresh.command_at(&poses[i]))
        .expect("the memory changed no label in 400 frames");
    // The frames before it are labelled already (a relabel killed at frame k).
    let mut labels = sudav::session::LabelWriter::open(&dir).unwrap();
    for (frame, &yaw) in truth.iter().enumerate().take(k) {
        labels.append(frame, yaw, "expert").unwrap();
    }
    labels.sync().unwrap();
    relabel_expert(&dir);
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.labels().len(), truth.len());
    for (frame, &yaw) in truth.iter().enumerate() {
        assert_eq!(
            s.labels()[&frame].yaw,
            yaw,
            "frame {frame} (resumed at {k})"
        );
    }
}

#[test]
fn invalid_settings_in_a_session_are_an_error_naming_the_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, _) = fixture(tmp.path());
    let meta = dir.join("session.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
    v["vehicle"]["expert"]["visible"]["side_memory"] = serde_json::json!(-2.0);
    std::fs::write(&meta, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let out = Command::new(bin())
        .arg("relabel")
        .arg(&dir)
        .arg("--expert")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("session.json") && err.contains("expert.visible.side_memory"),
        "{err}"
    );
    assert!(Session::open(&dir).unwrap().labels().is_empty());
}
