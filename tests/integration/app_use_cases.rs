//! The use cases of `sudav::app` called through the library, not the binary: a drone flight
//! against the loopback emulator, a video import, the training targets of a held model, and
//! flying forests with sessions.

use crate::common::sim::{open_forest, tiny_model, TempDir};
use opencv::core::{Mat, Scalar, Size, CV_8UC3};
use opencv::prelude::*;
use opencv::videoio::VideoWriter;
use std::path::Path;
use std::sync::{Arc, Mutex};
use sudav::app::drone_flight::{self, Event, ModelPilot, Options};
use sudav::app::training_set::{training_target, TrainingSet};
use sudav::app::{fly_forests, video_import};
use sudav::drone::client::DroneConfig;
use sudav::emulator::state::Major;
use sudav::emulator::{Emulator, EmulatorConfig, Ports};
use sudav::flight::{Ending, NoRecorder};
use sudav::policy::HeadingHold;
use sudav::session::{Pilot, Session, Source};
use sudav::sim::{self, SimSettings};

#[test]
fn drone_flight_against_the_loopback_emulator_lands_and_saves_the_session() {
    let tmp = TempDir::new("drone");
    let settings = SimSettings::default();
    let emu = Emulator::start(EmulatorConfig {
        ports: Ports::ephemeral(),
        forest: Some(Arc::new(open_forest(&settings))),
        sim: settings,
        ..EmulatorConfig::default()
    })
    .unwrap();
    let p = emu.ports();
    assert!(p.ip.is_loopback(), "loopback only");
    let config = DroneConfig {
        address: p.ip,
        at_port: p.at,
        navdata_port: p.navdata,
        video_port: p.video,
        ..DroneConfig::default()
    };
    let mut opts = Options::new(config, Some(0.5), Some(0.1), true, Some(2.0)).unwrap();
    let mut pilot = ModelPilot::new(tmp.0.join("model"), Arc::new(tiny_model())).unwrap();
    opts.config.frame_size = pilot.frame_size();
    let dir = tmp.0.join("flight");
    opts.output = Some(dir.clone());
    let mut lines = Vec::new();
    let (mut connected, mut landed) = (false, false);
    let report = drone_flight::run(&opts, &mut pilot, None, &mut |e| {
        match e {
            Event::Progress(m) => lines.push(m.to_string()),
            Event::Connected => connected = true,
            Event::Landed => landed = true,
        }
        Ok(())
    })
    .unwrap();
    assert!(report.failure.is_none(), "{:?}", report.failure);
    assert_eq!(report.ending, Some(Ending::Timeout), "{lines:?}");
    assert!(connected && landed);
    assert!(
        lines.iter().any(|l| l.starts_with("airborne at")),
        "{lines:?}"
    );
    assert!(report.frames >= 1 && report.forward_s >= 2.0);
    assert!(report.status.landed());
    assert_eq!(emu.status().major, Major::Landed);
    let saved = report.session.unwrap();
    assert_eq!(saved.dir, dir);
    let s = Session::open(&dir).unwrap();
    assert_eq!(s.meta.source, Source::Drone);
    assert_eq!(s.frame_count(), saved.frames);
    assert!(saved.navdata_rows >= 1);
    // Bad values are refused before anything connects.
    assert!(Options::new(DroneConfig::default(), None, Some(1.5), true, None).is_err());
    assert!(Options::new(DroneConfig::default(), Some(9.0), None, true, None).is_err());
    assert!(Options::new(DroneConfig::default(), None, None, true, Some(0.0)).is_err());
}

