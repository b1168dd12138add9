//! The live view of a flight (`fly --drone`, `fly --sim --view`, `record --drone`): the camera
//! in half-blocks on the terminal's alternate screen (or in an OpenCV window with `--window`),
//! the yaw bar, the flight's line and the drone's (control state, battery, altitude, frame
//! rate, navdata and video age). A [`Screen`] draws on its own thread: the control loop only
//! copies the frame into a reused buffer (skipping it while the drawer takes the previous one),
//! so a slow terminal never holds a command back. Every `--window` view is drawn by one thread
//! that lives as long as the process: Qt (Debian's OpenCV GUI) binds itself to the first thread
//! that opens a window, and a window opened later from another thread blocks forever.

use crate::cli::keys::TerminalKeys;
use crate::cli::term::Terminal;
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;
use sudav::app::drone_flight::{WatchStatus, Watcher};
use sudav::flight::{Observation, SimPose};
use sudav::image::GrayFrame;
use sudav::keys::KeySource;
use sudav::policy::{key_input, PilotInput};
use sudav::stop::{StopHandle, StopReason};
use sudav::tui::{clip, drone_status_line, fit_size, yaw_bar, HalfBlocks};

/// The help line of a model flying the drone.
pub const DRONE_HELP: &str = "q or Esc lands, ! cuts the motors";

/// What the view shows beside the frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct Panel {
    /// The flight's state: `FORWARD`, `HOVERING ...`, `FLYING`.
    pub mode: &'static str,
    /// Who steers (`model`, `keyboard`, `joystick`).
    pub pilot: &'static str,
    /// The frame's time, seconds.
    pub t_s: f64,
    /// The simulator's pose.
    pub pose: Option<SimPose>,
    /// The yaw, the loop's frame rate and the drone's state.
    pub status: WatchStatus,
}

/// The flight's line: `FORWARD  frame 120  t 8.0 s  pilot model` (with the simulator's
/// position when there is one).
pub fn flight_line(p: &Panel) -> String {
    let pos = p.pose.map_or(String::new(), |q| {
        format!("  x {:.1} m  y {:.1} m", q.x_m, q.y_m)
    });
    format!(
        "{}  frame {}  t {:.1} s{pos}  pilot {}",
        p.mode, p.status.frames, p.t_s, p.pilot
    )
}

/// The second status line: the drone's, or the simulator's frame rate.
fn second_line(p: &Panel) -> String {
    match &p.status.drone {
        Some(g) => drone_status_line(g, p.status.fps),
        None => match p.status.fps {
            Some(f) => format!("simulator  {f:.1} fps"),
            None => "simulator  -- fps".into(),
        },
    }
}

/// The frame and panel handed from the control loop to the drawer.
struct Slot {
    frame: GrayFrame,
    panel: Panel,
    fresh: bool,
    quit: bool,
    /// The drawer has ended (and given the terminal back).
    done: bool,
    error: Option<String>,
}

impl Default for Slot {
    fn default() -> Self {
        Slot {
            frame: GrayFrame::new(0, 0),
            panel: Panel::default(),
            fresh: false,
            quit: false,
            done: false,
            error: None,
        }
    }
}

struct Mailbox {
    slot: Mutex<Slot>,
    ready: Condvar,
}

/// Where the drawer draws.
enum Output {
    Terminal(Terminal),
    Window,
}

/// A view drawn on its own thread; dropping it ends the view (the terminal is given back).
pub struct Screen {
    mailbox: Arc<Mailbox>,
    thread: Option<JoinHandle<()>>,
}

/// How long dropping a [`Screen`] waits for its drawer to finish.
const STOP_WAIT: std::time::Duration = std::time::Duration::from_secs(1);

/// How long opening a [`Screen`] waits for its drawer to open the terminal or the window.
const OPEN_WAIT: std::time::Duration = std::time::Duration::from_secs(10);

/// The title of the `--window` view.
const WINDOW: &str = "sudav flight";

impl Screen {
    /// Takes over the terminal (raw mode, alternate screen) and draws there; `help` is the last
    /// line.
    pub fn terminal(help: &'static str) -> sudav::Result<Screen> {
        let term = Terminal::enter()
            .map_err(|e| sudav::Error::Terminal(format!("cannot take over the terminal: {e}")))?;
        Self::start(Output::Terminal(term), help)
    }

