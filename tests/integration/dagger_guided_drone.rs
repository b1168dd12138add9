//! `sudav dagger --drone 127.0.0.1 --pilot keyboard` end to end against the in-process emulator
//! on loopback ports, in a pseudo-terminal: the person flies iteration 0 (Enter takes off, space
//! starts, arrows steer, q lands), the model flies iteration 1 until --max-seconds lands it, the
//! relabel terminal opens on its flight, a SIGKILL in the middle of relabelling, and `--resume`
//! finishes without flying again or losing a label.

use crate::common::emulator::drone_args;
use expectrl::{Eof, Regex};
use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use sudav::app::guided::{drone_session_dir, GuidedReport};
use sudav::emulator::state::Major;
use sudav::emulator::EmulatorHandle;
use sudav::session::{Pilot, Session, Source};

fn bin() -> String {
    std::env::var("SUDAV_BIN").unwrap_or_else(|_| env!("CARGO_BIN_EXE_sudav").to_string())
}

/// The emulator in a forest with a few trunks well off the flight line.
fn emulator() -> EmulatorHandle {
    crate::common::emulator::in_open_forest()
}

fn spawn(emu: &EmulatorHandle, args: &[&str], dir: &Path) -> expectrl::session::Session {
    let p = emu.ports();
    let mut cmd = Command::new(bin());
    cmd.arg("dagger")
        .args(drone_args(&p))
        .args(["--pilot", "keyboard"])
        .args(["--altitude", "0.5", "--pitch", "0.2"])
        .args(args)
        .arg(dir);
    let mut s = expectrl::Session::spawn(cmd).unwrap();
    s.get_process_mut().set_window_size(120, 50).unwrap();
    s.set_expect_timeout(Some(Duration::from_secs(90)));
    s
}

/// Counts the emulator's take-offs (landed -> airborne) until `done`.
fn count_takeoffs(emu: &EmulatorHandle, done: &AtomicBool) -> usize {
    let (mut n, mut airborne) = (0, false);
    while !done.load(Ordering::SeqCst) {
        let up = matches!(
            emu.status().major,
            Major::Flying | Major::Hovering | Major::TransTakeoff | Major::TransLanding
        );
        if up && !airborne {
            n += 1;
        }
        airborne = up;
        std::thread::sleep(Duration::from_millis(10));
    }
    n
}

/// Sets the flag when dropped (also while unwinding).
struct SetOnDrop<'a>(&'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::SeqCst);
    }
}

