//! `sudav dagger --sim`: the whole DAgger loop, unattended, with the oracle expert as labeller;
//! with `--pilot keyboard|joystick` a person flies and relabels (the `guided` submodule).

mod guided;

use crate::cli::out::{self, outln, warnln};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

use sudav::app::dagger::{self, report, Choice, DaggerOptions, Event, Labeller, OracleFit};
use sudav::relabel::scripted::PersonLabeller;
use sudav::sim::SimSettings;

/// How long an unattended run takes, for `sudav dagger --help`: the figures are BENCHMARKS.md's
/// (the sections on where a default run's time goes and on the harder settings).
pub const RUN_TIME: &str = "\
Run time (--sim, a 2-core machine): with the defaults a run takes about 7.7-25 minutes alone, \
as fast as the machine's cores and memory (464-1495 s measured; the renderer, the conversion \
and the prediction use AVX2 or AVX-512 where the CPU has them). Each of its 6 models flies 20 \
held-out and 20 validation forests beside the 8 training forests, so evaluation is about 80 % \
of its frames, and a frame of the drone's 640 x 360 camera costs about 2 ms of CPU (render, \
features, prediction). --eval-forests 10 delivers the same model (the held-out forests only \
draw the learning curve) in about 87 % of the time (404 s against 464 measured; at 10 points \
a forest on the curve); --eval-forests 10 --validation-forests 10 cuts a run to about \
60-70 % (455 s against 662 measured), but chooses the model on 10 forests. At 3 m/s \
({\"vehicle\": {\"speed_mps\": 3.0}} in --sim-settings) a forest is half the frames, and a \
run about half the time. --variation \
takes about as long as the defaults, and --train-forests 16 adds 8 training flights an \
iteration (a --variation run with it took 1732 s, half of it beside another run). Twice the \
density ({\"forest\": {\"trunks\": 2000}}) takes longer: a run with the 8 training forests \
took 1623 s beside one other run, one with --train-forests 32 about 86 minutes beside four \
other jobs. Runs at once share the cores: two take about twice as long each.";