    /// Opens an OpenCV window and draws there (the terminal keeps its progress lines and keys).
    pub fn window() -> sudav::Result<Screen> {
        // Without a display OpenCV's GUI backend aborts the process: refuse first.
        let set = |v: &str| std::env::var_os(v).is_some_and(|s| !s.is_empty());
        if cfg!(target_os = "linux")
            && !(set("DISPLAY") || set("WAYLAND_DISPLAY") || set("QT_QPA_PLATFORM"))
        {
            return Err(sudav::Error::Terminal(
                "--window needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set)".into(),
            ));
        }
        Self::start(Output::Window, "")
    }

    /// Makes a screen each time it is called: an OpenCV window with `window` (the first one
    /// opened now, so that a missing display fails on the ground, not in the air), else the
    /// terminal with `help` as the last line.
    pub fn opener(
        window: bool,
        help: &'static str,
    ) -> anyhow::Result<impl FnMut() -> sudav::Result<Screen>> {
        let mut opened = if window {
            Some(anyhow::Context::context(Screen::window(), "--window")?)
        } else {
            None
        };
        Ok(move || match opened.take() {
            Some(s) => Ok(s),
            None if window => Screen::window(),
            None => Screen::terminal(help),
        })
    }

    fn start(output: Output, help: &'static str) -> sudav::Result<Screen> {
        let mailbox = Arc::new(Mailbox {
            slot: Mutex::new(Slot::default()),
            ready: Condvar::new(),
        });
        let (opened_tx, opened_rx) = std::sync::mpsc::channel();
        let mb = Arc::clone(&mailbox);
        let thread = match output {
            Output::Window => {
                gui_thread()?
                    .send(WindowJob {
                        mailbox: mb,
                        opened: opened_tx,
                    })
                    .map_err(|_| sudav::Error::Terminal("the window thread ended".into()))?;
                None
            }
            Output::Terminal(_) => Some(
                std::thread::Builder::new()
                    .name("flight-view".into())
                    .spawn(move || draw_loop(&mb, output, help, &opened_tx))
                    .map_err(|e| {
                        sudav::Error::Terminal(format!("cannot start the view thread: {e}"))
                    })?,
            ),
        };
        let mut screen = Screen { mailbox, thread };
        // A window thread still stuck on an earlier view must not hold up this one for ever.
        match opened_rx.recv_timeout(OPEN_WAIT) {
            Ok(Ok(())) => Ok(screen),
            Ok(Err(e)) => {
                screen.stop();
                Err(sudav::Error::Terminal(e))
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                screen.stop();
                Err(sudav::Error::Terminal(format!(
                    "the view did not open within {} s",
                    OPEN_WAIT.as_secs()
                )))
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                screen.stop();
                Err(sudav::Error::Terminal("the view thread ended".into()))
            }
        }
    }

    /// Hands `obs` and `panel` to the drawer unless it is busy taking the previous frame; an
    /// error when drawing failed (the terminal is gone).
    pub fn post(&mut self, obs: &Observation, panel: &Panel) -> sudav::Result<()> {
        let Ok(mut slot) = self.mailbox.slot.try_lock() else {
            return Ok(());
        };
        if let Some(e) = slot.error.take() {
            return Err(sudav::Error::Terminal(e));
        }
        let f = &mut slot.frame;
        f.width = obs.frame.width;
        f.height = obs.frame.height;
        f.data.clear();
        f.data.extend_from_slice(&obs.frame.data);
        slot.panel = *panel;
        slot.fresh = true;
        drop(slot);
        self.mailbox.ready.notify_all();
        Ok(())
    }

