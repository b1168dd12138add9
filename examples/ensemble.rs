//! Writes an ensemble of flight policies (their mean command) to a directory, for flying
//! models of a finished run together with `sudav fly --sim --model OUT`.
//! `cargo run --release --example ensemble -- OUT POLICY_DIR...`
use std::path::PathBuf;

use sudav::policy::{ComposedPolicy, FlightPolicy};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    let [out, members @ ..] = args.as_slice() else {
        return Err("usage: ensemble OUT POLICY_DIR...".into());
    };
    let policies = members
        .iter()
        .map(|d| ComposedPolicy::load(d).map_err(|e| format!("{}: {e}", d.display())))
        .collect::<Result<Vec<_>, _>>()?;
    FlightPolicy::mean(policies)?.save(out)?;
    println!("{}: the mean of {} policies", out.display(), members.len());
    Ok(())
}
