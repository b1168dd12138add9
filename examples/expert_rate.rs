//! Expert success over N forests for settings JSON: `expert_rate SETTINGS.json N`.
use rayon::prelude::*;
use sudav::flight::NoRecorder;
use sudav::sim::{fly_expert, SimSettings};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let settings: SimSettings = match args.first() {
        Some(p) => serde_json::from_str(&std::fs::read_to_string(p)?)?,
        None => SimSettings::default(),
    };
    let n: u64 = args.get(1).map_or(Ok(100), |s| s.parse())?;
    let results: Vec<_> = (0..n)
        .into_par_iter()
        .map(|s| fly_expert(s, &settings, &mut NoRecorder, false).map(|(_, f)| f.metrics))
        .collect::<Result<_, _>>()?;
    let ok = results.iter().filter(|m| m.success).count();
    let fails: Vec<String> = results
        .iter()
        .filter(|m| !m.success)
        .map(|m| format!("{}:{:?}@{:.0}", m.seed, m.ending, m.distance_x_m))
        .collect();
    println!("{ok}/{n} success; failures {fails:?}");
    Ok(())
}
