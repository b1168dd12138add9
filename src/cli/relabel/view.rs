//! What `sudav relabel` draws: the frame (half-blocks or an OpenCV window), the model's and the
//! expert's bars, the status lines, the label strip and the keys.

use sudav::image::GrayFrame;
use sudav::relabel::{Entry, RelabelState};
use sudav::session::Session;
use sudav::tui::{clip, fit_size, label_strip, yaw_bar_lr, HalfBlocks};

pub const KEYS_SHORT: &str = "\u{2190}/\u{2192} \u{b1}0.1 (shift \u{b1}0.5)  0-9 type  Enter save  a accept model  s skip  \u{232b} back  j N jump  space play  m/A/K range  c u d jump  q quit  ? keys";
pub const KEYS_LONG: [&str; 20] = [
    "left / right    expert's yaw -0.1 / +0.1 (with shift -0.5 / +0.5)",
    "0-9 - .         type a value, Enter saves it (Esc cancels)",
    "Enter           save the expert's yaw for this frame and go on",
    "a               accept the model's yaw as the label and go on",
    "s               skip this frame (no label)",
    "Backspace       back one frame (playing: pause and step back)",
    "j N Enter       jump to frame N",
    "space / p       play the frames at the playback rate, or pause; each frame gets the value",
    "                held when it is left: a held arrow -turn / +turn (shift: full), else the",
    "                joystick's stick, else 0 (straight on); the frame keys wait while it plays",
    "up / down       turn of a held arrow in playback +0.1 / -0.1",
    "[ / ]           playback slower / faster (1 2 3 5 8 10 15 20 30 fps)",
    "r               replay the last 2 s of playback (relabelling them)",
    "m               mark this frame as the start of a range (again: clear the mark)",
    "A / K           label every frame from the mark to here: A the model's yaw, K the expert's",
    "c               jump to the crash frame",
    "u               jump to the next unlabelled frame",
    "d               jump to the next frame where the model and the label differ by more than --disagree",
    "q               quit (every label is already saved)",
    "?               hide this help",
];

/// Fills `lines` with the screen for the state at `frame` (the frame itself unless `window`).
#[allow(clippy::too_many_arguments)]
pub fn screen(
    lines: &mut Vec<String>,
    blocks: &mut HalfBlocks,
    state: &RelabelState,
    session: &Session,
    frame: &GrayFrame,
    model: Option<f32>,
    in_window: bool,
    (cols, rows): (usize, usize),
) {
    lines.clear();
    let n = state.frames();
    let pos = state.pos();
    if !in_window {
        let reserve = if state.help() { 8 + KEYS_LONG.len() } else { 8 };
        let (fc, fr) = fit_size(
            frame.width,
            frame.height,
            cols,
            rows.saturating_sub(reserve),
        );
        lines.extend(blocks.render(frame, fc, fr).iter().cloned());
    }
    let bar = cols.saturating_sub(42).clamp(3, 61);
    lines.push(clip(&yaw_bar_lr("model ", model, bar), cols));
    let mut expert_line = yaw_bar_lr("expert", Some(state.expert()), bar);
    match state.entry() {
        Entry::Value(t) => expert_line.push_str(&format!("  typing: {t}_")),
        Entry::Jump(t) => expert_line.push_str(&format!("  jump to: {t}_")),
        Entry::None => {}
    }
    lines.push(clip(&expert_line, cols));
    let saved = state
        .label(pos)
        .map_or("none".to_string(), |y| format!("{y:+.2}"));
    let flown = session.flown().get(pos).map_or(0.0, |r| r.yaw_flown);
    lines.push(clip(
        &format!(
            "frame {pos}/{}  progress {:.0}%  labelled {}/{n}  flown {flown:+.2}  label {saved}",
            n.saturating_sub(1),
            100.0 * (pos + 1) as f64 / n.max(1) as f64,
            state.labelled(),
        ),
        cols,
    ));
    let play = if state.playing() {
        format!("playing {} fps", fps(state.fps()))
    } else {
        format!("paused (space plays at {} fps)", fps(state.fps()))
    };
    let mark = state
        .mark()
        .map_or(String::new(), |m| format!("  mark {m}"));
    let crash = state
        .crash()
        .map_or("  no crash".to_string(), |c| format!("  crash at {c}"));
    lines.push(clip(
        &format!("{play}  turn \u{b1}{:.1}{mark}{crash}", state.turn()),
        cols,
    ));
    let strip = label_strip(
        n,
        cols.saturating_sub(9),
        |i| state.label(i).is_some(),
        pos,
        state.mark(),
        state.crash(),
    );
    lines.push(clip(&format!("labels [{strip}]"), cols));
    lines.push(clip(state.message(), cols));
    if state.help() {
        lines.extend(KEYS_LONG.iter().map(|l| clip(l, cols)));
    } else {
        lines.push(clip(KEYS_SHORT, cols));
    }
}

fn fps(v: f64) -> String {
    if v.fract() == 0.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.1}")
    }
}

/// An OpenCV window showing the frame (`--window`), drawn on the calling thread: only for a
/// process that opens no other window (Qt serves windows on the first thread that opened one;
/// the guided loop's relabelling, which follows flights with windows, stays in the terminal).
pub struct Window;

const WINDOW: &str = "sudav relabel";

impl Window {
    /// Opens the window.
    pub fn open() -> anyhow::Result<Window> {
        opencv::highgui::named_window(WINDOW, opencv::highgui::WINDOW_AUTOSIZE)?;
        Ok(Window)
    }

    /// Shows `frame`.
    pub fn show(&self, frame: &GrayFrame) -> anyhow::Result<()> {
        let mat = opencv::core::Mat::new_rows_cols_with_data(
            frame.height as i32,
            frame.width as i32,
            &frame.data,
        )?;
        opencv::highgui::imshow(WINDOW, &mat)?;
        self.pump();
        Ok(())
    }

    /// Lets the window redraw and keeps a key pressed in it for the relabel loop.
    pub fn pump(&self) {
        crate::cli::keys::pump_window();
    }
}

impl Drop for Window {
    fn drop(&mut self) {
        let _ = opencv::highgui::destroy_window(WINDOW);
    }
}