    /// Ends the drawer and waits up to [`STOP_WAIT`] for it to give the terminal back (or close
    /// the window); a drawer stuck on a stalled terminal is left behind rather than holding up
    /// the landing.
    fn stop(&mut self) {
        let thread = self.thread.take();
        let deadline = std::time::Instant::now() + STOP_WAIT;
        let mut slot = lock(&self.mailbox);
        slot.quit = true;
        self.mailbox.ready.notify_all();
        while !slot.done {
            let now = std::time::Instant::now();
            if now >= deadline {
                return;
            }
            slot = self
                .mailbox
                .ready
                .wait_timeout(slot, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        drop(slot);
        if let Some(thread) = thread {
            let _ = thread.join();
        }
    }
}

/// One `--window` view for the window thread to draw until its mailbox says quit.
struct WindowJob {
    mailbox: Arc<Mailbox>,
    opened: std::sync::mpsc::Sender<Result<(), String>>,
}

/// The window thread's queue (started on first use).
static WINDOW_THREAD: Mutex<Option<std::sync::mpsc::Sender<WindowJob>>> = Mutex::new(None);

/// The queue of the thread that makes every OpenCV window call, started if it is not running.
fn gui_thread() -> sudav::Result<std::sync::mpsc::Sender<WindowJob>> {
    let mut gui = WINDOW_THREAD.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(tx) = gui.as_ref() {
        return Ok(tx.clone());
    }
    let (tx, rx) = std::sync::mpsc::channel::<WindowJob>();
    std::thread::Builder::new()
        .name("window".into())
        .spawn(move || {
            for job in rx {
                draw_loop(&job.mailbox, Output::Window, "", &job.opened);
            }
        })
        .map_err(|e| sudav::Error::Terminal(format!("cannot start the window thread: {e}")))?;
    *gui = Some(tx.clone());
    Ok(tx)
}

impl Drop for Screen {
    fn drop(&mut self) {
        self.stop();
    }
}

fn lock(mb: &Mailbox) -> std::sync::MutexGuard<'_, Slot> {
    mb.slot.lock().unwrap_or_else(|e| e.into_inner())
}

/// The drawer: waits for a fresh frame, takes it (swapping buffers), draws it.
fn draw_loop(
    mb: &Mailbox,
    output: Output,
    help: &'static str,
    opened: &std::sync::mpsc::Sender<Result<(), String>>,
) {
    let mut window = None;
    let mut term = None;
    match output {
        Output::Terminal(t) => term = Some(t),
        Output::Window => {
            match opencv::highgui::named_window(WINDOW, opencv::highgui::WINDOW_AUTOSIZE) {
                Ok(()) => window = Some(WindowCanvas::default()),
                Err(e) => {
                    lock(mb).done = true;
                    let _ = opened.send(Err(format!("cannot open a window (--window): {e}")));
                    return;
                }
            }
        }
    }
    let _ = opened.send(Ok(()));
    let mut frame = GrayFrame::new(0, 0);
    let mut blocks = HalfBlocks::new();
    let mut lines: Vec<String> = Vec::new();
    loop {
        let panel = {
            let mut slot = lock(mb);
            while !slot.fresh && !slot.quit {
                let (next, _) = mb
                    .ready
                    .wait_timeout(slot, std::time::Duration::from_millis(100))
                    .unwrap_or_else(|e| e.into_inner());
                slot = next;
                if window.is_some() && !slot.fresh {
                    // Keep the window responsive (and its keys read) before the first frame:
                    // take-off, hover.
                    crate::cli::keys::pump_window();
                }
            }
            if slot.quit {
                break;
            }
            std::mem::swap(&mut frame, &mut slot.frame);
            slot.fresh = false;
            slot.panel
        };
        let drawn = if let Some(t) = &mut term {
            terminal_lines(&frame, &panel, help, &mut blocks, &mut lines);
            t.draw(&lines).map_err(|e| format!("terminal output: {e}"))
        } else if let Some(w) = &mut window {
            w.show(&frame, &panel)
                .map_err(|e| format!("window output: {e}"))
        } else {
            Ok(())
        };
        if let Err(e) = drawn {
            lock(mb).error = Some(e);
            break;
        }
    }
    if window.is_some() {
        let _ = opencv::highgui::destroy_window(WINDOW);
        // Lets Qt take the window off the screen now, not at the next view.
        crate::cli::keys::pump_window();
    }
    // The alternate screen is left before the screen's owner goes on.
    drop(term);
    lock(mb).done = true;
    mb.ready.notify_all();
}

/// The screen's lines: the camera, the yaw bar, the flight's line, the drone's, the help.
fn terminal_lines(
    frame: &GrayFrame,
    p: &Panel,
    help: &str,
    blocks: &mut HalfBlocks,
    lines: &mut Vec<String>,
) {
    let (cols, rows) = Terminal::size();
    let (fc, fr) = fit_size(frame.width, frame.height, cols, rows.saturating_sub(5));
    let camera = blocks.render(frame, fc, fr);
    lines.resize_with(camera.len(), String::new);
    for (line, row) in lines.iter_mut().zip(camera) {
        line.clear();
        line.push_str(row);
    }
    let bar = fc.max(21).min(cols.saturating_sub(14)).max(3);
    lines.push(clip(&yaw_bar("yaw", Some(p.status.yaw), bar), cols));
    lines.push(clip(&flight_line(p), cols));
    lines.push(clip(&second_line(p), cols));
    if !help.is_empty() {
        lines.push(clip(help, cols));
    }
}

/// The `--window` view: the frame at twice its size over a band with the status lines.
#[derive(Default)]
struct WindowCanvas {
    scaled: opencv::core::Mat,
    band: opencv::core::Mat,
    canvas: opencv::core::Mat,
}

impl WindowCanvas {
    fn show(&mut self, frame: &GrayFrame, p: &Panel) -> opencv::Result<()> {
        use opencv::core::{Mat, Point, Scalar, Size, CV_8UC1};
        use opencv::imgproc;
        if frame.width == 0 || frame.height == 0 {
            return Ok(());
        }
        let (w, h) = (frame.width as i32 * 2, frame.height as i32 * 2);
        let src =
            Mat::new_rows_cols_with_data(frame.height as i32, frame.width as i32, &frame.data)?;
        imgproc::resize(
            &src,
            &mut self.scaled,
            Size::new(w, h),
            0.0,
            0.0,
            imgproc::INTER_NEAREST,
        )?;
        self.band = Mat::new_rows_cols_with_default(70, w, CV_8UC1, Scalar::all(0.0))?;
        let texts = [
            yaw_bar("yaw", Some(p.status.yaw), 31),
            flight_line(p),
            second_line(p),
        ];
        for (i, t) in texts.iter().enumerate() {
            imgproc::put_text(
                &mut self.band,
                t,
                Point::new(6, 18 + 22 * i as i32),
                imgproc::FONT_HERSHEY_SIMPLEX,
                0.45,
                Scalar::all(255.0),
                1,
                imgproc::LINE_8,
                false,
            )?;
        }
        opencv::core::vconcat2(&self.scaled, &self.band, &mut self.canvas)?;
        opencv::highgui::imshow(WINDOW, &self.canvas)?;
        crate::cli::keys::pump_window();
        Ok(())
    }
}

/// A model's flight as a [`Watcher`]: each view posted to a [`Screen`].
pub struct ModelView {
    /// The screen.
    pub screen: Screen,
}

impl Watcher for ModelView {
    fn show(&mut self, obs: &Observation, status: &WatchStatus) -> sudav::Result<()> {
        let mode = match (status.drone.is_some(), status.forward) {
            (false, _) => "FLYING",
            (true, true) => "FORWARD",
            (true, false) => "HOVERING",
        };
        let panel = Panel {
            mode,
            pilot: "model",
            t_s: obs.t_s,
            pose: obs.pose,
            status: *status,
        };
        self.screen.post(obs, &panel)
    }
}

/// The help line of `fly --sim --view`.
pub const SIM_HELP: &str = "q or Esc ends the flight";

/// A model flying the simulator as a [`Watcher`]: each view posted to a [`Screen`]; q, Esc
/// or Ctrl-C (read from the terminal, in raw mode, at each view) request `stop`.
pub struct SimView {
    /// The screen.
    pub screen: Screen,
    /// Ends the flight (see `sudav::sim::fly_until`).
    pub stop: StopHandle,
}

impl Watcher for SimView {
    fn show(&mut self, obs: &Observation, status: &WatchStatus) -> sudav::Result<()> {
        while let Some(key) = TerminalKeys.next_key(Duration::ZERO)? {
            if key_input(&key) == Some(PilotInput::Quit) {
                self.stop.request(StopReason::Quit);
            }
        }
        let panel = Panel {
            mode: "FLYING",
            pilot: "model",
            t_s: obs.t_s,
            pose: obs.pose,
            status: *status,
        };
        self.screen.post(obs, &panel)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sudav::drone::client::Glance;

    #[test]
    fn the_panel_lines_of_a_drone_and_of_the_simulator() {
        let mut p = Panel {
            mode: "FORWARD",
            pilot: "model",
            t_s: 8.04,
            pose: None,
            status: WatchStatus {
                yaw: -0.5,
                forward: true,
                frames: 120,
                fps: Some(15.0),
                drone: Some(Glance {
                    ctrl_state: Some("FLYING"),
                    battery_percent: Some(80),
                    altitude_m: Some(1.0),
                    ..Glance::default()
                }),
            },
        };
        assert_eq!(flight_line(&p), "FORWARD  frame 120  t 8.0 s  pilot model");
        assert_eq!(
            second_line(&p),
            "FLYING  battery 80 %  altitude 1.00 m  15.0 fps  navdata -- s  video -- s"
        );
        p.status.drone = None;
        p.pose = Some(SimPose {
            x_m: 12.34,
            y_m: -0.5,
            heading_rad: 0.0,
        });
        assert_eq!(
            flight_line(&p),
            "FORWARD  frame 120  t 8.0 s  x 12.3 m  y -0.5 m  pilot model"
        );
        assert_eq!(second_line(&p), "simulator  15.0 fps");
    }
}