/// Arguments of `sudav dagger`: exactly one of --sim and --drone.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("vehicle").args(["sim", "drone"]).required(true)))]
pub struct Args {
    /// Run in the built-in forest simulator (the only vehicle DAgger runs unattended in).
    #[arg(long, conflicts_with_all = ["at_port", "navdata_port", "video_port"])]
    pub sim: bool,
    /// Run the guided loop (--pilot) on an AR.Drone 2.0 at this address (192.168.1.1 on its own
    /// Wi-Fi, 127.0.0.1 for `sudav emulate`): each iteration is one flight from take-off to
    /// landing (Enter takes off; the person flies iteration 0 as `sudav record --drone` does,
    /// the model the later ones as `sudav fly --drone` does, with its safety keys and rules),
    /// then the relabel terminal opens on the flight. With --resume, give --drone again, with
    /// the flight flags (--altitude, --max-seconds, ...) for the flights still to come.
    #[arg(
        long,
        value_name = "IP",
        requires = "pilot",
        conflicts_with_all = ["train_forests", "seed", "variation", "sim_settings"]
    )]
    pub drone: Option<std::net::IpAddr>,
    /// The drone's ports (with --drone).
    #[command(flatten)]
    pub ports: crate::cli::check::PortArgs,
    /// The drone flights' flags (with --drone).
    #[command(flatten)]
    pub flight: crate::cli::drone_flight::FlightArgs,
    /// Continue the run in this directory from its last finished iteration (its saved options
    /// are used: only --iterations and --threads may differ from them; other flags given must
    /// agree with the saved run's options). A run stopped in iteration 0 starts again.
    #[arg(long, value_name = "DIR", conflicts_with = "output")]
    pub resume: Option<PathBuf>,
    /// DAgger iterations after behaviour cloning (iteration 0) [default: 5].
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Training forests flown each iteration (seeds SEED, SEED+1, ...) [default: 8].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub train_forests: Option<u64>,
    /// Held-out forests each model is evaluated on (seeds SEED+1000000, ...; never trained on):
    /// they draw the learning curve and give the run's test figure but do not choose the
    /// delivered model, so fewer of them deliver the same model sooner (10: about 13 % less
    /// time) [default: 20].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub eval_forests: Option<u64>,
    /// Validation forests each model flies (seeds SEED+2000000, ...; never trained on, and
    /// apart from the held-out ones): the models within one standard error of the best success
    /// rate on them are tied (see --playoff-forests) and the delivered model, DIR/model, is
    /// one of them; 0 delivers the last iteration's model [default: 20].
    #[arg(long, value_parser = clap::value_parser!(u64).range(0..=100_000))]
    pub validation_forests: Option<u64>,
    /// When several iterations tie on the validation forests, each of their models flies this
    /// many more validation forests (the seeds after the validation ones) once the last
    /// iteration is done, and the one with the most successes over both is delivered; 0 takes
    /// the latest tied iteration. With the tied iterations (often 3-5 at the defaults) 40
    /// forests add about half to a run's time, and over five seeds they delivered no better
    /// models than the latest tied iteration (BENCHMARKS.md, "The playoff") [default: 0].
    #[arg(long, value_parser = clap::value_parser!(u64).range(0..=100_000))]
    pub playoff_forests: Option<u64>,
    /// The first forest seed [default: 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Randomise textures, light and trunk radii per forest.
    #[arg(long)]
    pub variation: bool,
    /// Keep every k-th visited frame for training (frames 1/15 s apart are near copies)
    /// [default: 3].
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub keep_every: Option<u64>,
    /// Keep every visited frame of the training flights as a PNG (about 3 GB for the defaults),
    /// for `sudav relabel` or to look at them. Without it each training session keeps its rows,
    /// labels and the features of its kept frames: all that --resume and `sudav train` need
    /// (about 0.35 GB). The guided loop (--pilot) always keeps them.
    #[arg(long, conflicts_with = "pilot")]
    pub keep_frames: bool,
    /// Nystroem landmarks per model (bounds the per-frame cost); 0 fits the exact model
    /// [default: 2000].
    #[arg(long)]
    pub landmarks: Option<usize>,
    /// Heading-hold gain per radian added to the model's command (0: the model learns the
    /// expert's whole command from the image alone) [default: 2.0].
    #[arg(long, value_parser = non_negative, allow_negative_numbers = true)]
    pub hold_gain: Option<f64>,
    /// Ridge lambda (0: choose it by leave-one-out, which favours too small a ridge on
    /// near-duplicate neighbouring frames) [default: 0.03; 0.01 with --oracle-fit parts].
    #[arg(long, value_parser = non_negative, allow_negative_numbers = true)]
    pub lambda: Option<f64>,
    /// Multiple of the median-heuristic kernel width gamma (below 1: a smoother model)
    /// [default: 0.25].
    #[arg(long, value_parser = positive)]
    pub gamma_scale: Option<f64>,
    /// Fly every model's avoidance prediction times this (above 1: it undoes part of the
    /// ridge's shrinkage of the large turns a trunk ahead needs; the heading hold is not
    /// scaled) [default: 1.6; 1 with --oracle-fit parts].
    #[arg(long, value_parser = positive, allow_negative_numbers = true)]
    pub avoid_gain: Option<f64>,
    /// Weigh each training frame `1 + W |label|` in the fit (scaled to mean 1): the large
    /// turns a trunk ahead needs count more than the small ones of open forest, where turning
    /// too much costs little (the unattended loop; not with --pilot) [default: 2 with the
    /// oracle's joint fit; 0, every frame alike, with --labeller person or --oracle-fit parts,
    /// where it was not measured].
    #[arg(long, value_name = "W", value_parser = non_negative, allow_negative_numbers = true)]
    pub turn_weight: Option<f64>,
    /// Who labels the visited frames: `oracle` (the expert's exact command; see --oracle-fit)
    /// or `person` (a scripted person at the relabel terminal: the visible expert's whole
    /// command plus noise, rounded to the keys' 0.1 steps, some frames skipped, typed through
    /// the relabel state machine; the model is then the joint fit of the labels at the frames'
    /// headings, as `sudav train --design joint` builds it) [default: oracle].
    #[arg(long, value_enum)]
    pub labeller: Option<LabellerArg>,
    /// How the oracle's labels make the policy when there is a heading hold: `joint` (its
    /// whole command fitted at the frames' headings, as a person's labels are) or `parts` (the
    /// visible expert's avoidance and how free the goal direction is, fitted apart: labels no
    /// person can give) [default: joint].
    #[arg(long, value_enum)]
    pub oracle_fit: Option<OracleFitArg>,
    /// How the delivered model is chosen among the iterations' models on the validation
    /// forests: `within-error` (the iterations whose success rate is within one standard error
    /// of the best are tied, one forest of 20 below the best is a tie, and the latest tied
    /// iteration wins unless --playoff-forests is given), `mean` (DIR/model flies the mean
    /// command of every tied iteration's model: an ensemble of up to all iterations, each
    /// member costing about half a millisecond a frame) or `best` (the best rate, ties to the
    /// longer mean distance, then the later iteration; Ross et al.'s rule read literally)
    /// [default: within-error].
    #[arg(long, value_enum)]
    pub choice: Option<ChoiceArg>,
    /// The scripted person's error before rounding: standard deviation, command units
    /// [default: 0.1].
    #[arg(long, value_name = "SD", value_parser = non_negative, requires = "labeller")]
    pub label_noise: Option<f64>,
    /// Fraction of frames the scripted person skips (leaves unlabelled) [default: 0.1].
    #[arg(long, value_name = "FRACTION", value_parser = non_negative, requires = "labeller")]
    pub label_skip: Option<f64>,
    /// Simulator settings as JSON (forest, vehicle, camera, expert; missing fields keep their
    /// defaults), e.g. `{"expert": {"margin_m": 0.4}}`.
    #[arg(long, value_name = "FILE")]
    pub sim_settings: Option<PathBuf>,
    /// Threads (default: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Output directory: sessions and models per iteration, report.json, learning-curve.svg,
    /// paths/ [default: dagger-out]. A run already there is an error (see --resume and
    /// --overwrite).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Remove the run already in the output directory and start over.
    #[arg(long, alias = "force", conflicts_with = "resume")]
    pub overwrite: bool,
    /// Print the report as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// A person guides the loop: they fly each training forest at iteration 0 (as `sudav
    /// record` does), then each iteration the model flies the training forests and the relabel
    /// terminal opens on every flight; the model is updated with their labels. `--resume DIR`
    /// continues at the step a kill interrupted (a relabelling at its first unlabelled frame).
    /// Defaults: --train-forests 2, --iterations 3.
    #[arg(
        long,
        value_enum,
        conflicts_with_all = [
            "labeller", "label_noise", "label_skip", "eval_forests", "validation_forests", "choice",
            "playoff_forests", "turn_weight", "json"
        ]
    )]
    pub pilot: Option<crate::cli::record::PilotKind>,
}

