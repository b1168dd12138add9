//! Relabelling fast: slowed playback and a range accept in a real pseudo-terminal, the crash
//! frame marked by the session writer and jumped to, and the model's yaw as flown (with its
//! heading hold) in `relabel` and `predict --as-flown`, on simulator and drone sessions.

use crate::common::sim::{crash_forest, hold_policy, open_forest, sim_session, TempDir};
use expectrl::Eof;
use std::path::Path;
use std::process::Command;
use std::time::Duration;
use sudav::app::headings::{session_headings, AsFlown};
use sudav::flight::{Ending, Observation, Policy};
use sudav::policy::ModelPolicy;
use sudav::session::Session;
use sudav::sim::SimSettings;

fn bin() -> String {
    std::env::var("SUDAV_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_sudav").to_string())
}

/// A session of `frames` frames flown by the heading-hold policy in the open forest, and the
/// policy's directory.
fn hold_fixture(root: &Path, frames: usize) -> (std::path::PathBuf, std::path::PathBuf) {
    let policy = hold_policy();
    let pdir = root.join("policy");
    policy.save(&pdir).unwrap();
    let dir = root.join("flight");
    let mut pilot = ModelPolicy::new(policy).unwrap();
    let ending = sim_session(
        &dir,
        open_forest(&SimSettings::default()),
        &mut pilot,
        frames,
    );
    assert_eq!(ending, None, "nothing to hit in the open forest");
    (dir, pdir)
}

fn spawn(dir: &Path, model: &Path, extra: &[&str]) -> expectrl::session::Session {
    let mut cmd = Command::new(bin());
    cmd.arg("relabel")
        .arg(dir)
        .arg("--model")
        .arg(model)
        .args(extra);
    let mut p = expectrl::Session::spawn(cmd).unwrap();
    p.get_process_mut().set_window_size(120, 50).unwrap();
    p.set_expect_timeout(Some(Duration::from_secs(60)));
    p
}

#[test]
fn playback_in_a_pty_labels_every_frame_it_plays_with_the_held_arrow() {
    let tmp = TempDir::new("relabel-play");
    let (dir, pdir) = hold_fixture(&tmp.0, 16);
    let mut p = spawn(&dir, &pdir, &["--fps", "8"]);
    p.expect("frame 0/15").unwrap();
    p.expect("paused (space plays at 8 fps)").unwrap();
    p.send("]").unwrap();
    p.expect("paused (space plays at 10 fps)").unwrap();
    p.send(" ").unwrap();
    p.expect("playing 10 fps").unwrap();
    // A held right arrow: a stream of presses 40 ms apart for 0.4 s.
    for _ in 0..10 {
        p.send("\x1b[C").unwrap();
        std::thread::sleep(Duration::from_millis(40));
    }
    p.expect("playback reached the last frame").unwrap();
    p.expect("labelled 16/16").unwrap();
    p.send("q").unwrap();
    p.expect(Eof).unwrap();

    let s = Session::open(&dir).unwrap();
    let l = s.labels();
    assert_eq!(l.len(), 16, "every frame played is labelled: {l:?}");
    assert!(l.values().all(|x| x.labeller == "human"));
    assert!(
        l.values().all(|x| x.yaw == 0.0 || x.yaw == 0.5),
        "a held arrow plays +turn (0.5), nothing held 0: {l:?}"
    );
    assert!(l.values().any(|x| x.yaw == 0.5), "{l:?}");
    // The last frame is left 1.6 s after play, over a second after the last press.
    assert_eq!(l[&15].yaw, 0.0);
}

