//! Study helper: per-column depth (ray cast) of every frame of simulator sessions, as raw f32.
//! `cargo run --release --example depth -- COLUMNS SESSION_DIR...` writes SESSION_DIR/depth.f32.
use std::path::Path;

use sudav::geometry::{Point2, Vector2};
use sudav::sim::{Forest, SimSettings};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cols: usize = args[0].parse()?;
    let settings = SimSettings::default();
    let half = (settings.camera.hfov_deg / 2.0).to_radians();
    for dir in &args[1..] {
        let dir = Path::new(dir);
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("session.json"))?)?;
        let seed = meta["forest"]["seed"]
            .as_u64()
            .or(meta["seed"].as_u64())
            .ok_or("no seed")?;
        let forest = Forest::generate(seed, &settings)?;
        let mut out = Vec::new();
        let text = std::fs::read_to_string(dir.join("flown.csv"))?;
        for line in text.lines().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let (x, y, h): (f64, f64, f64) = (f[4].parse()?, f[5].parse()?, f[6].parse()?);
            for c in 0..cols {
                // pixel-uniform angles across the image, left to right
                let px = (c as f64 + 0.5) / cols as f64 * 2.0 - 1.0;
                let a = h + (px * half.tan()).atan();
                let d = forest
                    .cast_ray(Point2::new(x, y), Vector2::new(a.cos(), a.sin()), 12.0)
                    .map_or(12.0, |r| r.t);
                out.extend_from_slice(&(d as f32).to_le_bytes());
            }
        }
        std::fs::write(dir.join("depth.f32"), out)?;
    }
    Ok(())
}