/// The labellers of `--labeller`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum LabellerArg {
    /// The oracle expert.
    Oracle,
    /// A scripted person.
    Person,
}

/// The designs of `--oracle-fit`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OracleFitArg {
    /// The expert's whole command, fitted jointly at the frames' headings.
    Joint,
    /// The visible expert's avoidance and gate, fitted apart.
    Parts,
}

impl From<OracleFitArg> for OracleFit {
    fn from(a: OracleFitArg) -> OracleFit {
        match a {
            OracleFitArg::Joint => OracleFit::Joint,
            OracleFitArg::Parts => OracleFit::Parts,
        }
    }
}

/// The rules of `--choice`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ChoiceArg {
    /// The latest iteration within one standard error of the best validation rate.
    WithinError,
    /// The best validation rate.
    Best,
    /// The mean command of the models of every iteration within one standard error of the
    /// best validation rate.
    Mean,
}

impl From<ChoiceArg> for Choice {
    fn from(a: ChoiceArg) -> Choice {
        match a {
            ChoiceArg::WithinError => Choice::WithinError,
            ChoiceArg::Best => Choice::Best,
            ChoiceArg::Mean => Choice::Mean,
        }
    }
}

/// A finite number >= 0 (clap value parser).
fn non_negative(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is not a finite number >= 0"))
    }
}

/// A finite number > 0 (clap value parser).
fn positive(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} is not a finite number > 0"))
    }
}

