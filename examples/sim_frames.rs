//! Renders sample simulator frames as PNG: `cargo run --example sim_frames -- DIR [SEED] [--variation]`.
//!
//! Flies the oracle expert through the forest of SEED and writes every 30th frame (2 s apart)
//! of the first 20 s as `DIR/sim_frame_NNN.png`, and the flight's top-down plot as `DIR/plot.png`.

use std::sync::Arc;

use sudav::flight::{Policy, Vehicle};
use sudav::sim::{plot, Forest, OracleExpert, SimSettings, SimVehicle};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = std::path::PathBuf::from(
        args.first()
            .ok_or("usage: sim_frames DIR [SEED] [--variation]")?,
    );
    let seed: u64 = args
        .get(1)
        .filter(|a| !a.starts_with("--"))
        .map_or(Ok(0), |s| s.parse())?;
    let settings = SimSettings {
        variation: args.iter().any(|a| a == "--variation"),
        ..SimSettings::default()
    };
    std::fs::create_dir_all(&dir)?;
    let forest = Arc::new(Forest::generate(seed, &settings)?);
    let mut vehicle = SimVehicle::new(forest.clone(), &settings)?;
    let mut expert = OracleExpert::new(forest.clone(), &settings)?;
    for i in 0..300 {
        let obs = vehicle.observe()?;
        if i % 30 == 0 {
            let f = &obs.frame;
            let img = image::GrayImage::from_raw(f.width as u32, f.height as u32, f.data.clone())
                .ok_or("frame size")?;
            img.save(dir.join(format!("sim_frame_{i:03}.png")))?;
        }
        let yaw = expert.yaw(&obs)?;
        if let sudav::flight::Step::Done(_) = vehicle.command(yaw)? {
            break;
        }
    }
    plot::write_png(
        &dir.join("plot.png"),
        &plot::TopDown {
            forest: &forest,
            title: "the expert's flight",
            path: vehicle.path(),
            pilot: "expert",
            failure: None,
            expert_path: None,
        },
    )?;
    Ok(())
}
