//! A model (or policy) directory is written as one unit: a `train -o M` killed mid-save leaves
//! the old model whole (not a mix of old and new files that loads), a kill between the swap's
//! renames is recovered on the next load, a second writer is refused naming the first, and
//! `train --update M -o M` keeps M until the updated model is complete.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Arc;

use crate::common::sim::TempDir;
use sudav::model::Model;
use sudav::npy::{self, Order};
use sudav::policy::{ComposedPolicy, HeadingHold};

/// Feature rows (n x 4) and labels in [-1, 1], different for each `salt`.
fn data(dir: &Path, n: usize, salt: f32) -> (PathBuf, PathBuf, Vec<f32>) {
    let x: Vec<f32> = (0..n * 4)
        .map(|i| ((i as f32 + salt) * 0.731).sin())
        .collect();
    let y: Vec<f64> = (0..n)
        .map(|i| (((i as f32 + salt) * 1.37).cos() * 0.8) as f64)
        .collect();
    let xp = dir.join(format!("x{salt}.npy"));
    let yp = dir.join(format!("y{salt}.npy"));
    npy::write(&xp, &[n as u64, 4], &x, Order::C).unwrap();
    npy::write(&yp, &[n as u64], &y, Order::C).unwrap();
    (xp, yp, x)
}

/// `sudav train X --labels Y -o OUT extra...`, aborting at `failpoint` if given.
fn train(
    dir: &Path,
    x: &Path,
    y: &Path,
    out: &Path,
    extra: &[&str],
    failpoint: Option<&str>,
) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_sudav"));
    cmd.current_dir(dir)
        .arg("train")
        .arg(x)
        .arg("--labels")
        .arg(y)
        .arg("-o")
        .arg(out)
        .args(extra)
        .env_remove(sudav::atomic::FAILPOINT_ENV);
    if let Some(point) = failpoint {
        cmd.env(sudav::atomic::FAILPOINT_ENV, point);
    }
    cmd.output().unwrap()
}