/// The options of the flags given, over `base` (the defaults, or a saved run's options).
fn options(args: &Args, base: &DaggerOptions) -> anyhow::Result<DaggerOptions> {
    let mut opts = base.clone();
    if let Some(n) = args.iterations {
        opts.iterations = n;
    }
    if let Some(n) = args.train_forests {
        opts.train_forests = usize::try_from(n)?;
    }
    if let Some(n) = args.eval_forests {
        opts.eval_forests = usize::try_from(n)?;
    }
    if let Some(n) = args.playoff_forests {
        opts.playoff_forests = usize::try_from(n)?;
    }
    if let Some(n) = args.validation_forests {
        opts.validation_forests = usize::try_from(n)?;
    }
    if let Some(s) = args.seed {
        opts.seed = s;
    }
    if let Some(k) = args.keep_every {
        opts.keep_every = usize::try_from(k)?;
    }
    if let Some(m) = args.landmarks {
        opts.landmarks = (m > 0).then_some(m);
    }
    if args.keep_frames {
        opts.keep_frames = true;
    }
    if let Some(g) = args.hold_gain {
        opts.hold = (g > 0.0).then_some(sudav::policy::HeadingHold::towards_zero(g));
    }
    if let Some(l) = args.lambda {
        opts.lambda = (l > 0.0).then_some(l);
    }
    if let Some(g) = args.gamma_scale {
        opts.gamma_scale = g;
    }
    if let Some(g) = args.avoid_gain {
        opts.avoid_gain = g;
    }
    if let Some(w) = args.turn_weight {
        opts.turn_weight = w;
    }
    match args.labeller {
        Some(LabellerArg::Oracle) => opts.labeller = Labeller::Oracle,
        Some(LabellerArg::Person) => {
            let base = match opts.labeller {
                Labeller::Person(p) => p,
                Labeller::Oracle => {
                    if args.lambda.is_none() {
                        opts.lambda = Some(dagger::JOINT_LAMBDA);
                    }
                    if args.avoid_gain.is_none() {
                        opts.avoid_gain = dagger::JOINT_AVOID_GAIN;
                    }
                    if args.turn_weight.is_none() {
                        opts.turn_weight = 0.0;
                    }
                    PersonLabeller::default()
                }
            };
            let p = PersonLabeller {
                noise_sd: args.label_noise.unwrap_or(base.noise_sd),
                skip_fraction: args.label_skip.unwrap_or(base.skip_fraction),
            };
            p.validate()?;
            opts.labeller = Labeller::Person(p);
        }
        None => {}
    }
    if let Some(choice) = args.choice {
        opts.choice = choice.into();
    }
    if opts.choice != Choice::WithinError && args.playoff_forests.is_some_and(|n| n > 0) {
        let rule = match opts.choice {
            Choice::Best => "--choice best has no ties to decide",
            _ => "--choice mean flies the tied models together",
        };
        bail!("--playoff-forests decides ties of --choice within-error: {rule} (drop one of them)");
    }
    if let Some(fit) = args.oracle_fit.map(OracleFit::from) {
        if let Labeller::Person(_) = opts.labeller {
            bail!(
                "--oracle-fit is how the oracle's labels are fitted: a person's labels are always \
                 fitted jointly (drop --oracle-fit, or use --labeller oracle)"
            );
        }
        if fit != opts.oracle_fit {
            opts.oracle_fit = fit;
            if args.lambda.is_none() {
                opts.lambda = Some(fit.default_lambda());
            }
            if args.avoid_gain.is_none() {
                opts.avoid_gain = fit.default_avoid_gain();
            }
            if args.turn_weight.is_none() {
                opts.turn_weight = fit.default_turn_weight();
            }
        }
    }
    opts.sim = sim_settings(args, opts.sim)?;
    if args.threads > 0 {
        opts.threads = args.threads;
    }
    Ok(opts)
}

/// The simulator settings of `--sim-settings` (else `base`), with `--variation`.
fn sim_settings(args: &Args, base: SimSettings) -> anyhow::Result<SimSettings> {
    let mut sim = match &args.sim_settings {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
            serde_json::from_str(&text)
                .with_context(|| format!("{}: not valid simulator settings", path.display()))?
        }
        None => base,
    };
    sim.variation |= args.variation;
    Ok(sim)
}

