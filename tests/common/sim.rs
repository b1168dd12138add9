//! Simulator fixtures: a temporary directory, a forest with nothing to hit near the flight line,
//! and a tiny model trained on a few of its rendered frames.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use sudav::features::{extract_frames, FeatureSpec};
use sudav::flight::SimPose;
use sudav::image::{FeatureInput, GrayFrame};
use sudav::model::{FitOptions, KernelRidge, Model};
use sudav::sim::{Forest, Renderer, SimSettings, Trunk};

/// A temporary directory removed on drop (unique per call: tests in one binary run in parallel).
pub struct TempDir(pub PathBuf);

impl TempDir {
    /// A fresh directory named after `name`, the process and a counter.
    pub fn new(name: &str) -> TempDir {
        static NEXT: AtomicUsize = AtomicUsize::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("sudav-{name}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A forest with a few trunks well off the flight line (nothing to hit in a few seconds).
pub fn open_forest(settings: &SimSettings) -> Forest {
    let trunks = vec![
        Trunk::new(12.0, 46.0, 0.3),
        Trunk::new(15.0, 55.0, 0.3),
        Trunk::new(20.0, 48.0, 0.25),
    ];
    Forest::from_trunks(trunks, settings).unwrap()
}

/// A tiny model on the default features of six frames of [`open_forest`], with fixed
/// pseudo-random labels in [-0.5, 0.5] (a small LCG: the tests are deterministic).
pub fn tiny_model() -> Model {
    let settings = SimSettings::default();
    let forest = open_forest(&settings);
    let mut r = Renderer::new(
        &settings.camera,
        settings.vehicle.altitude_m,
        &forest.appearance,
    )
    .unwrap();
    let frames: Vec<GrayFrame> = (0..6)
        .map(|i| {
            let pose = SimPose {
                x_m: 2.0 + f64::from(i),
                y_m: 50.0 + 0.3 * f64::from(i % 3),
                heading_rad: 0.1 * f64::from(i - 3),
            };
            let mut camera = GrayFrame::new(1, 1);
            r.render(&forest, &pose, &mut camera);
            let mut frame = GrayFrame::new(0, 0);
            FeatureInput::default().convert(&camera, &mut frame);
            frame
        })
        .collect();
    let spec = FeatureSpec::default();
    let x = extract_frames(&frames, &spec, &|_| {}).unwrap();
    let mut s: u64 = 0x2545_f491_4f6c_dd1d;
    let y: Vec<f64> = (0..frames.len())
        .map(|_| {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        })
        .collect();
    let opts = FitOptions {
        spec: Some(spec),
        ..FitOptions::default()
    };
    KernelRidge::fit(&x.data, x.cols, &y, None, &opts)
        .unwrap()
        .0
}

/// A heading-hold flight policy around [`tiny_model`]: goal 0.3 rad to the right, gain 0.8 per
/// radian (so the command flown depends on the heading, not on the frame alone).
pub fn hold_policy() -> sudav::policy::ComposedPolicy {
    sudav::policy::ComposedPolicy {
        avoid: std::sync::Arc::new(tiny_model()),
        gate: None,
        hold: Some(sudav::policy::HeadingHold {
            gain_per_rad: 0.8,
            goal_rad: 0.3,
            max: None,
        }),
        joint: None,
        avoid_gain: 1.0,
    }
}

/// A forest with one trunk straight ahead of the start (2, 50): a straight flight hits it
/// after about ten frames.
pub fn crash_forest(settings: &SimSettings) -> Forest {
    Forest::from_trunks(vec![Trunk::new(3.5, 50.0, 0.3)], settings).unwrap()
}

/// A model-flown simulator session in `dir`: `policy` flies `forest` with the default settings
/// for at most `max_frames` frames (the flight ends earlier on a collision); each frame is
/// written with the command flown and no label, and the writer is finished with how the flight
/// ended (`None` when it was cut at `max_frames`). Returns the ending.
pub fn sim_session(
    dir: &std::path::Path,
    forest: Forest,
    policy: &mut dyn sudav::flight::Policy,
    max_frames: usize,
) -> Option<sudav::flight::Ending> {
    sim_session_with(dir, forest, &SimSettings::default(), policy, max_frames)
}

/// [`sim_session`] with other simulator settings (recorded in the session's metadata).
pub fn sim_session_with(
    dir: &std::path::Path,
    forest: Forest,
    settings: &SimSettings,
    policy: &mut dyn sudav::flight::Policy,
    max_frames: usize,
) -> Option<sudav::flight::Ending> {
    use sudav::flight::{Step, Vehicle};
    use sudav::session::{Pilot, SessionWriter};
    let seed = forest.seed;
    let mut v = sudav::sim::SimVehicle::new(std::sync::Arc::new(forest), settings).unwrap();
    let meta = sudav::app::fly_forests::sim_session_meta(
        settings,
        seed,
        Pilot::Model { path: "m".into() },
    )
    .unwrap();
    let mut w = SessionWriter::create(dir, meta, false).unwrap();
    let mut ending = None;
    for _ in 0..max_frames {
        let obs = v.observe().unwrap();
        let yaw = policy.yaw(&obs).unwrap().clamp(-1.0, 1.0);
        w.write(&obs, yaw, false).unwrap();
        if let Step::Done(e) = v.command(yaw).unwrap() {
            ending = Some(e);
            break;
        }
    }
    w.finish(ending).unwrap();
    ending
}

/// The training sessions of a DAgger run of two training forests (seeds 0 and 1) in the
/// iterations given.
pub fn dagger_sessions(
    run: &std::path::Path,
    iterations: std::ops::RangeInclusive<usize>,
) -> Vec<std::path::PathBuf> {
    iterations
        .flat_map(|k| (0..2).map(move |s| run.join(format!("iter-{k}/train-{s}"))))
        .collect()
}

/// `sudav train`'s flags that rebuild a default DAgger run's joint policy of the iteration
/// seeded `seed`, with the tests' 60 landmarks and the run's `turn_weight` (2 for the oracle,
/// 0 for a person's labels).
pub fn joint_train_flags(seed: usize, turn_weight: &str) -> Vec<String> {
    let seed = seed.to_string();
    [
        "--design",
        "joint",
        "--hold-gain",
        "2",
        "--landmarks",
        "60",
        "--lambda",
        "0.03",
        "--gamma-scale",
        "0.25",
        "--avoid-gain",
        "1.6",
        "--keep-every",
        "3",
        "--seed",
        &seed,
        "--turn-weight",
        turn_weight,
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// Checks that the policy in `dir` is a joint fit with the joint design's defaults: gate power
/// 1, landmarks shared by its two models, the sums beside them, ridge 0.03 (the factorisation
/// may raise it by a few parts in a billion where the kernel matrix is nearly singular) and
/// avoidance gain 1.6. Returns it.
pub fn joint_policy(dir: &std::path::Path) -> sudav::policy::ComposedPolicy {
    let policy = sudav::policy::ComposedPolicy::load(dir).unwrap();
    assert!(
        policy.joint.is_some() && policy.is_gated(),
        "{}",
        dir.display()
    );
    let gate = policy.gate.clone().unwrap();
    assert_eq!(gate.power, 1.0);
    assert!(gate.model.shares_support(&policy.avoid));
    let lambda = policy.avoid.lambda();
    assert!(
        (lambda / sudav::app::dagger::JOINT_LAMBDA - 1.0).abs() < 1e-6,
        "lambda {lambda}"
    );
    assert_eq!(policy.avoid_gain, sudav::app::dagger::JOINT_AVOID_GAIN);
    policy
}
