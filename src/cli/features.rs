//! `sudav features`: the feature matrix of a session (cached beside it) or of image files, as a
//! `.npy` file numpy can load.

use crate::cli::out::warnln;
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use sudav::features::{cache, extract_paths, FeatureMatrix, FeatureSpec};

/// Arguments of `sudav features`.
#[derive(clap::Args)]
pub struct Args {
    /// A session directory (frames in DIR/frames/NNNNNN.png), or one or more PNG/JPEG images of
    /// any size or colour (converted to the spec's gray frame first).
    #[arg(required = true, value_name = "SESSION_DIR | IMAGE")]
    pub inputs: Vec<PathBuf>,
    /// Write the frames x features float32 matrix here as .npy (required for images; for a
    /// session the cached matrix is also kept in DIR/features/).
    #[arg(short, long, value_name = "OUT.npy")]
    pub output: Option<PathBuf>,
    /// Feature spec as a JSON file (the fields of FeatureSpec); default: the standard 7 x 7
    /// windows, 2646 values per frame.
    #[arg(long, value_name = "SPEC.json")]
    pub spec: Option<PathBuf>,
    /// Worker threads for the batch extraction (default: all cores).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

fn progress(len: usize) -> ProgressBar {
    let pb = ProgressBar::new(len as u64);
    if !std::io::stderr().is_terminal() {
        pb.set_draw_target(ProgressDrawTarget::hidden());
    }
    if let Ok(style) =
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames {per_sec} eta {eta}")
    {
        pb.set_style(style);
    }
    pb
}

fn load_spec(path: &Option<PathBuf>) -> anyhow::Result<FeatureSpec> {
    let spec = match path {
        None => FeatureSpec::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            serde_json::from_str(&text)
                .with_context(|| format!("invalid feature spec ({})", p.display()))?
        }
    };
    spec.validate()?;
    Ok(spec)
}

/// Runs `sudav features`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let spec = load_spec(&args.spec)?;
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        if n == 0 {
            bail!("invalid --threads: 0 (need at least 1)");
        }
        pool = pool.num_threads(n);
    }
    let pool = pool.build().context("cannot start worker threads")?;
    let session = args.inputs.len() == 1 && args.inputs[0].is_dir();
    let (matrix, what): (FeatureMatrix, String) = if session {
        let dir = &args.inputs[0];
        let opened = sudav::session::Session::open(dir)?;
        for w in &opened.warnings {
            warnln!("warning: {w}");
        }
        opened.require_frames("`sudav features`")?;
        let frames = opened.frame_paths();
        let size = (opened.meta.camera.width, opened.meta.camera.height);
        if frames.is_empty() {
            bail!(
                "no frames in session {} (flown.csv has no rows)",
                dir.display()
            );
        }
        let pb = progress(frames.len());
        let cached = pool
            .install(|| cache::cached_features(dir, &frames, size, &spec, &|n| pb.inc(n as u64)))?;
        pb.finish_and_clear();
        let key = cache::cache_key(&spec, &frames)?;
        let what = match &cached.not_cached {
            None => format!("cached in {}", cache::cache_path(dir, &key).display()),
            Some(why) => {
                warnln!("warning: the features are not cached (computed again next time): {why}");
                "not cached".to_string()
            }
        };
        (cached.matrix, what)
    } else {
        for p in &args.inputs {
            if p.is_dir() {
                bail!(
                    "{} is a directory: give one session directory, or image files",
                    p.display()
                );
            }
        }
        if args.output.is_none() {
            bail!("-o OUT.npy is required when the inputs are images");
        }
        let pb = progress(args.inputs.len());
        let m = pool.install(|| extract_paths(&args.inputs, &spec, &|n| pb.inc(n as u64)))?;
        pb.finish_and_clear();
        (m, String::new())
    };
    if let Some(out) = &args.output {
        matrix.save_npy(out)?;
        warnln!(
            "{} frames x {} features -> {}",
            matrix.rows,
            matrix.cols,
            out.display()
        );
    } else {
        warnln!("{} frames x {} features, {what}", matrix.rows, matrix.cols);
    }
    Ok(())
}