#[test]
fn video_import_writes_every_frame_with_its_label() {
    let tmp = TempDir::new("video");
    let video = tmp.0.join("v.avi");
    let fourcc = VideoWriter::fourcc('M', 'J', 'P', 'G').unwrap();
    let mut w = VideoWriter::new(
        video.to_str().unwrap(),
        fourcc,
        10.0,
        Size::new(64, 48),
        true,
    )
    .unwrap();
    for i in 0..6 {
        let level = f64::from(40 * i);
        let m = Mat::new_rows_cols_with_default(48, 64, CV_8UC3, Scalar::all(level)).unwrap();
        w.write(&m).unwrap();
    }
    w.release().unwrap();
    let labels = tmp.0.join("labels.csv");
    std::fs::write(&labels, "# by time\nt_s,yaw\n0.0,0.5\n0.29,-0.25\n").unwrap();
    let opts = video_import::Options {
        video,
        labels,
        output: tmp.0.join("session"),
        overwrite: false,
    };
    let mut seen = 0;
    let r = video_import::run(&opts, &mut |_| seen += 1).unwrap();
    assert_eq!((r.frames, r.labelled, seen), (6, 2, 6));
    let s = Session::open(&opts.output).unwrap();
    assert_eq!(s.meta.source, Source::Video);
    assert_eq!(s.frame_count(), 6);
    let yaws: Vec<(usize, f32)> = s.labels().iter().map(|(&f, l)| (f, l.yaw)).collect();
    assert_eq!(
        yaws,
        vec![(0, 0.5), (3, -0.25)],
        "0.29 s is frame 3 at 10 fps"
    );
    let f0 = s.load_frame(0).unwrap();
    let f5 = s.load_frame(5).unwrap();
    assert_eq!((f0.width, f0.height), (320, 240));
    assert!(
        f5.data[0] > f0.data[0] + 100,
        "brighter frames stay brighter"
    );
}

#[test]
fn a_held_model_learns_the_label_less_the_hold() {
    let hold = HeadingHold::towards_zero(2.0);
    // Heading 0.1 rad right of the goal: the hold steers 2 * -0.1 = -0.2 (as f32), so the
    // model learns 0.5 - (-0.2) = 0.7.
    let t = training_target(0.5, 0.1, Some(hold));
    assert!((t - 0.7).abs() < 1e-6, "{t}");
    assert_eq!(training_target(0.5, 0.1, None), 0.5);
    let set = TrainingSet {
        y: vec![0.5, -0.3],
        headings: vec![Some(0.1), Some(-0.25)],
        ..TrainingSet::default()
    };
    let y = set.targets(Some(hold), Path::new("m")).unwrap();
    assert!(
        (y[0] - 0.7).abs() < 1e-6 && (y[1] - (-0.3 - 0.5)).abs() < 1e-6,
        "{y:?}"
    );
    assert_eq!(set.targets(None, Path::new("m")).unwrap(), set.y);
    let no_heading = TrainingSet {
        y: vec![0.5],
        headings: vec![None],
        ..TrainingSet::default()
    };
    let e = no_heading.targets(Some(hold), Path::new("m")).unwrap_err();
    assert!(e.to_string().contains("frame 0 has no heading"), "{e}");
}

#[test]
fn fly_forests_saves_a_session_per_forest_and_flies_as_the_expert_does() {
    let tmp = TempDir::new("forests");
    let mut settings = SimSettings::default();
    settings.forest.trunks = 40;
    settings.forest.length_m = 30.0;
    let opts = fly_forests::Options {
        settings: &settings,
        seeds: vec![3, 4],
        render_frames: true,
        sessions: Some(fly_forests::Sessions {
            dir: tmp.0.clone(),
            overwrite: false,
            pilot: Pilot::Expert,
        }),
        threads: Some(2),
        keep_paths: true,
        stop: None,
    };
    let flown = Mutex::new(Vec::new());
    let r = fly_forests::run(&opts, None, &|fly_forests::Event::Flown(m)| {
        flown.lock().unwrap().push(m.seed)
    })
    .unwrap();
    let mut seen = flown.into_inner().unwrap();
    seen.sort();
    assert_eq!(seen, vec![3, 4]);
    assert_eq!(r.totals.forests, 2);
    assert_eq!(r.kept.len(), 2);
    for (m, seed) in r.flights.iter().zip([3, 4]) {
        assert_eq!(m.seed, seed, "in the order of the seeds");
        let dir = tmp.0.join(format!("forest-{seed:06}"));
        let s = Session::open(&dir).unwrap();
        assert_eq!(s.frame_count(), m.frames);
        assert_eq!(s.meta.seed, Some(seed));
        assert!(dir.join("metrics.json").is_file() && dir.join("plot.png").is_file());
        // The same flight as the expert's own, without sessions.
        let (_, alone) = sim::fly_expert(seed, &settings, &mut NoRecorder, true).unwrap();
        assert_eq!(alone.metrics.frames, m.frames);
        assert_eq!(alone.metrics.distance_x_m, m.distance_x_m);
        assert_eq!(alone.metrics.min_clearance_m, m.min_clearance_m);
    }
    // An existing session is refused without overwrite, naming the forest.
    let e = fly_forests::run(&opts, None, &|_| {}).err().unwrap();
    assert!(e.to_string().contains("already holds a session"), "{e}");
}