fn log(out: &Output) -> String {
    format!(
        "status {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn predictions(model: &Path, x: &[f32]) -> Vec<f64> {
    Model::load(model).unwrap().predict_batch_f64(x).unwrap()
}

/// The hidden entries (temporaries, set-aside copies, locks) beside `dir`.
fn hidden(parent: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(parent)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    v.sort();
    v
}

#[test]
fn a_train_killed_mid_save_leaves_the_old_model_whole() {
    let tmp = TempDir::new("model-kill");
    let (x, y, rows) = data(&tmp.0, 12, 0.0);
    let m = tmp.0.join("m");
    let first = train(
        &tmp.0,
        &x,
        &y,
        &m,
        &["--gamma", "0.5", "--lambda", "0.1"],
        None,
    );
    assert!(first.status.success(), "{}", log(&first));
    let old = predictions(&m, &rows);
    // The same frames with another gamma: the same shapes, so only the content tells a mix.
    for point in ["wrote:alpha.npy", "wrote:model.json", "dir-filled:m"] {
        let killed = train(
            &tmp.0,
            &x,
            &y,
            &m,
            &["--gamma", "2.0", "--lambda", "0.1", "--overwrite"],
            Some(point),
        );
        assert!(
            !killed.status.success(),
            "{point}: the failpoint aborts\n{}",
            log(&killed)
        );
        let model = Model::load(&m).unwrap();
        assert_eq!(model.gamma(), 0.5, "{point}: the old model.json");
        assert_eq!(
            predictions(&m, &rows),
            old,
            "{point}: the old arrays with it"
        );
        assert!(
            hidden(&tmp.0).iter().any(|n| n.starts_with(".m.tmp-")),
            "{point}: the killed writer's temporary is left: {:?}",
            hidden(&tmp.0)
        );
    }
    let next = train(
        &tmp.0,
        &x,
        &y,
        &m,
        &["--gamma", "2.0", "--lambda", "0.1", "--overwrite"],
        None,
    );
    assert!(next.status.success(), "{}", log(&next));
    assert_eq!(Model::load(&m).unwrap().gamma(), 2.0);
    assert_ne!(predictions(&m, &rows), old);
    assert_eq!(
        hidden(&tmp.0),
        Vec::<String>::new(),
        "the next writer swept the leftovers"
    );
}

#[test]
fn a_save_killed_between_its_renames_is_recovered_on_load() {
    let tmp = TempDir::new("model-aside");
    let (x, y, rows) = data(&tmp.0, 12, 1.0);
    let m = tmp.0.join("m");
    let first = train(
        &tmp.0,
        &x,
        &y,
        &m,
        &["--gamma", "0.5", "--lambda", "0.1"],
        None,
    );
    assert!(first.status.success(), "{}", log(&first));
    let old = predictions(&m, &rows);
    let killed = train(
        &tmp.0,
        &x,
        &y,
        &m,
        &["--gamma", "2.0", "--lambda", "0.1", "--overwrite"],
        Some("dir-aside:m"),
    );
    assert!(!killed.status.success(), "{}", log(&killed));
    assert!(
        !m.exists(),
        "killed between the renames: the old model is aside"
    );
    assert!(
        hidden(&tmp.0).iter().any(|n| n.starts_with(".m.old-")),
        "{:?}",
        hidden(&tmp.0)
    );
    // The reader puts the complete old model back.
    let policy = ComposedPolicy::load(&m).unwrap();
    assert_eq!(policy.avoid.gamma(), 0.5);
    assert!(m.join("model.json").exists());
    assert_eq!(predictions(&m, &rows), old);
}

#[test]
fn a_second_writer_is_refused_naming_the_first() {
    let tmp = TempDir::new("model-lock");
    let (x, y, _) = data(&tmp.0, 12, 2.0);
    let m = tmp.0.join("m");
    // A running process holds the lock.
    let mut holder = Command::new("sleep").arg("30").spawn().unwrap();
    let lock = tmp.0.join(".m.lock");
    std::fs::write(&lock, format!("{}\n", holder.id())).unwrap();
    let refused = train(&tmp.0, &x, &y, &m, &[], None);
    let text = log(&refused);
    assert!(!refused.status.success(), "{text}");
    assert!(text.contains(&format!("pid {}", holder.id())), "{text}");
    assert!(text.contains("being written by another process"), "{text}");
    assert!(!m.exists(), "nothing written");
    holder.kill().unwrap();
    holder.wait().unwrap();
    // The holder is gone: its lock is stale and taken over.
    let ok = train(&tmp.0, &x, &y, &m, &[], None);
    assert!(ok.status.success(), "{}", log(&ok));
    assert!(!lock.exists(), "the lock is released");
    // An existing model is not replaced without --overwrite, which the message names.
    let again = train(&tmp.0, &x, &y, &m, &[], None);
    assert!(!again.status.success());
    assert!(log(&again).contains("--overwrite"), "{}", log(&again));
}

#[test]
fn update_in_place_keeps_the_old_model_until_the_new_one_is_complete() {
    let tmp = TempDir::new("model-update");
    let (x, y, rows) = data(&tmp.0, 10, 3.0);
    let (x2, y2, _) = data(&tmp.0, 5, 4.0);
    let m = tmp.0.join("m");
    let first = train(
        &tmp.0,
        &x,
        &y,
        &m,
        &["--gamma", "0.5", "--lambda", "0.1"],
        None,
    );
    assert!(first.status.success(), "{}", log(&first));
    let old = predictions(&m, &rows);
    let mstr = m.to_str().unwrap();
    let killed = train(
        &tmp.0,
        &x2,
        &y2,
        &m,
        &["--update", mstr],
        Some("wrote:chol.npy"),
    );
    assert!(!killed.status.success(), "{}", log(&killed));
    assert_eq!(
        Model::load(&m).unwrap().n_support(),
        10,
        "the old model stays"
    );
    assert_eq!(predictions(&m, &rows), old);
    let updated = train(&tmp.0, &x2, &y2, &m, &["--update", mstr], None);
    assert!(updated.status.success(), "{}", log(&updated));
    assert_eq!(Model::load(&m).unwrap().n_support(), 15);
}

#[test]
fn a_policy_directory_is_replaced_whole_and_an_unrelated_directory_is_not() {
    let tmp = TempDir::new("policy-whole");
    let model = Arc::new(crate::common::sim::tiny_model());
    let dir = tmp.0.join("p");
    let held = ComposedPolicy {
        avoid: Arc::clone(&model),
        gate: None,
        hold: Some(HeadingHold::towards_zero(2.0)),
        joint: None,
        avoid_gain: 1.0,
    };
    held.save(&dir).unwrap();
    assert!(dir.join("policy.json").exists() && dir.join("avoid/model.json").exists());
    assert_eq!(ComposedPolicy::load(&dir).unwrap().hold, held.hold);
    // The model alone replaces the whole policy: no policy.json or avoid/ of the old one stays.
    ComposedPolicy::from(Arc::clone(&model)).save(&dir).unwrap();
    assert!(!dir.join("policy.json").exists() && !dir.join("avoid").exists());
    assert!(ComposedPolicy::load(&dir).unwrap().hold.is_none());
    assert_eq!(hidden(&tmp.0), Vec::<String>::new());
    // A directory with other content is never replaced by a model.
    let other = tmp.0.join("notes");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("todo.txt"), b"keep me").unwrap();
    let err = model.save(&other).unwrap_err().to_string();
    assert!(err.contains("refusing to replace"), "{err}");
    assert_eq!(std::fs::read(other.join("todo.txt")).unwrap(), b"keep me");
}

#[test]
fn temporaries_an_older_writer_left_inside_a_model_are_ignored_and_go_with_the_old_model() {
    let tmp = TempDir::new("model-leftovers");
    let (x, y, rows) = data(&tmp.0, 12, 1.0);
    let out = tmp.0.join("m");
    let first = train(&tmp.0, &x, &y, &out, &[], None);
    assert!(first.status.success(), "{}", log(&first));
    let before = predictions(&out, &rows);
    // What a writer killed inside the directory left (the names of the file-by-file scheme).
    for name in [
        ".model.json.tmp-999999",
        ".alpha.npy.tmp-999999",
        "model.json.tmp",
    ] {
        std::fs::write(out.join(name), b"{ torn").unwrap();
    }
    assert_eq!(
        predictions(&out, &rows),
        before,
        "the leftovers are not read"
    );
    let again = train(&tmp.0, &x, &y, &out, &["--overwrite"], None);
    assert!(again.status.success(), "{}", log(&again));
    let left: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("tmp"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
    assert!(hidden(&tmp.0).is_empty(), "{:?}", hidden(&tmp.0));
}
