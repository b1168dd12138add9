//! `sudav relabel`: the expert's terminal. Frame by frame, or in slowed playback, the model's
//! yaw (the command it flew, with its heading hold at the session's headings) beside the
//! expert's; every saved label goes to `labels.csv` at once. `--expert` labels a simulator
//! session with the oracle expert instead, without a person.

mod view;

use super::keys::TerminalKeys;
use super::term::Terminal;
use crate::cli::out::{outln, warnln};
use anyhow::{bail, Context};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use sudav::app::headings::AsFlown;
use sudav::flight::Ending;
use sudav::image::GrayFrame;
use sudav::keys::KeySource;
use sudav::policy::{FlightPolicy, Joystick, ModelPolicy, PilotInput};
use sudav::relabel::{Outcome, RelabelState, DEFAULT_DISAGREEMENT, DEFAULT_FPS};
use sudav::session::{LabelWriter, Session};
use sudav::tui::HalfBlocks;
use view::Window;

/// Arguments of `sudav relabel`.
#[derive(clap::Args)]
pub struct Args {
    /// The session directory to label.
    ///
    /// Reading it stops with an error naming the file and line on: an unknown format version,
    /// malformed session.json or CSV headers, unparsable or non-finite numbers, a yaw or label
    /// outside [-1, 1], duplicate or missing frame numbers, a row whose PNG is missing, a label
    /// for a frame that does not exist. It warns and skips on: a torn last CSV line (a killed
    /// writer), PNGs without a flown.csv row, leftover .tmp files (docs/session-format.md).
    pub session: PathBuf,
    /// The model whose yaw is shown beside the expert's (and taken with `a`): the command it
    /// flew, with its heading hold at each frame's heading (the simulator's pose, or on a drone
    /// session the navdata psi less the first frame's).
    #[arg(long, value_name = "MODEL", required_unless_present = "expert")]
    pub model: Option<PathBuf>,
    /// Label every frame of a simulator session with the oracle expert, without a person
    /// (frames that already have an expert label are left alone, so a killed run resumes).
    #[arg(long)]
    pub expert: bool,
    /// Show the frame in an OpenCV window instead of the terminal (needs a display); the keys
    /// work in the window as in the terminal.
    #[arg(long)]
    pub window: bool,
    /// The playback rate, frames per second (space plays; `[` / `]` change it; 0.5 to 30).
    #[arg(long, default_value_t = DEFAULT_FPS, value_name = "FPS")]
    pub fps: f64,
    /// Label with a gamepad (gilrs) as well: the left stick is the expert's yaw (in playback,
    /// the label while no arrow is held), A or Start plays / pauses, Select quits.
    #[arg(long)]
    pub joystick: bool,
    /// `d` jumps to the next frame where the model's yaw and the label in force there differ
    /// by more than this.
    #[arg(long, default_value_t = DEFAULT_DISAGREEMENT, value_name = "YAW")]
    pub disagree: f32,
}

/// Labels a session.
pub fn run(args: Args) -> anyhow::Result<()> {
    let session = Session::open(&args.session)?;
    for w in &session.warnings {
        warnln!("warning: {w}");
    }
    if args.expert {
        return run_expert(&session);
    }
    session.require_frames("`sudav relabel` (which shows them)")?;
    let Some(model_dir) = &args.model else {
        bail!("give --model MODEL, or --expert")
    };
    if !(0.5..=30.0).contains(&args.fps) {
        bail!(
            "--fps {}: give a rate from 0.5 to 30 frames per second",
            args.fps
        );
    }
    if !args.disagree.is_finite() || args.disagree < 0.0 {
        bail!("--disagree {}: give a yaw difference >= 0", args.disagree);
    }
    let mut joystick = if args.joystick {
        Some(Joystick::open().context("--joystick: no gamepad to label with")?)
    } else {
        None
    };
    if !std::io::stdout().is_terminal() || !std::io::stdin().is_terminal() {
        bail!(
            "relabel needs a terminal (use --expert to label a simulator session without a person)"
        );
    }
    if args.window
        && std::env::var_os("DISPLAY").is_none()
        && std::env::var_os("WAYLAND_DISPLAY").is_none()
    {
        bail!("--window needs a display (DISPLAY is not set); leave it out to see frames in the terminal");
    }
    let model = FlightPolicy::load(model_dir)
        .with_context(|| format!("cannot load model {}", model_dir.display()))?;
    let ui = Ui {
        fps: args.fps,
        disagree: args.disagree,
        window: args.window,
    };
    let labelled = interactive(&session, model, &ui, joystick.as_mut())?;
    outln!(
        "{}: {} of {} frames labelled",
        args.session.display(),
        labelled,
        session.frame_count()
    );
    Ok(())
}