#[test]
fn range_accept_in_a_pty_takes_the_commands_flown_and_predict_says_what_it_prints() {
    let tmp = TempDir::new("relabel-range");
    let (dir, pdir) = hold_fixture(&tmp.0, 8);
    let s = Session::open(&dir).unwrap();
    let flown: Vec<f32> = s.flown().iter().map(|r| r.yaw_flown).collect();
    let mut p = spawn(&dir, &pdir, &[]);
    p.expect("frame 0/7").unwrap();
    // The model's bar shows the command flown (with the hold at the pose's heading).
    p.expect(format!("model  {:+.2} [L", flown[0]).as_str())
        .unwrap();
    p.send("m").unwrap();
    p.expect("marked frame 0").unwrap();
    p.send("j5\r").unwrap();
    p.expect("frame 5/7").unwrap();
    p.expect("mark 0").unwrap();
    p.send("A").unwrap();
    p.expect("frames 0..5: 6 labels saved").unwrap();
    p.expect("frame 6/7").unwrap();
    p.expect("labels [######|.]").unwrap();
    p.send("c").unwrap();
    p.expect("no crash in this flight").unwrap();
    p.send("q").unwrap();
    p.expect(Eof).unwrap();

    let s = Session::open(&dir).unwrap();
    assert_eq!(s.labels().len(), 6);
    for (i, f) in flown.iter().enumerate().take(6) {
        let l = &s.labels()[&i];
        assert!(
            (l.yaw - f).abs() < 1e-6,
            "frame {i}: accepted {} flown {f}",
            l.yaw
        );
    }

    // predict --as-flown prints the commands flown, RMSE 0 against the accepted labels.
    let run = |extra: &[&str]| {
        let out = Command::new(bin())
            .arg("predict")
            .arg(&pdir)
            .arg(&dir)
            .args(extra)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(out.status.success(), "{err}");
        let yaw: Vec<f64> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
            .collect();
        (yaw, err)
    };
    let (yaw, err) = run(&["--as-flown"]);
    assert!(err.contains("the policy's command as flown"), "{err}");
    assert!(
        err.contains("RMSE against the session's 6 labels: 0.0000"),
        "{err}"
    );
    for (y, f) in yaw.iter().zip(&flown) {
        assert!((y - f64::from(*f)).abs() < 1e-6);
    }
    let (raw, err) = run(&[]);
    assert!(err.contains("raw regression"), "{err}");
    let sse: f64 = (0..6)
        .map(|i| (raw[i] - f64::from(s.labels()[&i].yaw)).powi(2))
        .sum();
    let want = format!(
        "RMSE against the session's 6 labels: {:.4}",
        (sse / 6.0).sqrt()
    );
    assert!(err.contains(&want), "{want} in {err}");
    assert!(
        raw.iter().zip(&yaw).any(|(r, y)| (r - y).abs() > 1e-3),
        "the hold makes the commands differ from the raw regression"
    );
}

/// Flies straight on.
struct Straight;

impl Policy for Straight {
    fn yaw(&mut self, _: &Observation) -> sudav::Result<f32> {
        Ok(0.0)
    }
}

#[test]
fn the_collided_frame_is_marked_and_c_jumps_to_it() {
    let tmp = TempDir::new("relabel-crash");
    let dir = tmp.0.join("flight");
    let ending = sim_session(
        &dir,
        crash_forest(&SimSettings::default()),
        &mut Straight,
        200,
    );
    assert_eq!(ending, Some(Ending::Collision));
    let s = Session::open(&dir).unwrap();
    let n = s.frame_count();
    // 1.5 m ahead, radius 0.3 plus the vehicle's: contact before 15 frames of 0.1 m.
    assert!((5..15).contains(&n), "{n} frames");
    let marked: Vec<usize> = s
        .flown()
        .iter()
        .filter(|r| r.collided)
        .map(|r| r.frame)
        .collect();
    assert_eq!(marked, vec![n - 1], "the last frame flew into the trunk");
    assert_eq!(s.meta.ending, Some(Ending::Collision));

    let pdir = tmp.0.join("policy");
    hold_policy().save(&pdir).unwrap();
    let mut p = spawn(&dir, &pdir, &[]);
    p.expect(format!("crash at {}", n - 1).as_str()).unwrap();
    p.send("c").unwrap();
    p.expect(format!("frame {}: the flight crashed here", n - 1).as_str())
        .unwrap();
    p.expect(format!("frame {0}/{0}", n - 1).as_str()).unwrap();
    p.send("u").unwrap();
    p.expect("frame 0: the next unlabelled one").unwrap();
    p.send("q").unwrap();
    p.expect(Eof).unwrap();
}

