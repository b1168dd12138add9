//! `--window` on a real X display (Xvfb, keys typed by xdotool through the XTEST extension, as
//! a person's keyboard would): a key pressed in the OpenCV window of `fly --drone` reaches the
//! drone's safety keys (q lands), and one pressed in `relabel --window` reaches the relabel
//! state machine. `.ci/run` installs Xvfb and xdotool; without them these tests fail saying so.

use expectrl::Eof;
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use sudav::emulator::state::Major;

use crate::common::sim::TempDir;

/// An Xvfb server on a display it chose itself; killed when dropped.
struct Display {
    child: Child,
    name: String,
}

impl Display {
    fn start() -> Display {
        let mut child = Command::new("Xvfb")
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "1280x1024x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb (Debian package xvfb; .ci/run installs it)");
        let mut line = String::new();
        let stdout = child.stdout.take().expect("Xvfb's stdout");
        BufReader::new(stdout)
            .read_line(&mut line)
            .expect("Xvfb prints its display");
        let n: u32 = line.trim().parse().expect("a display number");
        Display {
            child,
            name: format!(":{n}"),
        }
    }

    /// Runs xdotool on this display and returns its standard output.
    fn xdotool(&self, args: &[&str]) -> String {
        let out = Command::new("xdotool")
            .args(args)
            .env("DISPLAY", &self.name)
            .output()
            .expect("xdotool (Debian package xdotool; .ci/run installs it)");
        String::from_utf8_lossy(&out.stdout).to_string()
    }

    /// The id of the window named `name`, waiting up to 30 s for it.
    fn window(&self, name: &str) -> String {
        let t0 = Instant::now();
        loop {
            let found = self.xdotool(&["search", "--name", name]);
            if let Some(id) = found.lines().next() {
                return id.trim().to_string();
            }
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "no window named {name:?} on {}",
                self.name
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Focuses window `id` and types `key` there (XTEST: real key events, as a keyboard's).
    fn press_in(&self, id: &str, key: &str) {
        self.xdotool(&["windowfocus", "--sync", id]);
        self.xdotool(&["key", "--clearmodifiers", key]);
    }
}

impl Drop for Display {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The output of a finished pty session, as text.
fn rest(s: &mut expectrl::Session) -> String {
    let out = s.expect(Eof).unwrap();
    let mut bytes = out.before().to_vec();
    for m in out.matches() {
        bytes.extend_from_slice(m);
    }
    String::from_utf8_lossy(&bytes).to_string()
}

#[test]
fn q_pressed_in_the_window_of_fly_drone_lands_the_drone() {
    let display = Display::start();
    let tmp = TempDir::new("fly-window");
    let model = tmp.0.join("model");
    crate::common::sim::tiny_model().save(&model).unwrap();
    let emu = crate::common::emulator::in_open_forest();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sudav"));
    cmd.arg("fly")
        .args(crate::common::emulator::drone_args(&emu.ports()))
        .arg("--model")
        .arg(&model)
        .args(["--start-now", "--altitude", "0.5", "--pitch", "0.1"])
        .args(["--max-seconds", "60", "--window"])
        .env("DISPLAY", &display.name)
        .env("XDG_RUNTIME_DIR", &tmp.0);
    let mut s = expectrl::Session::spawn(cmd).unwrap();
    s.set_expect_timeout(Some(Duration::from_secs(40)));
    s.expect("forward: q or Esc lands, ! cuts the motors")
        .unwrap();
    let id = display.window("sudav flight");
    // Forward flight has begun and the window shows it; the terminal gets no key at all.
    std::thread::sleep(Duration::from_millis(500));
    assert!(
        matches!(emu.status().major, Major::Flying | Major::Hovering),
        "in the air before the key"
    );
    let t0 = Instant::now();
    display.press_in(&id, "q");
    let tail = rest(&mut s);
    assert!(
        t0.elapsed() < Duration::from_secs(20),
        "q in the window ended the flight well before --max-seconds"
    );
    assert!(tail.contains("ending: stopped, landed"), "{tail}");
    assert_eq!(emu.status().major, Major::Landed, "{tail}");
}

#[test]
fn keys_pressed_in_the_relabel_window_label_frames() {
    use crate::common::sim::{open_forest, sim_session, tiny_model};
    let display = Display::start();
    let tmp = TempDir::new("relabel-window");
    let dir = tmp.0.join("flight");
    let model = tmp.0.join("model");
    tiny_model().save(&model).unwrap();
    let mut pilot = sudav::policy::ModelPolicy::new(tiny_model()).unwrap();
    let settings = sudav::sim::SimSettings::default();
    sim_session(&dir, open_forest(&settings), &mut pilot, 6);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sudav"));
    cmd.arg("relabel")
        .arg(&dir)
        .arg("--model")
        .arg(&model)
        .arg("--window")
        .env("DISPLAY", &display.name)
        .env("XDG_RUNTIME_DIR", &tmp.0);
    let mut s = expectrl::Session::spawn(cmd).unwrap();
    s.get_process_mut().set_window_size(110, 40).unwrap();
    s.set_expect_timeout(Some(Duration::from_secs(30)));
    s.expect("frame 0/5").unwrap();
    let id = display.window("sudav relabel");
    // In the window, not the terminal: right twice (+0.2), Enter saves frame 0 and moves on.
    for key in ["Right", "Right", "Return"] {
        display.press_in(&id, key);
        std::thread::sleep(Duration::from_millis(400));
    }
    s.expect("frame 1/5").unwrap();
    display.press_in(&id, "q");
    let tail = rest(&mut s);
    let session = sudav::session::Session::open(&dir).unwrap();
    let labels = session.labels();
    assert_eq!(labels.len(), 1, "{labels:?} {tail}");
    assert!((labels[&0].yaw - 0.2).abs() < 1e-6, "{labels:?}");
    assert_eq!(labels[&0].labeller, "human");
}

/// The guided loop on the drone with `--window`: the person's flight and then the model's each
/// open a window, one after the other (Qt serves windows on one thread: a second window from
/// a new thread used to block for ever, before the second take-off).
#[test]
fn the_guided_loop_opens_a_window_for_each_flight() {
    let display = Display::start();
    let tmp = TempDir::new("guided-window");
    let dir = tmp.0.join("run");
    let emu = crate::common::emulator::in_open_forest();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sudav"));
    cmd.arg("dagger")
        .args(crate::common::emulator::drone_args(&emu.ports()))
        .args([
            "--pilot",
            "keyboard",
            "--altitude",
            "0.5",
            "--pitch",
            "0.2",
            "--window",
        ])
        .args([
            "--iterations",
            "1",
            "--landmarks",
            "30",
            "--max-seconds",
            "3",
            "-o",
        ])
        .arg(&dir)
        .env("DISPLAY", &display.name)
        .env("XDG_RUNTIME_DIR", &tmp.0);
    let mut s = expectrl::Session::spawn(cmd).unwrap();
    s.get_process_mut().set_window_size(120, 50).unwrap();
    s.set_expect_timeout(Some(Duration::from_secs(60)));
    for flight in ["the person's", "the model's"] {
        s.expect("Enter takes off").unwrap();
        s.send("\r").unwrap();
        s.expect("space or Enter starts forward flight").unwrap();
        s.send(" ").unwrap();
        let id = display.window("sudav flight");
        assert!(!id.is_empty(), "{flight} flight has its window");
        s.expect("ending: timeout, landed").unwrap();
    }
    // The relabelling of the model's flight, in the terminal.
    s.expect(expectrl::Regex("frame 0/[0-9]+")).unwrap();
    s.send("q").unwrap();
    s.expect("wrote ").unwrap();
    let tail = rest(&mut s);
    assert_eq!(emu.status().major, Major::Landed, "{tail}");
}
