//! `sudav relabel`: the expert's terminal. Frame by frame, the model's yaw beside the expert's;
//! every saved label goes to `labels.csv` at once. `--expert` labels a simulator session with
//! the oracle expert instead, without a person.

use super::keys::key_event;
use super::term::Terminal;
use crate::cli::out::{outln, warnln};
use anyhow::{bail, Context};
use crossterm::event::{self, Event};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Duration;
use sudav::image::GrayFrame;
use sudav::policy::{ComposedPolicy, ModelPolicy};
use sudav::relabel::{Entry, Outcome, RelabelState};
use sudav::session::{LabelWriter, Session};
use sudav::tui::{clip, fit_size, yaw_bar, HalfBlocks};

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
    /// The model whose yaw is shown beside the expert's (and taken with `a`).
    #[arg(long, value_name = "MODEL", required_unless_present = "expert")]
    pub model: Option<PathBuf>,
    /// Label every frame of a simulator session with the oracle expert, without a person
    /// (frames that already have an expert label are left alone, so a killed run resumes).
    #[arg(long)]
    pub expert: bool,
    /// Show the frame in an OpenCV window instead of the terminal (needs a display); the keys
    /// are still read in the terminal.
    #[arg(long)]
    pub window: bool,
}

const KEYS_SHORT: &str = "\u{2190}/\u{2192} \u{b1}0.1 (shift \u{b1}0.5)  0-9 type  Enter save  a accept model  s skip  \u{232b} back  j N jump  q quit  ? keys";
const KEYS_LONG: [&str; 9] = [
    "left / right    expert's yaw -0.1 / +0.1 (with shift -0.5 / +0.5)",
    "0-9 - .         type a value, Enter saves it (Esc cancels)",
    "Enter           save the expert's yaw for this frame and go on",
    "a               accept the model's yaw as the label and go on",
    "s               skip this frame (no label)",
    "Backspace       back one frame",
    "j N Enter       jump to frame N",
    "q               quit (every label is already saved)",
    "?               hide this help",
];

/// Labels a session.
pub fn run(args: Args) -> anyhow::Result<()> {
    let session = Session::open(&args.session)?;
    for w in &session.warnings {
        warnln!("warning: {w}");
    }
    if args.expert {
        return run_expert(&session);
    }
    let Some(model_dir) = &args.model else {
        bail!("give --model MODEL, or --expert")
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
    let model = ComposedPolicy::load(model_dir)
        .with_context(|| format!("cannot load model {}", model_dir.display()))?;
    let mut policy = ModelPolicy::new(model)?;
    let n = session.frame_count();
    if n == 0 {
        bail!("{}: the session has no frames", args.session.display());
    }
    let mut writer = LabelWriter::open(session.dir())?;
    let labels = session.labels().iter().map(|(&i, l)| (i, l.yaw)).collect();
    let mut state = RelabelState::new(n, labels);
    let mut model_yaw: Vec<Option<Option<f32>>> = vec![None; n];
    let mut loaded: Option<(usize, GrayFrame)> = None;
    let mut blocks = HalfBlocks::new();
    let mut lines: Vec<String> = Vec::new();
    let window = if args.window {
        Some(Window::open()?)
    } else {
        None
    };
    let mut term = Terminal::enter()?;
    loop {
        let pos = state.pos();
        if loaded.as_ref().map(|(i, _)| *i) != Some(pos) {
            loaded = Some((pos, session.load_frame(pos)?));
        }
        let frame = match &loaded {
            Some((_, f)) => f,
            None => bail!("frame {pos} is not loaded"),
        };
        let m = match model_yaw[pos] {
            Some(v) => v,
            None => {
                // The command the model flew: with its heading hold where the session knows
                // the heading (simulator sessions).
                let heading = session
                    .flown()
                    .get(pos)
                    .and_then(|r| r.pose)
                    .map(|p| p.heading_rad);
                let v = policy.command_of(frame, heading).ok();
                model_yaw[pos] = Some(v);
                v
            }
        };
        let (cols, rows) = Terminal::size();
        lines.clear();
        if let Some(w) = &window {
            w.show(frame)?;
        } else {
            let reserve = if state.help() { 6 + KEYS_LONG.len() } else { 6 };
            let (fc, fr) = fit_size(
                frame.width,
                frame.height,
                cols,
                rows.saturating_sub(reserve),
            );
            lines.extend(blocks.render(frame, fc, fr).iter().cloned());
        }
        let bar = cols.saturating_sub(40).clamp(3, 61);
        lines.push(clip(&yaw_bar("model ", m, bar), cols));
        let mut expert_line = yaw_bar("expert", Some(state.expert()), bar);
        match state.entry() {
            Entry::Value(t) => expert_line.push_str(&format!("  typing: {t}_")),
            Entry::Jump(t) => expert_line.push_str(&format!("  jump to: {t}_")),
            Entry::None => {}
        }
        lines.push(clip(&expert_line, cols));
        let row = &session.flown()[pos];
        let saved = state
            .label(pos)
            .map_or("none".to_string(), |y| format!("{y:+.2}"));
        lines.push(clip(
            &format!(
                "frame {pos}/{}  progress {:.0}%  labelled {}/{n}  flown {:+.2}  label {saved}",
                n - 1,
                100.0 * (pos + 1) as f64 / n as f64,
                state.labelled(),
                row.yaw_flown
            ),
            cols,
        ));
        lines.push(clip(state.message(), cols));
        if state.help() {
            lines.extend(KEYS_LONG.iter().map(|l| clip(l, cols)));
        } else {
            lines.push(clip(KEYS_SHORT, cols));
        }
        term.draw(&lines)?;

        if !event::poll(Duration::from_millis(200))? {
            if let Some(w) = &window {
                w.pump();
            }
            continue;
        }
        let Event::Key(key) = event::read()? else {
            continue;
        };
        match state.key(&key_event(&key), m) {
            Outcome::Nothing => {}
            Outcome::Save { frame, yaw } => writer.append(frame, yaw, "human")?,
            Outcome::Quit => break,
        }
    }
    drop(term);
    writer.sync()?;
    outln!(
        "{}: {} of {n} frames labelled",
        args.session.display(),
        state.labelled()
    );
    Ok(())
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

/// An OpenCV window showing the frame (`--window`).
struct Window;

const WINDOW: &str = "sudav relabel";

impl Window {
    fn open() -> anyhow::Result<Window> {
        opencv::highgui::named_window(WINDOW, opencv::highgui::WINDOW_AUTOSIZE)?;
        Ok(Window)
    }

    fn show(&self, frame: &GrayFrame) -> anyhow::Result<()> {
        let mat = opencv::core::Mat::new_rows_cols_with_data(
            frame.height as i32,
            frame.width as i32,
            &frame.data,
        )?;
        opencv::highgui::imshow(WINDOW, &mat)?;
        self.pump();
        Ok(())
    }

    fn pump(&self) {
        let _ = opencv::highgui::wait_key(1);
    }
}

impl Drop for Window {
    fn drop(&mut self) {
        let _ = opencv::highgui::destroy_window(WINDOW);
    }
}
