//! `sudav predict`: one yaw per frame of a session or a feature matrix, as `frame,yaw` CSV.

use crate::cli::out::{self, warnln};
use std::path::PathBuf;
use std::time::Instant;

use anyhow::bail;
use sudav::features::cache::cached_features;
use sudav::npy::read_matrix_f32;
use sudav::policy::ComposedPolicy;

/// Arguments of `sudav predict`.
#[derive(clap::Args)]
pub struct Args {
    /// The model directory (written by `sudav train`).
    pub model: PathBuf,
    /// A session directory (its frames) or a FEATURES.npy matrix (frames x features).
    pub input: PathBuf,
    /// Write the `frame,yaw` CSV here instead of standard output.
    #[arg(short = 'o', long = "output")]
    pub output: Option<PathBuf>,
}

/// Runs `sudav predict`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    // The avoidance model of a flight policy (a gate and a hold need the heading, not known here).
    let model = ComposedPolicy::load(&args.model)?.avoid;
    let is_npy = args
        .input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    let (x, frames): (Vec<f32>, Vec<u64>) = if is_npy {
        let (x, d) = read_matrix_f32(&args.input)?;
        if d != model.dim() {
            bail!(
                "{} has {d} features per frame, the model {} expects {}",
                args.input.display(),
                args.model.display(),
                model.dim()
            );
        }
        let n = x.len() / d.max(1);
        (x, (0..n as u64).collect())
    } else {
        let Some(spec) = model.spec().cloned() else {
            bail!(
                "{} was trained on raw feature matrices (no feature spec); give a FEATURES.npy",
                args.model.display()
            );
        };
        let paths = sudav::session::Session::open(&args.input)?.frame_paths();
        let pb = super::train::progress(paths.len() as u64, "features");
        let cached = cached_features(&args.input, &paths, &spec, &|n| pb.inc(n as u64))?;
        pb.finish_and_clear();
        if let Some(why) = &cached.not_cached {
            warnln!("warning: the features are not cached (computed again next time): {why}");
        }
        let m = cached.matrix;
        (m.data, (0..paths.len() as u64).collect())
    };
    let yaw = model.predict_batch_f64(&x)?;
    let mut csv = String::with_capacity(16 * yaw.len() + 16);
    csv.push_str("frame,yaw\n");
    for (f, y) in frames.iter().zip(&yaw) {
        csv.push_str(&format!("{f},{y}\n"));
    }
    match &args.output {
        Some(path) => {
            sudav::atomic::write(path, csv.as_bytes())?;
        }
        None => {
            out::stdout_bytes(csv.as_bytes())?;
        }
    }
    warnln!(
        "{}: {} frames, n {} d {} gamma {:.4e} lambda {:.3e} LOO RMSE {}  time {:.2} s",
        args.model.display(),
        yaw.len(),
        model.n_support(),
        model.dim(),
        model.gamma(),
        model.lambda(),
        model
            .report
            .loo_rmse
            .map_or("-".to_string(), |v| format!("{v:.4}")),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
