//! `sudav predict`: one yaw per frame of a session or a feature matrix, as `frame,yaw` CSV:
//! the avoidance model's raw regression, or (`--as-flown`) the policy's command as flown, with
//! its heading hold at the session's headings. Standard error says which, and the RMSE against
//! the session's labels when it has some.

use crate::cli::out::{self, warnln};
use std::path::PathBuf;
use std::time::Instant;

use anyhow::bail;
use sudav::app::headings::AsFlown;
use sudav::features::cache::cached_features;
use sudav::npy::read_matrix_f32;
use sudav::policy::{FlightPolicy, ModelPolicy};
use sudav::session::Session;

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
    /// Print the policy's command as flown (the avoidance model plus the gated heading hold at
    /// each frame's heading: the simulator's pose, or the drone's navdata psi less the first
    /// frame's) instead of the avoidance model's raw regression (the default). Needs a session.
    #[arg(long)]
    pub as_flown: bool,
}

/// Runs `sudav predict`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let policy = FlightPolicy::load(&args.model)?;
    let is_npy = args
        .input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    if args.as_flown {
        if is_npy {
            bail!("--as-flown needs a session (the frames' headings), not a feature matrix");
        }
        return as_flown(&args, policy, t0);
    }
    // The avoidance model's raw regression (a gate and a hold need the heading: --as-flown);
    // an ensemble's is its members' mean.
    let members = policy.members();
    let model = members[0].avoid.clone();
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
        let opened = Session::open(&args.input)?;
        for w in &opened.warnings {
            warnln!("warning: {w}");
        }
        opened.require_frames("`sudav predict`")?;
        let paths = opened.frame_paths();
        let pb = super::train::progress(paths.len() as u64, "features");
        let size = (opened.meta.camera.width, opened.meta.camera.height);
        let cached = cached_features(&args.input, &paths, size, &spec, &|n| pb.inc(n as u64))?;
        if let Some(why) = &cached.not_cached {
            warnln!("warning: the features are not cached (computed again next time): {why}");
        }
        let m = cached.matrix;
        pb.finish_and_clear();
        (m.data, (0..paths.len() as u64).collect())
    };
    let mut yaw = model.predict_batch_f64(&x)?;
    for m in &members[1..] {
        for (y, other) in yaw.iter_mut().zip(m.avoid.predict_batch_f64(&x)?) {
            *y += other;
        }
    }
    for y in &mut yaw {
        *y /= members.len() as f64;
    }
    write_csv(&args, frames.iter().copied().zip(yaw.iter().copied()))?;
    warnln!(
        "yaw: the avoidance model's raw regression (no heading hold, no gate; --as-flown gives the policy's command as flown)"
    );
    if !is_npy {
        report_rmse(&Session::open(&args.input)?, &yaw);
    }
    if members.len() > 1 {
        warnln!(
            "an ensemble of {} policies: the mean of their avoidance models; the figures below are member 0's",
            members.len()
        );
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

/// `--as-flown`: the policy's command at each frame's heading.
fn as_flown(args: &Args, policy: FlightPolicy, t0: Instant) -> anyhow::Result<()> {
    let session = Session::open(&args.input)?;
    for w in &session.warnings {
        warnln!("warning: {w}");
    }
    session.require_frames("`sudav predict --as-flown`")?;
    let hold = policy.members()[0].hold;
    let mut flown = AsFlown::new(&session, ModelPolicy::new(policy)?)?;
    let n = session.frame_count();
    let pb = super::train::progress(n as u64, "frames");
    let mut yaw = Vec::with_capacity(n);
    for i in 0..n {
        yaw.push(f64::from(flown.command(i)?));
        pb.inc(1);
    }
    pb.finish_and_clear();
    write_csv(args, (0..n as u64).zip(yaw.iter().copied()))?;
    let with_heading = flown.frames_with_heading();
    match hold {
        Some(h) => warnln!(
            "yaw: the policy's command as flown (avoidance model + heading hold, gain {} per rad{}, at the session's headings: {with_heading} of {n} frames have one)",
            h.gain_per_rad,
            h.max.map_or(String::new(), |m| format!(" clamped to +-{m}"))
        ),
        None => warnln!(
            "yaw: the policy's command as flown (it has no heading hold, so the avoidance model's regression, clamped to [-1, 1])"
        ),
    }
    report_rmse(&session, &yaw);
    warnln!(
        "{}: {n} frames  time {:.2} s",
        args.model.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

fn write_csv(args: &Args, rows: impl Iterator<Item = (u64, f64)>) -> anyhow::Result<()> {
    let mut csv = String::from("frame,yaw\n");
    for (f, y) in rows {
        csv.push_str(&format!("{f},{y}\n"));
    }
    match &args.output {
        Some(path) => sudav::atomic::write(path, csv.as_bytes())?,
        None => {
            out::stdout_bytes(csv.as_bytes())?;
        }
    }
    Ok(())
}

/// Prints the RMSE of `yaw` (one per frame) against the session's labels, if it has some.
fn report_rmse(session: &Session, yaw: &[f64]) {
    match rmse_against_labels(session, yaw) {
        Some((rmse, k)) => warnln!("RMSE against the session's {k} labels: {rmse:.4}"),
        None => warnln!("the session has no labels: no RMSE"),
    }
}

/// The RMSE of `yaw` against the labelled frames and their count (`None` without labels).
pub fn rmse_against_labels(session: &Session, yaw: &[f64]) -> Option<(f64, usize)> {
    let pairs: Vec<(f64, f64)> = session
        .labels()
        .iter()
        .filter_map(|(&i, l)| yaw.get(i).map(|&y| (y, f64::from(l.yaw))))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let sse: f64 = pairs.iter().map(|(y, l)| (y - l) * (y - l)).sum();
    Some(((sse / pairs.len() as f64).sqrt(), pairs.len()))
}