#[test]
fn a_person_and_the_model_fly_the_drone_relabel_is_killed_and_resume_flies_nothing_again() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let emu = emulator();
    let start = [
        "--iterations",
        "1",
        "--landmarks",
        "30",
        "--max-seconds",
        "4",
        "-o",
    ];
    let done = AtomicBool::new(false);
    let takeoffs = std::thread::scope(|s| {
        let watcher = s.spawn(|| count_takeoffs(&emu, &done));
        // A failed expectation panics: the watcher must stop then too, or the scope never ends.
        let _stop = SetOnDrop(&done);
        // q at the take-off prompt stops the run there, without an error and without flying.
        let mut p = spawn(&emu, &start, &dir);
        p.expect("Enter takes off").unwrap();
        p.send("q").unwrap();
        p.expect("stopped before the take-off: `sudav dagger --drone IP --pilot keyboard --resume")
            .unwrap();
        p.expect(Eof).unwrap();
        assert!(
            p.get_process_mut().wait().unwrap()
                == expectrl::WaitStatus::Exited(p.get_process().pid(), 0)
        );
        // The flight flags are the invocation's, not the run's: given again.
        let mut p = spawn(&emu, &["--max-seconds", "4", "--resume"], &dir);
        // Iteration 0: the person's flight.
        p.expect("Enter takes off").unwrap();
        p.send("\r").unwrap();
        p.expect("space or Enter starts forward flight").unwrap();
        p.send(" ").unwrap();
        p.expect(Regex("FORWARD  frame [1-9]")).unwrap();
        p.send("\x1b[C\x1b[C").unwrap(); // right, right
        p.expect("yaw +0.40").unwrap();
        p.expect(Regex("FORWARD  frame [1-9][0-9]+ ")).unwrap();
        p.send("q").unwrap();
        // q lands it, unless --max-seconds did first on a slow machine.
        p.expect(Regex("ending: (stopped|timeout), landed"))
            .unwrap();
        // Iteration 1: the model's flight, ended by --max-seconds.
        p.expect("[iteration 1] the model flies the drone").unwrap();
        p.expect("Enter takes off").unwrap();
        p.send("\r").unwrap();
        p.expect("space or Enter starts forward flight").unwrap();
        p.send(" ").unwrap();
        p.expect("ending: timeout, landed").unwrap();
        // The relabel terminal on the model's flight: two labels, then a kill.
        p.expect(Regex("frame 0/[0-9]+")).unwrap();
        p.expect("labelled 0/").unwrap();
        p.send("\x1b[D\x1b[D\x1b[D").unwrap(); // -0.3
        p.expect("expert -0.30").unwrap();
        p.send("\r").unwrap();
        p.expect("frame 1/").unwrap();
        p.send("\r").unwrap();
        p.expect("labelled 2/").unwrap();
        let pid = p.get_process().pid().as_raw();
        // SAFETY: a signal to our own child process.
        assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
        std::thread::sleep(Duration::from_millis(300));

        // --resume (with --drone again) opens the relabelling where it was; nothing flies.
        let mut p = spawn(&emu, &["--resume"], &dir);
        p.expect("resumed at frame 2").unwrap();
        p.send("\r").unwrap();
        p.expect("frame 3/").unwrap();
        p.send("q").unwrap();
        p.expect("wrote ").unwrap();
        p.expect(Eof).unwrap();
        drop(_stop);
        watcher.join().unwrap()
    });
    assert_eq!(takeoffs, 2, "one flight per iteration, none on the resume");
    assert_eq!(emu.status().major, Major::Landed);

    let s0 = Session::open(drone_session_dir(&dir, 0)).unwrap();
    assert_eq!(s0.meta.source, Source::Drone);
    assert_eq!(
        s0.meta.pilot,
        Pilot::Human {
            device: Some("keyboard".into())
        }
    );
    let n0 = s0.frame_count();
    assert!(n0 >= 10, "{n0} frames flown by the person");
    assert_eq!(s0.labels().len(), n0, "the pilot's yaw labels every frame");
    let s1 = Session::open(drone_session_dir(&dir, 1)).unwrap();
    assert!(
        matches!(s1.meta.pilot, Pilot::Model { .. }),
        "{:?}",
        s1.meta.pilot
    );
    let n1 = s1.frame_count();
    assert!(n1 >= 10, "{n1} frames flown by the model");
    assert_eq!(s1.labels().len(), 3);
    assert!((s1.labels()[&0].yaw + 0.3).abs() < 1e-6);
    assert!(dir.join("iter-1/flight.relabelled").exists());

    let a0 = std::fs::read(dir.join("iter-0/model/avoid/alpha.npy")).unwrap();
    let a1 = std::fs::read(dir.join("iter-1/model/avoid/alpha.npy")).unwrap();
    assert_ne!(a0, a1, "iteration 1's model was updated with the labels");
    let report: GuidedReport =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report.iterations.len(), 2);
    let (r0, r1) = (&report.iterations[0], &report.iterations[1]);
    assert_eq!((r0.frames, r0.labels), (n0, n0));
    assert_eq!((r1.frames, r1.labels, r1.trained), (n1, 3, 1));
    assert_eq!((r1.collisions, r1.interventions), (0, 0), "a timeout");
    // Distance from the navdata forward speed: the emulator flew forward at pitch 0.2.
    assert!(
        r0.distance_m > 0.05 && r1.distance_m > 0.05,
        "{r0:?} {r1:?}"
    );
}