/// What one event of the DAgger loop said, kept for the test to read after the run.
#[derive(Debug, PartialEq)]
enum Heard {
    Phase(usize, String),
    Progress(usize, usize, usize),
    Fitting(usize, usize, bool),
    Row(usize),
    Playoff(usize),
}

fn listener(heard: &mut Vec<Heard>) -> impl FnMut(sudav::app::dagger::Event) + '_ {
    use sudav::app::dagger::Event;
    move |e| {
        heard.push(match e {
            Event::Phase { iteration, what } => Heard::Phase(iteration, what.to_string()),
            Event::Progress {
                iteration,
                done,
                total,
            } => Heard::Progress(iteration, done, total),
            Event::Fitting {
                iteration,
                frames,
                expected_s,
            } => {
                assert!(frames > 0);
                assert!(expected_s.is_none_or(|s| s.is_finite() && s >= 0.0));
                Heard::Fitting(iteration, frames, expected_s.is_some())
            }
            Event::Iteration(row) => Heard::Row(row.iteration),
            Event::Playoff { iteration, .. } => Heard::Playoff(iteration),
        })
    }
}

/// A DAgger run of two 15 m training forests of 75 trunks, one held-out and one validation
/// forest, 40 landmarks, with `sim`'s other settings.
fn tiny_dagger(mut sim: SimSettings) -> sudav::app::dagger::DaggerOptions {
    sim.forest.length_m = 15.0;
    sim.forest.trunks = 75;
    sudav::app::dagger::DaggerOptions {
        train_forests: 2,
        eval_forests: 1,
        validation_forests: 1,
        // The playoff's events are the dagger_cli tests' (whether it runs depends on a tie).
        playoff_forests: 0,
        landmarks: Some(40),
        sim,
        ..Default::default()
    }
}

