//! `sudav train`: fits (or updates) an RBF kernel ridge model on labelled frames.

use crate::cli::out::{outln, warnln};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressFinish, ProgressStyle};
use sudav::app::policy_fit::{self, Design};
use sudav::app::training_set::{self, is_npy, Event, TrainingSet};
use sudav::features::FeatureSpec;
use sudav::model::{FitOptions, FitReport};
use sudav::policy::{ComposedPolicy, HeadingHold};

/// Arguments of `sudav train`.
#[derive(clap::Args)]
pub struct Args {
    /// Session directories (their labels.csv; features are extracted or read from the session's
    /// feature cache), or FEATURES.npy matrices (frames x features, with --labels).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// The model directory to write (model.json, support.npy, alpha.npy, chol.npy, ...), as one
    /// unit: a reader sees the old or the new complete model.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Replace the model already in --output (otherwise an existing output is an error; not
    /// needed when --output is the --update model itself).
    #[arg(long, alias = "force")]
    pub overwrite: bool,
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
    /// How the flight policy is made of the labels: `plain` (the label from the image alone),
    /// `hold` (the label less a heading hold, flown with the hold added back) or `joint` (the
    /// label as a(x) + g(x) * hold(heading), two functions of the view fitted together and
    /// flown as a gated policy; what `sudav dagger --labeller person` builds). `hold` and
    /// `joint` need the heading of every frame (simulator sessions record it).
    #[arg(long, value_enum, default_value_t = DesignArg::Plain)]
    pub design: DesignArg,
    /// Heading-hold gain per radian towards heading 0 (the heading of the first frame on the
    /// drone) for `--design hold|joint`.
    #[arg(long, default_value_t = 2.0, value_name = "GAIN")]
    pub hold_gain: f64,
    /// Clamp the heading hold to +-this (command units) for `--design hold|joint`, as the
    /// simulator's `expert.visible.hold_max` clamps the expert's (a `dagger` run with it gives
    /// its models the same clamp) [default: no clamp].
    #[arg(long, value_name = "MAX")]
    pub hold_max: Option<f64>,
    /// Fly the avoidance model's prediction times this (`sudav dagger --labeller person` flies
    /// 1.6; the heading hold is not scaled) [default: 1; with --update, the model's own].
    #[arg(long, value_name = "GAIN", allow_negative_numbers = true)]
    pub avoid_gain: Option<f64>,
    /// Weigh each frame `1 + W |label|` in the fit, scaled to mean 1 (`sudav dagger
    /// --turn-weight`); with --update, the new frames among themselves.
    #[arg(
        long,
        value_name = "W",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub turn_weight: f64,
    /// Multiple of the median-heuristic gamma (instead of the median heuristic itself).
    #[arg(long, value_name = "SCALE", conflicts_with_all = ["gamma", "gamma_search"])]
    pub gamma_scale: Option<f64>,
    /// Seed of the landmark choice and of the median heuristic's sample (DAgger uses its run's
    /// seed plus the iteration).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Of each session use only the labelled frames whose number is a multiple of K (DAgger
    /// keeps every 3rd frame) [default: every labelled frame; of a session `dagger --sim` wrote
    /// without its frames, those whose features it stores].
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
    pub keep_every: Option<u64>,
}

/// The designs of `--design`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DesignArg {
    /// The label from the image alone.
    Plain,
    /// The label less a heading hold.
    Hold,
    /// The label as a(x) + g(x) * hold(heading).
    Joint,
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

/// Reads every input with `spec`, printing warnings and a progress bar per session.
pub fn gather(
    inputs: &[PathBuf],
    labels: &[PathBuf],
    spec: &FeatureSpec,
    keep_every: Option<usize>,
) -> anyhow::Result<TrainingSet> {
    let bar = |input: &Path| -> training_set::Progress {
        let pb = progress(0, &format!("features {}", input.display()))
            .with_finish(ProgressFinish::AndClear);
        Box::new(move |n| pb.inc(n as u64))
    };
    let mut warn = |e: Event<'_>| match e {
        Event::Warning(w) => warnln!("warning: {w}"),
    };
    Ok(training_set::gather(
        inputs, labels, spec, keep_every, &bar, &mut warn,
    )?)
}