/// How the relabel terminal shows and plays the frames.
pub(crate) struct Ui {
    /// Playback rate, frames per second.
    pub fps: f64,
    /// `d` jumps to a disagreement larger than this.
    pub disagree: f32,
    /// Show the frame in an OpenCV window.
    pub window: bool,
}

/// The relabel terminal on `session` beside `model`'s commands as flown: labels are appended to
/// its labels.csv as they are given; returns the frames labelled when the person quits.
pub(crate) fn interactive(
    session: &Session,
    model: FlightPolicy,
    ui: &Ui,
    mut joystick: Option<&mut Joystick>,
) -> anyhow::Result<usize> {
    let mut as_flown = AsFlown::new(session, ModelPolicy::new(model)?)?;
    let n = session.frame_count();
    if n == 0 {
        bail!("{}: the session has no frames", session.dir().display());
    }
    let mut writer = LabelWriter::open(session.dir())?;
    let labels = session.labels().iter().map(|(&i, l)| (i, l.yaw)).collect();
    let mut state = RelabelState::new(n, labels)
        .with_crash(crash_frame(session))
        .with_fps(ui.fps)
        .with_disagreement(ui.disagree);
    let mut loaded: Option<(usize, GrayFrame)> = None;
    let mut blocks = HalfBlocks::new();
    let mut lines: Vec<String> = Vec::new();
    let mut shown: Vec<String> = Vec::new();
    let mut drawn = Instant::now();
    let window = if ui.window {
        Some(Window::open()?)
    } else {
        None
    };
    let mut term = Terminal::enter()?;
    let t0 = Instant::now();
    'run: loop {
        let now = t0.elapsed().as_secs_f64();
        let mut outcomes = state.tick(now);
        let pos = state.pos();
        let new_frame = loaded.as_ref().map(|(i, _)| *i) != Some(pos);
        if new_frame {
            loaded = Some((pos, session.load_frame(pos)?));
        }
        let Some((_, frame)) = &loaded else {
            bail!("frame {pos} is not loaded")
        };
        let m = as_flown.command(pos).ok();
        match &window {
            Some(w) if new_frame => w.show(frame)?,
            Some(w) => w.pump(),
            None => {}
        }
        let size = Terminal::size();
        let in_window = window.is_some();
        view::screen(
            &mut lines,
            &mut blocks,
            &state,
            session,
            frame,
            m,
            in_window,
            size,
        );
        // Playback loops every 10 ms: an unchanged screen is redrawn only every 200 ms.
        if lines != shown || drawn.elapsed() >= Duration::from_millis(200) {
            term.draw(&lines)?;
            std::mem::swap(&mut lines, &mut shown);
            drawn = Instant::now();
        }

        let wait = if state.playing() { 10 } else { 200 };
        let mut timeout = Duration::from_millis(wait);
        // Every pending key of the terminal and the --window view (a held arrow's auto-repeats
        // come in bursts), then the stick.
        while let Some(key) = TerminalKeys.next_key(timeout)? {
            timeout = Duration::ZERO;
            let now = t0.elapsed().as_secs_f64();
            let mut model = |i: usize| as_flown.command(i).ok();
            outcomes.extend(state.key_at(&key, now, &mut model));
        }
        if let Some(j) = joystick.as_deref_mut() {
            let now = t0.elapsed().as_secs_f64();
            while let Some(input) = j.poll() {
                match input {
                    PilotInput::SteerTo(v) => state.stick(v, now),
                    PilotInput::ToggleFlight if state.playing() => state.pause(),
                    PilotInput::ToggleFlight => state.play(now),
                    PilotInput::Quit => outcomes.push(Outcome::Quit),
                    PilotInput::SteerBy(_) | PilotInput::Centre => {}
                }
            }
        }
        for o in outcomes {
            match o {
                Outcome::Nothing => {}
                Outcome::Save { frame, yaw } => writer.append(frame, yaw, "human")?,
                Outcome::Quit => break 'run,
            }
        }
    }
    drop(term);
    writer.sync()?;
    Ok(state.labelled())
}

/// The frame where the flight crashed: the row marked `collided`, else the last frame of a
/// flight that ended in a collision (sessions written before the writer marked it).
fn crash_frame(session: &Session) -> Option<usize> {
    let flown = session.flown();
    flown.iter().position(|r| r.collided).or_else(|| {
        (session.meta.ending == Some(Ending::Collision))
            .then(|| flown.len().checked_sub(1))
            .flatten()
    })
}

/// `--expert`: the oracle expert labels every simulator frame from its pose.
fn run_expert(session: &Session) -> anyhow::Result<()> {
    let bar = if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(session.frame_count() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    let r = sudav::app::relabel::run(session, &mut |_| bar.inc(1))?;
    bar.finish_and_clear();
    outln!(
        "{}: the expert labelled {} frames ({} in the session)",
        session.dir().display(),
        r.added,
        r.frames
    );
    Ok(())
}
