//! `sudav train`: fits (or updates) an RBF kernel ridge model on labelled frames.

use std::path::{Path, PathBuf};
use std::time::Instant;
use sudav::policy::ComposedPolicy;

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use sudav::features::{cache::cached_features, FeatureSpec};
use sudav::model::{FitOptions, FitReport, KernelRidge};
use sudav::npy::{read_matrix_f32, read_vector_f64};

/// Arguments of `sudav train`.
#[derive(clap::Args)]
pub struct Args {
    /// Session directories (their labels.csv; features are extracted or read from the session's
    /// feature cache), or FEATURES.npy matrices (frames x features, with --labels).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// The model directory to write (model.json, support.npy, alpha.npy, chol.npy, ...).
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Kernel width gamma in exp(-gamma ||x - x'||^2) (default: 1 / median squared distance
    /// between standardised training frames).
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Ridge lambda (default: the smallest exact leave-one-out error over 1e-6 .. 1e2).
    #[arg(long)]
    pub lambda: Option<f64>,
    /// Use the features as they are instead of standardising them (training mean and std).
    #[arg(long)]
    pub no_standardize: bool,
    /// Do not subtract the label mean. With --no-standardize as well, this is scikit-learn's
    /// KernelRidge(kernel="rbf") exactly, and predictions are not clamped to [-1, 1].
    #[arg(long)]
    pub no_center: bool,
    /// Do not clamp predictions to [-1, 1].
    #[arg(long)]
    pub no_clamp: bool,
    /// Fit a Nystroem approximation with M landmark frames (O(n M^2) time, O(M^2) memory) for
    /// data too large for the exact n x n fit.
    #[arg(long, value_name = "M")]
    pub landmarks: Option<usize>,
    /// Add the inputs' frames to this exact model (keeping its gamma, lambda and scaler) by
    /// extending its Cholesky factor, and write the result to --output.
    #[arg(long, value_name = "MODEL")]
    pub update: Option<PathBuf>,
    /// Also let leave-one-out choose gamma among 0.5, 1 and 2 times the median heuristic.
    #[arg(long)]
    pub gamma_search: bool,
    /// Labels (LABELS.npy, one yaw per frame) for the FEATURES.npy inputs, in the same order.
    #[arg(long, value_name = "LABELS.npy")]
    pub labels: Vec<PathBuf>,
    /// DAgger iteration recorded in model.json (default: the highest of the sessions').
    #[arg(long)]
    pub dagger_iteration: Option<u32>,
    /// Threads for the linear algebra (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

/// Training frames gathered from all inputs.
pub struct TrainingSet {
    /// Row-major features.
    pub x: Vec<f32>,
    /// Features per frame.
    pub d: usize,
    /// Labels.
    pub y: Vec<f64>,
    /// The inputs, as given.
    pub sources: Vec<String>,
    /// Highest DAgger iteration seen in the sessions.
    pub dagger_iteration: Option<u32>,
    /// The simulator's heading at each labelled frame, where the session records it.
    pub headings: Vec<Option<f64>>,
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} frames ({eta})") {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

fn is_npy(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy"))
}

/// `(frame, yaw, heading)` of the labelled frames and the DAgger iteration of a session.
type SessionLabels = (Vec<(usize, f64, Option<f64>)>, Option<u32>);

/// The labelled frames of a session: `(frame, yaw)` from `labels.csv` (a later row for the same
/// frame replaces an earlier one), and the session's DAgger iteration.
fn session_labels(dir: &Path) -> anyhow::Result<SessionLabels> {
    let session = sudav::session::Session::open(dir)?;
    for w in &session.warnings {
        eprintln!("warning: {w}");
    }
    let flown = session.flown();
    let labels = session
        .labels()
        .iter()
        .map(|(&f, l)| {
            let heading = flown.get(f).and_then(|r| r.pose).map(|p| p.heading_rad);
            (f, f64::from(l.yaw), heading)
        })
        .collect();
    Ok((labels, session.meta.dagger_iteration))
}

/// Reads every input with `spec` (features of sessions) and checks they agree on `d`.
pub fn gather(
    args_inputs: &[PathBuf],
    labels: &[PathBuf],
    spec: &FeatureSpec,
) -> anyhow::Result<TrainingSet> {
    let n_npy = args_inputs.iter().filter(|p| is_npy(p)).count();
    if n_npy != labels.len() {
        bail!(
            "{n_npy} FEATURES.npy input(s) but {} --labels file(s); give one LABELS.npy per matrix",
            labels.len()
        );
    }
    let mut set = TrainingSet {
        x: Vec::new(),
        d: 0,
        y: Vec::new(),
        sources: Vec::new(),
        dagger_iteration: None,
        headings: Vec::new(),
    };
    let mut label_files = labels.iter();
    for input in args_inputs {
        let (rows, d, y, headings): (Vec<f32>, usize, Vec<f64>, Vec<Option<f64>>) = if is_npy(input)
        {
            let (x, d) = read_matrix_f32(input)?;
            let lp = label_files.next().context("missing --labels")?;
            let y = read_vector_f64(lp)?;
            if y.len() * d != x.len() {
                bail!(
                    "{} frames in {} but {} labels in {}",
                    x.len() / d.max(1),
                    input.display(),
                    y.len(),
                    lp.display()
                );
            }
            let headings = vec![None; y.len()];
            (x, d, y, headings)
        } else {
            let (lab, it) = session_labels(input)?;
            if lab.is_empty() {
                eprintln!(
                    "warning: {} has no labelled frames (labels.csv); skipped",
                    input.display()
                );
                continue;
            }
            set.dagger_iteration = set.dagger_iteration.max(it);
            let pb = progress(0, &format!("features {}", input.display()));
            let frames = sudav::session::Session::open(input)?.frame_paths();
            let m = cached_features(input, &frames, spec, &|n| pb.inc(n as u64))?;
            pb.finish_and_clear();
            let mut x = Vec::with_capacity(lab.len() * m.cols);
            let mut y = Vec::with_capacity(lab.len());
            let mut headings = Vec::with_capacity(lab.len());
            for (frame, yaw, heading) in lab {
                if frame >= m.rows {
                    bail!(
                        "{}: label for frame {frame}, but the session has {} frames",
                        input.join("labels.csv").display(),
                        m.rows
                    );
                }
                x.extend_from_slice(m.row(frame));
                y.push(yaw);
                headings.push(heading);
            }
            (x, m.cols, y, headings)
        };
        if set.d != 0 && d != set.d {
            bail!("{} has {d} features per frame, earlier inputs {} (made with another feature spec?)", input.display(), set.d);
        }
        set.d = d;
        set.x.extend_from_slice(&rows);
        set.y.extend_from_slice(&y);
        set.headings.extend(headings);
        set.sources.push(input.display().to_string());
    }
    Ok(set)
}

fn print_report(out: &Path, r: &FitReport, secs: f64) {
    let loo = r.loo_rmse.map_or("-".to_string(), |v| format!("{v:.4}"));
    let train = r.train_rmse.map_or("-".to_string(), |v| format!("{v:.4}"));
    let raised = if r.lambda != r.lambda_requested {
        format!(" (raised from {:.3e}: singular system)", r.lambda_requested)
    } else {
        String::new()
    };
    let lm = r
        .landmarks
        .map_or(String::new(), |m| format!("  landmarks {m}"));
    println!(
        "{}: n {}  d {}  gamma {:.4e} ({})  lambda {:.3e} ({}){raised}  LOO RMSE {loo}  train RMSE {train}{lm}  time {secs:.2} s",
        out.display(),
        r.n,
        r.d,
        r.gamma,
        r.gamma_source,
        r.lambda,
        r.lambda_source,
    );
}

/// Runs `sudav train`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    for (name, v) in [("--gamma", args.gamma), ("--lambda", args.lambda)] {
        if let Some(v) = v {
            if !v.is_finite() || v < 0.0 || (name == "--gamma" && v == 0.0) {
                bail!("invalid {name} {v}: must be finite and positive");
            }
        }
    }
    if args.landmarks == Some(0) {
        bail!("invalid --landmarks 0: need at least one landmark");
    }
    if let Some(base) = &args.update {
        let mut policy = ComposedPolicy::load(base)?;
        if args.gamma.is_some() || args.lambda.is_some() || args.landmarks.is_some() {
            bail!("--update keeps the model's gamma, lambda and kind; drop --gamma/--lambda/--landmarks or refit");
        }
        let spec = policy.spec().cloned().unwrap_or_default();
        let set = gather(&args.inputs, &args.labels, &spec)?;
        if set.d != policy.avoid.dim() {
            bail!(
                "new frames have {} features, {} has {} (another feature spec?)",
                set.d,
                base.display(),
                policy.avoid.dim()
            );
        }
        // A model flown with a heading hold learned the label less that hold: so do the new rows.
        let mut y = set.y.clone();
        if let Some(hold) = policy.hold {
            let gain_per_rad = hold.gain_per_rad;
            for (i, (v, h)) in y.iter_mut().zip(&set.headings).enumerate() {
                let Some(h) = h else {
                    bail!(
                        "{} is flown with a heading hold (gain {gain_per_rad}) and learns each label less the hold, but new frame {i} has no heading (only simulator sessions record it)",
                        base.display()
                    );
                };
                *v -= f64::from(hold.command(*h));
            }
        }
        let report = policy
            .update(&set.x, &y, None)
            .with_context(|| format!("updating {}", base.display()))?;
        let model = std::sync::Arc::make_mut(&mut policy.avoid);
        model.provenance.sessions.extend(set.sources);
        if let Some(it) = args.dagger_iteration.or(set.dagger_iteration) {
            model.provenance.dagger_iteration = Some(it);
        }
        policy.save(&args.output)?;
        print_report(&args.output, &report, t0.elapsed().as_secs_f64());
        return Ok(());
    }
    let spec = FeatureSpec::default();
    let set = gather(&args.inputs, &args.labels, &spec)?;
    if set.y.is_empty() {
        bail!(
            "no labelled frames in {}",
            args.inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let from_sessions = args.inputs.iter().any(|p| !is_npy(p));
    let opts = FitOptions {
        spec: (from_sessions || set.d == spec.len()).then_some(spec),
        gamma: args.gamma,
        lambda: args.lambda,
        standardize: !args.no_standardize,
        center: !args.no_center,
        clamp: !(args.no_clamp || (args.no_standardize && args.no_center)),
        landmarks: args.landmarks,
        gamma_multiples: if args.gamma_search {
            vec![0.5, 1.0, 2.0]
        } else {
            vec![1.0]
        },
        threads: args.threads,
        ..FitOptions::default()
    };
    let (mut model, report) = KernelRidge::fit(&set.x, set.d, &set.y, None, &opts)?;
    model.provenance.sessions = set.sources;
    model.provenance.dagger_iteration = args.dagger_iteration.or(set.dagger_iteration);
    model.save(&args.output)?;
    print_report(&args.output, &report, t0.elapsed().as_secs_f64());
    Ok(())
}