fn print_report(out: &Path, r: &FitReport, secs: f64) -> anyhow::Result<()> {
    let loo = r.loo_rmse.map_or("-".to_string(), |v| format!("{v:.4}"));
    let train = r.train_rmse.map_or("-".to_string(), |v| format!("{v:.4}"));
    let raised = if r.lambda != r.lambda_requested {
        // The jitter is often far below the lambda's printed digits: say how much it was.
        format!(
            " (raised by {:.1e} from {:.3e}: a numerically singular system)",
            r.lambda - r.lambda_requested,
            r.lambda_requested
        )
    } else {
        String::new()
    };
    let lm = r
        .landmarks
        .map_or(String::new(), |m| format!("  landmarks {m}"));
    outln!(
        "{}: n {}  d {}  gamma {:.4e} ({})  lambda {:.3e} ({}){raised}  LOO RMSE {loo}  train RMSE {train}{lm}  time {secs:.2} s",
        out.display(),
        r.n,
        r.d,
        r.gamma,
        r.gamma_source,
        r.lambda,
        r.lambda_source,
    );
    Ok(())
}

/// Whether two paths name the same file or directory (both existing), or are equal as given.
fn same_path(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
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
    if !(args.hold_gain.is_finite() && args.hold_gain > 0.0) {
        bail!(
            "invalid --hold-gain {}: must be finite and positive",
            args.hold_gain
        );
    }
    if let Some(m) = args.hold_max {
        if !(m.is_finite() && m > 0.0) {
            bail!("invalid --hold-max {m}: must be finite and positive");
        }
    }
    if let Some(v) = args.gamma_scale {
        if !(v.is_finite() && v > 0.0) {
            bail!("invalid --gamma-scale {v}: must be finite and positive");
        }
    }
    if let Some(g) = args.avoid_gain {
        if !(g.is_finite() && g > 0.0) {
            bail!("invalid --avoid-gain {g}: must be finite and positive");
        }
    }
    if !(args.turn_weight.is_finite() && args.turn_weight >= 0.0) {
        bail!(
            "invalid --turn-weight {}: must be finite and 0 or more",
            args.turn_weight
        );
    }
    let keep_every = args
        .keep_every
        .map(|k| usize::try_from(k).unwrap_or(usize::MAX));
    // One writer of the output from here to the save (a second `train -o` is refused at once).
    let _lock = sudav::atomic::DirLock::acquire(&args.output)?;
    let in_place = args
        .update
        .as_ref()
        .is_some_and(|base| same_path(base, &args.output));
    if args.output.exists() && !args.overwrite && !in_place {
        bail!(
            "{} already exists: pass --overwrite to replace it",
            args.output.display()
        );
    }
    if let Some(base) = &args.update {
        let mut policy = ComposedPolicy::load(base)?;
        if let Some(g) = args.avoid_gain {
            policy.avoid_gain = g;
        }
        if args.gamma.is_some()
            || args.lambda.is_some()
            || args.landmarks.is_some()
            || args.gamma_scale.is_some()
        {
            bail!("--update keeps the model's gamma, lambda and kind; drop --gamma/--gamma-scale/--lambda/--landmarks or refit");
        }
        let spec = policy.spec().cloned().unwrap_or_default();
        let set = gather(&args.inputs, &args.labels, &spec, keep_every)?;
        if policy.joint.is_some() {
            // A joint policy adds the frames to its sums and solves again: incremental.
            let report = policy
                .update_joint(
                    &set.x,
                    &set.y,
                    &set.headings,
                    policy_fit::turn_weights(&set.y, args.turn_weight).as_deref(),
                    sudav::model::par_for(args.threads),
                )
                .with_context(|| format!("updating {}", base.display()))?;
            keep_sim_settings(&mut policy, set.sim_settings.as_ref());
            let sessions = [policy.avoid.provenance.sessions.clone(), set.sources].concat();
            policy_fit::set_provenance(
                &mut policy,
                args.dagger_iteration.or(set.dagger_iteration),
                &sessions,
            );
            policy.save(&args.output)?;
            print_report(&args.output, &report, t0.elapsed().as_secs_f64())?;
            return Ok(());
        }
        if set.d != policy.avoid.dim() {
            bail!(
                "new frames have {} features, {} has {} (another feature spec?)",
                set.d,
                base.display(),
                policy.avoid.dim()
            );
        }
        // A model flown with a heading hold learned the label less that hold: so do the new rows.
        let y = set.targets(policy.hold, base)?;
        keep_sim_settings(&mut policy, set.sim_settings.as_ref());
        let report = policy
            .update(
                &set.x,
                &y,
                policy_fit::turn_weights(&set.y, args.turn_weight).as_deref(),
            )
            .with_context(|| format!("updating {}", base.display()))?;
        let model = std::sync::Arc::make_mut(&mut policy.avoid);
        model.provenance.sessions.extend(set.sources);
        if let Some(it) = args.dagger_iteration.or(set.dagger_iteration) {
            model.provenance.dagger_iteration = Some(it);
        }
        policy.save(&args.output)?;
        print_report(&args.output, &report, t0.elapsed().as_secs_f64())?;
        return Ok(());
    }
    let spec = FeatureSpec::default();
    let set = gather(&args.inputs, &args.labels, &spec, keep_every)?;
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
        gamma_multiples: match (args.gamma_scale, args.gamma_search) {
            (Some(s), _) => vec![s],
            (None, true) => vec![0.5, 1.0, 2.0],
            (None, false) => vec![1.0],
        },
        threads: args.threads,
        seed: args.seed.unwrap_or(FitOptions::default().seed),
        ..FitOptions::default()
    };
    let hold = HeadingHold {
        max: args.hold_max,
        ..HeadingHold::towards_zero(args.hold_gain)
    };
    let design = match args.design {
        DesignArg::Plain => Design::Plain,
        DesignArg::Hold => Design::HoldResidual(hold),
        DesignArg::Joint => Design::Joint(hold),
    };
    let opts = match design {
        // The joint fit has no leave-one-out selection: DAgger's ridge unless one is given.
        Design::Joint(_) => FitOptions {
            lambda: Some(args.lambda.unwrap_or(0.01)),
            ..opts
        },
        // The hold is added when flying, so the learned part is not clamped (as in DAgger).
        Design::HoldResidual(_) => FitOptions {
            clamp: false,
            ..opts
        },
        Design::Plain => opts,
    };
    let (mut policy, report) = policy_fit::fit(
        design,
        &set.x,
        set.d,
        &set.y,
        &set.headings,
        policy_fit::turn_weights(&set.y, args.turn_weight).as_deref(),
        &opts,
    )
    .with_context(|| format!("fitting the {design:?} policy"))?;
    policy_fit::set_provenance(
        &mut policy,
        args.dagger_iteration.or(set.dagger_iteration),
        &set.sources,
    );
    policy_fit::record_sim_settings(&mut policy, set.sim_settings);
    policy.avoid_gain = args.avoid_gain.unwrap_or(1.0);
    policy.save(&args.output)?;
    print_report(&args.output, &report, t0.elapsed().as_secs_f64())?;
    Ok(())
}

/// An updated model keeps the simulator settings it was trained in only if the new frames were
/// flown in the same ones.
fn keep_sim_settings(policy: &mut ComposedPolicy, new: Option<&serde_json::Value>) {
    let old = policy.avoid.provenance.sim_settings.clone();
    if old.is_some() && old.as_ref() != new {
        policy_fit::record_sim_settings(policy, None);
    }
}