/// The flags given with --resume whose values differ from the saved run's, each as
/// `--flag: given X, the run has Y`.
fn differences(args: &Args, saved: &DaggerOptions) -> anyhow::Result<Vec<String>> {
    let asked = options(args, saved)?;
    let show = |v: serde_json::Value| v.to_string();
    let mut out = Vec::new();
    let mut check = |flag: &str, given: bool, a: serde_json::Value, b: serde_json::Value| {
        if given && a != b {
            out.push(format!(
                "{flag}: given {}, the run has {}",
                show(a),
                show(b)
            ));
        }
    };
    use serde_json::json;
    check(
        "--train-forests",
        args.train_forests.is_some(),
        json!(asked.train_forests),
        json!(saved.train_forests),
    );
    check(
        "--eval-forests",
        args.eval_forests.is_some(),
        json!(asked.eval_forests),
        json!(saved.eval_forests),
    );
    check(
        "--validation-forests",
        args.validation_forests.is_some(),
        json!(asked.validation_forests),
        json!(saved.validation_forests),
    );
    check(
        "--playoff-forests",
        args.playoff_forests.is_some(),
        json!(asked.playoff_forests),
        json!(saved.playoff_forests),
    );
    check(
        "--seed",
        args.seed.is_some(),
        json!(asked.seed),
        json!(saved.seed),
    );
    check(
        "--keep-every",
        args.keep_every.is_some(),
        json!(asked.keep_every),
        json!(saved.keep_every),
    );
    check(
        "--keep-frames",
        args.keep_frames,
        json!(asked.keep_frames),
        json!(saved.keep_frames),
    );
    let landmarks = |o: &DaggerOptions| json!(o.landmarks.unwrap_or(0));
    check(
        "--landmarks",
        args.landmarks.is_some(),
        landmarks(&asked),
        landmarks(saved),
    );
    let gain = |o: &DaggerOptions| json!(o.hold.map_or(0.0, |h| h.gain_per_rad));
    check(
        "--hold-gain",
        args.hold_gain.is_some(),
        gain(&asked),
        gain(saved),
    );
    let lambda = |o: &DaggerOptions| json!(o.lambda.unwrap_or(0.0));
    check(
        "--lambda",
        args.lambda.is_some(),
        lambda(&asked),
        lambda(saved),
    );
    check(
        "--gamma-scale",
        args.gamma_scale.is_some(),
        json!(asked.gamma_scale),
        json!(saved.gamma_scale),
    );
    check(
        "--avoid-gain",
        args.avoid_gain.is_some(),
        json!(asked.avoid_gain),
        json!(saved.avoid_gain),
    );
    check(
        "--turn-weight",
        args.turn_weight.is_some(),
        json!(asked.turn_weight),
        json!(saved.turn_weight),
    );
    check(
        "--labeller",
        args.labeller.is_some(),
        serde_json::to_value(asked.labeller)?,
        serde_json::to_value(saved.labeller)?,
    );
    check(
        "--oracle-fit",
        args.oracle_fit.is_some(),
        serde_json::to_value(asked.oracle_fit)?,
        serde_json::to_value(saved.oracle_fit)?,
    );
    check(
        "--choice",
        args.choice.is_some(),
        serde_json::to_value(asked.choice)?,
        serde_json::to_value(saved.choice)?,
    );
    check(
        "--variation",
        args.variation,
        json!(asked.sim.variation),
        json!(saved.sim.variation),
    );
    check(
        "--sim-settings",
        args.sim_settings.is_some(),
        serde_json::to_value(&asked.sim)?,
        serde_json::to_value(&saved.sim)?,
    );
    Ok(out)
}