#[test]
fn dagger_reports_the_progress_of_every_phase_on_the_callers_thread() {
    use sudav::app::dagger::{self, DaggerOptions};
    let tmp = TempDir::new("dagger-progress");
    let opts = DaggerOptions {
        iterations: 1,
        ..tiny_dagger(SimSettings::default())
    };
    let out = tmp.0.join("run");
    let mut heard = Vec::new();
    let report = dagger::run(&opts, &out, &mut listener(&mut heard)).unwrap();
    assert_eq!(report.iterations.len(), 2);
    // Each iteration: the flights' count 1..=2, the fit (its expected time known from the second
    // fit on), the held-out and validation flights' count (one batch), then the row.
    let mut expected = Vec::new();
    for k in 0..2 {
        let flier = if k == 0 { "expert" } else { "model" };
        expected.push(Heard::Phase(
            k,
            format!("{flier} flies the training forests"),
        ));
        expected.extend((1..=2).map(|n| Heard::Progress(k, n, 2)));
        expected.push(Heard::Phase(k, "fitting".into()));
        expected.push(Heard::Fitting(k, report.iterations[k].train_frames, k > 0));
        expected.push(Heard::Phase(
            k,
            "evaluating on held-out and validation forests".into(),
        ));
        expected.extend((1..=2).map(|n| Heard::Progress(k, n, 2)));
        expected.push(Heard::Row(k));
    }
    assert_eq!(heard, expected);

    // The disk estimate made before a run, against what the expert's iteration 0 wrote (its
    // flights reach the end of these short forests).
    let need = dagger::disk_need(&DaggerOptions {
        iterations: 0,
        ..opts.clone()
    })
    .unwrap();
    let (mut frames, mut bytes) = (0u64, 0u64);
    for seed in 0..2 {
        let dir = out.join("iter-0").join(format!("train-{seed}"));
        frames += Session::open(&dir).unwrap().frame_count() as u64;
        bytes += dir_bytes(&dir);
    }
    // Without keep_frames (the default) the sessions hold rows, labels and the kept frames'
    // features: no frames/, and the PNGs the estimate leaves out would be most of the bytes.
    let dir = out.join("iter-0").join("train-0");
    assert!(!dir.join("frames").exists() && dir.join("stored-features.npy").is_file());
    assert!(need.frame_bytes > 2 * need.bytes, "{need:?}");
    let ratio = |a: u64, b: u64| a as f64 / b as f64;
    assert!(
        (0.9..1.1).contains(&ratio(need.frames, frames)),
        "{need:?} for {frames} frames"
    );
    assert!(
        (0.6..1.6).contains(&ratio(need.bytes, bytes)),
        "{need:?} for {bytes} bytes"
    );
    // The models' estimate against every iteration's model and the delivered one on disk.
    let need = dagger::disk_need(&opts).unwrap();
    let mut models = dir_bytes(&out.join("model"));
    for k in 0..2 {
        models += dir_bytes(&out.join(format!("iter-{k}")).join("model"));
    }
    assert!(
        (0.7..1.1).contains(&ratio(models, need.model_bytes)),
        "{need:?} for {models} bytes of models"
    );

    // A resume that adds an iteration counts the saved sessions it reloads (2 iterations x 2).
    let mut heard = Vec::new();
    dagger::resume(&out, Some(2), &mut listener(&mut heard)).unwrap();
    let reloads: Vec<&Heard> = heard
        .iter()
        .filter(|h| matches!(h, Heard::Progress(1, _, 4)))
        .collect();
    let want: Vec<Heard> = (1..=4).map(|n| Heard::Progress(1, n, 4)).collect();
    assert_eq!(reloads, want.iter().collect::<Vec<_>>());
    assert!(heard.contains(&Heard::Phase(2, "model flies the training forests".into())));
}

/// Bytes of the files under `dir`, recursively.
fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let meta = e.metadata().unwrap();
            if meta.is_dir() {
                dir_bytes(&e.path())
            } else {
                meta.len()
            }
        })
        .sum()
}

#[test]
fn a_dagger_run_gives_its_models_the_experts_hold_clamp() {
    use sudav::app::dagger::{self, DaggerOptions};
    use sudav::policy::ComposedPolicy;
    let tmp = TempDir::new("dagger-hold-max");
    let mut sim = SimSettings::default();
    sim.expert.visible.as_mut().unwrap().hold_max = 0.5;
    let opts = DaggerOptions {
        iterations: 0,
        ..tiny_dagger(sim)
    };
    let out = tmp.0.join("run");
    dagger::run(&opts, &out, &mut |_| {}).unwrap();
    // The labels were made with the hold clamped to 0.5, so the models learn and fly that hold.
    let policy = ComposedPolicy::load(&out.join("model")).unwrap();
    let hold = policy.hold.unwrap();
    assert_eq!(hold.max, Some(0.5));
    assert_eq!(hold.command(1.0), -0.5);
    // The run's options record it, so a resume keeps it.
    let saved: DaggerOptions =
        serde_json::from_str(&std::fs::read_to_string(out.join("options.json")).unwrap()).unwrap();
    assert_eq!(saved.hold.and_then(|h| h.max), Some(0.5));
}