#[test]
fn drone_sessions_give_the_policy_the_navdata_heading_from_the_first_frame() {
    use sudav::drone::navdata::Demo;
    use sudav::drone::navlog::{NavRow, NavdataLog};
    use sudav::session::{Camera, Pilot, SessionMeta, SessionWriter, Source};
    let tmp = TempDir::new("relabel-drone");
    let dir = tmp.0.join("flight");
    let settings = SimSettings::default();
    let forest = open_forest(&settings);
    let mut r = sudav::sim::Renderer::new(
        &settings.camera,
        settings.vehicle.altitude_m,
        &forest.appearance,
    )
    .unwrap();
    let cam = Camera::default();
    let meta = SessionMeta::new(Source::Drone, cam, Pilot::Model { path: "m".into() });
    let mut w = SessionWriter::create(&dir, meta, false).unwrap();
    let mut log = NavdataLog::create(&dir).unwrap();
    let mut pilot = ModelPolicy::new(hold_policy()).unwrap();
    // psi in millidegrees as the drone reports it: no demo on frame 0, then from 170 degrees
    // across the +-180 seam; the heading is psi less the first psi seen (170).
    let psi_mdeg = [
        None,
        Some(170_000.0f32),
        Some(175_500.0),
        Some(-176_250.0),
        Some(150_000.0),
    ];
    let mut flown = Vec::new();
    let mut reference = None;
    for (i, psi) in psi_mdeg.iter().enumerate() {
        let pose = sudav::flight::SimPose {
            x_m: 2.0 + 0.2 * i as f64,
            y_m: 50.0,
            heading_rad: 0.0,
        };
        let mut camera = sudav::image::GrayFrame::new(1, 1);
        r.render(&forest, &pose, &mut camera);
        let mut frame = sudav::image::GrayFrame::new(0, 0);
        sudav::image::FeatureInput::default().convert(&camera, &mut frame);
        // As DroneVehicle::heading: psi less the first one, wrapped.
        let heading = psi.map(|p| {
            let r: f32 = *reference.get_or_insert(p);
            sudav::geometry::wrap_pi((f64::from(p - r) / 1000.0).to_radians())
        });
        let obs = Observation {
            index: i,
            t_s: i as f64 / 15.0,
            frame,
            pose: None,
            heading_rad: heading,
        };
        let yaw = pilot.yaw(&obs).unwrap();
        w.write(&obs, yaw, false).unwrap();
        let row = NavRow {
            navdata_age_s: Some(0.01),
            demo: psi.map(|p| Demo {
                psi_mdeg: p,
                ..Demo::default()
            }),
            state: 0,
            phase: None,
        };
        log.append(i, obs.t_s, &row).unwrap();
        flown.push((yaw, heading));
    }
    w.finish(Some(Ending::Stopped)).unwrap();
    log.sync().unwrap();

    let s = Session::open(&dir).unwrap();
    let headings = session_headings(&s).unwrap();
    let mut as_flown = AsFlown::new(&s, ModelPolicy::new(hold_policy()).unwrap()).unwrap();
    for (i, (yaw, heading)) in flown.iter().enumerate() {
        match (headings[i], heading) {
            (None, None) => {}
            (Some(a), Some(b)) => assert!((a - b).abs() < 1e-6, "frame {i}: {a} {b}"),
            other => panic!("frame {i}: {other:?}"),
        }
        let c = as_flown.command(i).unwrap();
        assert!((c - yaw).abs() < 1e-5, "frame {i}: shown {c}, flown {yaw}");
    }
    // The seam: -176.25 is 13.75 degrees right of 170.
    assert!((headings[3].unwrap() - 13.75f64.to_radians()).abs() < 1e-9);
    // Training on the session: the label less the hold at the navdata heading (frame 0, with
    // no heading, cannot be a target of a policy with a hold).
    let mut lw = sudav::session::LabelWriter::open(&dir).unwrap();
    for (i, (yaw, _)) in flown.iter().enumerate().skip(1) {
        lw.append(i, *yaw, "human").unwrap();
    }
    lw.sync().unwrap();
    let set = sudav::app::training_set::gather(
        std::slice::from_ref(&dir),
        &[],
        &sudav::features::FeatureSpec::default(),
        None,
        &|_| Box::new(|_| {}),
        &mut |_| {},
    )
    .unwrap();
    let hold = hold_policy().hold;
    let targets = set.targets(hold, Path::new("policy")).unwrap();
    for (k, t) in targets.iter().enumerate() {
        let (yaw, heading) = flown[k + 1];
        let want = f64::from(yaw) - f64::from(hold.unwrap().command(heading.unwrap()));
        assert!((t - want).abs() < 1e-5, "frame {}: {t} {want}", k + 1);
    }
    // Without the navdata heading the hold would be left out: the commands differ.
    let mut bare = ModelPolicy::new(hold_policy()).unwrap();
    let f1 = s.load_frame(3).unwrap();
    assert!((bare.command_of(&f1, None).unwrap() - flown[3].0).abs() > 1e-3);
}

#[test]
fn joystick_without_a_pad_and_bad_rates_are_clear_errors() {
    let tmp = TempDir::new("relabel-joy");
    let (dir, pdir) = hold_fixture(&tmp.0, 2);
    let run = |extra: &[&str]| {
        let out = Command::new(bin())
            .arg("relabel")
            .arg(&dir)
            .arg("--model")
            .arg(&pdir)
            .args(extra)
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    // No gamepad on a test machine (gilrs sees none, or cannot start without input devices).
    let err = run(&["--joystick"]);
    assert!(
        err.contains("--joystick: no gamepad to label with"),
        "{err}"
    );
    assert!(err.contains("gamepad") || err.contains("gilrs"), "{err}");
    let err = run(&["--fps", "40"]);
    assert!(
        err.contains("--fps 40: give a rate from 0.5 to 30"),
        "{err}"
    );
}