/// Runs the loop and prints the per-iteration table (or the JSON report).
pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(kind) = args.pilot {
        return guided::run(&args, kind);
    }
    let saved = match &args.resume {
        Some(dir) => {
            let Some(saved) = dagger::saved_run(dir)? else {
                bail!(
                    "{} holds no DAgger run to resume (no options.json): start one with -o",
                    dir.display()
                );
            };
            let diffs = differences(&args, &saved.options)?;
            if !diffs.is_empty() {
                bail!(
                    "--resume {} keeps the run's options, but these flags differ from them: {} \
                     (drop them, or start a new run with -o)",
                    dir.display(),
                    diffs.join("; ")
                );
            }
            Some(saved)
        }
        None => None,
    };
    let base = saved
        .as_ref()
        .map_or_else(DaggerOptions::default, |s| s.options.clone());
    let opts = options(&args, &base)?;
    if args.threads > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(args.threads)
            .build_global()
            .ok();
    }
    let json = args.json;
    if args.resume.is_none() {
        let out = args.output.as_deref().unwrap_or(Path::new("dagger-out"));
        // Refused before the estimate, which is about a run that will not start.
        if dagger::holds_run(out) && !args.overwrite {
            bail!(
                "{} already holds a DAgger run: continue it with --resume {0} or start over \
                 with --overwrite",
                out.display()
            );
        }
        tell_disk_need(&opts, out)?;
    }
    if !json {
        outln!("{}", report::table_header());
    }
    // The loop's events cannot fail: a closed stdout is remembered and reported at the end.
    let mut closed: Option<anyhow::Error> = None;
    let mut bar = PhaseBar::default();
    let mut on_event = |event: Event| match event {
        Event::Phase { iteration, what } => {
            bar.clear();
            if !json {
                warnln!("[iteration {iteration}] {what}");
            }
        }
        Event::Progress { done, total, .. } => bar.progress(done, total),
        Event::Fitting {
            frames, expected_s, ..
        } => bar.fitting(frames, expected_s),
        Event::Iteration(row) => {
            bar.clear();
            if !json && closed.is_none() {
                if let Err(e) = out::stdout_line(format_args!("{}", report::table_row(row))) {
                    closed = Some(e);
                }
            }
        }
        Event::Playoff { iteration, playoff } => {
            bar.clear();
            if !json && closed.is_none() {
                if let Err(e) = out::stdout_line(format_args!(
                    "playoff: iteration {iteration} flies {:.0} of {} more validation forests \
                     ({:.0} %, mean {:.1} m)",
                    playoff.success_rate * playoff.forests as f64,
                    playoff.forests,
                    100.0 * playoff.success_rate,
                    playoff.mean_distance_m
                )) {
                    closed = Some(e);
                }
            }
        }
    };
    let (out, report) = match &args.resume {
        Some(dir) => (
            dir.clone(),
            dagger::resume(dir, args.iterations, &mut on_event),
        ),
        None => {
            let out = args
                .output
                .clone()
                .unwrap_or_else(|| PathBuf::from("dagger-out"));
            if args.overwrite {
                dagger::clear(&out)
                    .with_context(|| format!("clearing the run in {}", out.display()))?;
            }
            let report = dagger::run(&opts, &out, &mut on_event);
            (out, report)
        }
    };
    bar.clear();
    let report = report.with_context(|| format!("dagger run in {}", out.display()))?;
    if let Some(e) = closed {
        return Err(e);
    }
    let saved_report = saved.as_ref().and_then(|s| s.report.as_ref());
    let saved_rows = saved_report
        .map(|r| r.iterations.as_slice())
        .unwrap_or_default();
    let finished_before = saved_rows.len();
    // A resume that only finished the playoff changed rows without adding any; one that only
    // re-delivered, or flew the delivered ensemble, changed the choice.
    let nothing_done = args.resume.is_some()
        && finished_before > 0
        && report.iterations == saved_rows
        && saved_report.is_some_and(|r| r.chosen == report.chosen);
    if nothing_done && !json {
        outln!(
            "nothing to do: {} already holds iterations 0 to {} (--iterations {} asks for no more)",
            out.display(),
            finished_before - 1,
            opts.iterations
        );
        return Ok(());
    }
    if json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        if let Some(c) = &report.chosen {
            let what = match c.iterations().as_slice() {
                [one] => format!("iteration {one}'s model"),
                several => format!(
                    "the mean command of iterations {}'s models",
                    several
                        .iter()
                        .map(usize::to_string)
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            };
            outln!(
                "delivered: {}/model is {what} ({})",
                out.display(),
                c.reason
            );
            if let Some(h) = &c.held_out {
                outln!(
                    "the delivered model flew {:.0} % of the {} held-out forests (mean {:.1} m, {} collisions)",
                    100.0 * h.success_rate,
                    h.forests,
                    h.mean_distance_m,
                    h.collisions
                );
            }
        }
        outln!(
            "wrote {}/report.json, learning-curve.svg and paths/ ({:.0} s)",
            out.display(),
            report.total_seconds
        );
        if !opts.keep_frames {
            outln!(
                "the training sessions keep their rows, labels and features, not their frames \
                 (a run with --keep-frames keeps them, for relabel)"
            );
        }
    }
    Ok(())
}

/// The progress of the current phase on stderr: a bar with an ETA while forests are flown or
/// sessions reloaded, a spinner with the expected time while a model is fitted (drawn only
/// when stderr is a terminal).
#[derive(Default)]
struct PhaseBar(Option<indicatif::ProgressBar>);

