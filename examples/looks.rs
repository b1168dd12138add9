//! Variation study: prints the look and the trunk radii `--variation` drew for each forest, one
//! tab-separated row a seed, to set beside which forests a model failed.
//! `cargo run --release --example looks -- FIRST_SEED [FORESTS]` (default 100 forests).
use sudav::sim::{Forest, SimSettings};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let first: u64 = args.first().map_or(Ok(1_000_000), |s| s.parse())?;
    let n: u64 = args.get(1).map_or(Ok(100), |s| s.parse())?;
    let settings = SimSettings {
        variation: true,
        ..SimSettings::default()
    };
    println!("seed\tambient\tdiffuse\tbark\tbark_contrast\tground\tground_contrast\tsky_top\tfog\tfog_scale\tr_min_m\tr_max_m");
    for seed in first..first + n {
        let f = Forest::generate(seed, &settings)?;
        let a = &f.appearance;
        let (lo, hi) = f
            .trunks
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(lo, hi), t| {
                (lo.min(t.r), hi.max(t.r))
            });
        println!(
            "{seed}\t{:.3}\t{:.3}\t{:.1}\t{:.3}\t{:.1}\t{:.3}\t{:.1}\t{:.1}\t{:.3}\t{lo:.3}\t{hi:.3}",
            a.ambient,
            a.diffuse,
            a.bark_level,
            a.bark_contrast,
            a.ground_level,
            a.ground_contrast,
            a.sky_top,
            a.fog_level,
            a.fog_scale
        );
    }
    Ok(())
}
