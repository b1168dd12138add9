//! A session survives a writer killed with SIGKILL at a random moment.
//!
//! The test re-runs its own executable as the child (the ignored `child_writer` test, active only
//! when `SUDAV_KILL_CHILD_DIR` is set), which writes frames and labels in a loop until it is killed.

use rand::Rng;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use sudav::flight::{Observation, SimPose};
use sudav::image::GrayFrame;
use sudav::session::{Camera, LabelWriter, Pilot, Session, SessionMeta, SessionWriter, Source};

const W: usize = 320;
const H: usize = 240;
const ENV_DIR: &str = "SUDAV_KILL_CHILD_DIR";

fn frame(i: usize) -> GrayFrame {
    let mut f = GrayFrame::new(W, H);
    for (k, p) in f.data.iter_mut().enumerate() {
        *p = ((k * 31 + i * 17) % 251) as u8;
    }
    f
}

fn yaw(i: usize) -> f32 {
    ((i % 21) as f32 - 10.0) / 10.0
}

#[test]
#[ignore = "child process of session_survives_sigkill"]
fn child_writer() {
    let Some(dir) = std::env::var_os(ENV_DIR) else {
        return;
    };
    let dir = Path::new(&dir);
    let meta = SessionMeta::new(
        Source::Sim,
        Camera::default(),
        Pilot::Human {
            device: Some("keyboard".into()),
        },
    );
    let mut w = SessionWriter::create(dir, meta, false).unwrap();
    let mut relabel = LabelWriter::open(dir).unwrap();
    for i in 0..1_000_000 {
        let obs = Observation {
            index: i,
            t_s: i as f64 / 15.0,
            frame: frame(i),
            pose: Some(SimPose {
                x_m: i as f64,
                y_m: 50.0,
                heading_rad: 0.0,
            }),
            heading_rad: None,
        };
        w.write(&obs, yaw(i), false).unwrap();
        // A second writer on the same labels.csv, like a relabel running beside it.
        relabel.append(i, -yaw(i), "relabel").unwrap();
    }
}

fn check(dir: &Path) -> usize {
    let s = Session::open(dir).unwrap_or_else(|e| panic!("killed session does not open: {e}"));
    let n = s.frame_count();
    for i in 0..n {
        assert_eq!(s.load_frame(i).unwrap(), frame(i), "frame {i} intact");
        assert_eq!(s.flown()[i].yaw_flown, yaw(i));
    }
    for (i, l) in s.labels() {
        assert!(*i < n);
        let expected = if l.labeller == "relabel" {
            -yaw(*i)
        } else {
            yaw(*i)
        };
        assert_eq!(l.yaw, expected);
    }
    // Nothing half-written under a final name: every PNG in frames/ decodes.
    for entry in std::fs::read_dir(dir.join("frames")).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "png") {
            image::open(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        }
    }
    // At most the frame in flight is lost: one orphan PNG at most.
    let pngs = std::fs::read_dir(dir.join("frames"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.path().extension().is_some_and(|x| x == "png"))
        })
        .count();
    assert!(pngs == n || pngs == n + 1, "{pngs} PNGs for {n} rows");
    // The labels can be resumed: append after the kill, then it still opens. Only with a frame
    // to label: a kill before the first frame (a loaded machine) leaves none, and a label for a
    // frame the session lacks is refused on opening, by design.
    if n > 0 {
        LabelWriter::open(dir)
            .unwrap()
            .append(0, 0.0, "resume")
            .unwrap();
        let s = Session::open(dir).unwrap();
        assert_eq!(s.labels()[&0].labeller, "resume");
    }
    n
}

/// The full name of the `child_writer` test in this binary (the module path without the crate).
fn child_test_name() -> String {
    let module = module_path!();
    let module = module.split_once("::").map_or("", |(_, rest)| rest);
    if module.is_empty() {
        "child_writer".to_string()
    } else {
        format!("{module}::child_writer")
    }
}

#[test]
fn session_survives_sigkill() {
    let exe = std::env::current_exe().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = rand::thread_rng();
    let mut total = 0;
    for round in 0..6 {
        let dir = tmp.path().join(format!("s{round}"));
        let mut child = Command::new(&exe)
            .args([
                &child_test_name(),
                "--exact",
                "--ignored",
                "--test-threads=1",
            ])
            .env(ENV_DIR, &dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Wait for the session to exist, then kill at a random moment while frames are written.
        let start = Instant::now();
        while !dir.join("session.json").exists() && start.elapsed() < Duration::from_secs(20) {
            std::thread::sleep(Duration::from_millis(2));
        }
        std::thread::sleep(Duration::from_micros(rng.gen_range(0..400_000)));
        child.kill().unwrap(); // SIGKILL on Unix
        child.wait().unwrap();
        total += check(&dir);
    }
    assert!(total > 0, "the child wrote nothing before it was killed");
}
