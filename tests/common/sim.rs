//! Simulator fixtures: a temporary directory, a forest with nothing to hit near the flight line,
//! and a tiny model trained on a few of its rendered frames.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use sudav::features::{extract_frames, FeatureSpec};
use sudav::flight::SimPose;
use sudav::image::GrayFrame;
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
            let mut frame = GrayFrame::new(1, 1);
            r.render(&forest, &pose, &mut frame);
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