impl PhaseBar {
    fn progress(&mut self, done: usize, total: usize) {
        let bar = self.0.get_or_insert_with(|| {
            let bar = indicatif::ProgressBar::new(total as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "  {bar:40} {pos}/{len} {elapsed} (eta {eta})",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            bar
        });
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    }

    fn fitting(&mut self, frames: usize, expected_s: Option<f64>) {
        self.clear();
        let bar = indicatif::ProgressBar::new_spinner();
        bar.set_style(
            indicatif::ProgressStyle::with_template("  {spinner} {msg} {elapsed}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        bar.set_message(match expected_s {
            Some(s) => format!("{frames} frames, about {s:.0} s:"),
            None => format!("{frames} frames:"),
        });
        bar.enable_steady_tick(std::time::Duration::from_millis(200));
        self.0 = Some(bar);
    }

    fn clear(&mut self) {
        if let Some(bar) = self.0.take() {
            bar.finish_and_clear();
        }
    }
}

/// Says on stderr what the run will write and warns when the disk holding `out` has less free.
fn tell_disk_need(opts: &DaggerOptions, out: &Path) -> anyhow::Result<()> {
    let need = dagger::disk_need(opts)?;
    if opts.keep_frames {
        warnln!(
            "this run writes about {} frames ({}) and its models ({}) into {}",
            need.frames,
            human_bytes(need.bytes),
            human_bytes(need.model_bytes),
            out.display()
        );
    } else {
        warnln!(
            "this run visits about {} frames and writes their features and labels ({}) and its \
             models ({}) into {} (--keep-frames would add {} of frames)",
            need.frames,
            human_bytes(need.bytes),
            human_bytes(need.model_bytes),
            out.display(),
            human_bytes(need.frame_bytes)
        );
    }
    // The nearest directory that exists: `out` may be made by the run.
    let existing = out.ancestors().find(|p| p.is_dir()).unwrap_or(out);
    let existing = if existing.as_os_str().is_empty() {
        Path::new(".")
    } else {
        existing
    };
    if let Ok(free) = fs4::available_space(existing) {
        if free < need.bytes + need.model_bytes {
            warnln!(
                "warning: only {} free on the disk of {}: the run stops when it fills (the \
                 iterations finished by then are kept, and --resume goes on)",
                human_bytes(free),
                existing.display()
            );
        }
    }
    Ok(())
}

/// Bytes in the largest unit that keeps a number of at least 1 (decimal units, as `df -H`).
fn human_bytes(bytes: u64) -> String {
    const UNITS: [&str; 4] = ["kB", "MB", "GB", "TB"];
    let mut value = bytes as f64;
    let mut unit = "B";
    for u in UNITS {
        if value < 1000.0 {
            break;
        }
        value /= 1000.0;
        unit = u;
    }
    if unit == "B" {
        format!("{bytes} B")
    } else {
        format!("{value:.1} {unit}")
    }
}

#[cfg(test)]
mod tests {
    use super::{human_bytes, options, Args};
    use clap::Parser;
    use sudav::app::dagger::DaggerOptions;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    /// The options of a new run given `flags`.
    fn new_run(flags: &[&str]) -> DaggerOptions {
        let cli = Cli::try_parse_from(["dagger", "--sim"].iter().chain(flags)).unwrap();
        options(&cli.args, &DaggerOptions::default()).unwrap()
    }

    #[test]
    fn the_turn_weight_defaults_to_2_for_the_oracles_joint_fit_only() {
        assert_eq!(new_run(&[]).turn_weight, 2.0);
        assert_eq!(new_run(&["--oracle-fit", "joint"]).turn_weight, 2.0);
        assert_eq!(new_run(&["--labeller", "person"]).turn_weight, 0.0);
        assert_eq!(new_run(&["--oracle-fit", "parts"]).turn_weight, 0.0);
        let given = ["--labeller", "person", "--turn-weight", "1.5"];
        assert_eq!(new_run(&given).turn_weight, 1.5);
        assert_eq!(
            new_run(&["--oracle-fit", "parts", "--turn-weight", "1"]).turn_weight,
            1.0
        );
    }

    #[test]
    fn bytes_are_shown_in_the_largest_unit_with_a_leading_digit() {
        assert_eq!(human_bytes(0), "0 B");
        assert_eq!(human_bytes(999), "999 B");
        assert_eq!(human_bytes(1000), "1.0 kB");
        assert_eq!(human_bytes(3_400_000_000), "3.4 GB");
        assert_eq!(human_bytes(12_345_678_901_234), "12.3 TB");
    }
}
