//! `sudav features` end to end: a session directory (cached and reused), image files, errors.

use std::path::Path;
use std::process::Command;
use sudav::features::{extract_frames, synth, FeatureMatrix, FeatureSpec};

fn sudav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
}

fn write_session(dir: &Path, n: usize) -> Vec<sudav::image::GrayFrame> {
    use sudav::session::{Camera, Pilot, SessionMeta, SessionWriter, Source};
    let frames = synth::forest_frames(n, 320, 240, 42);
    let meta = SessionMeta::new(
        Source::Video,
        Camera::default(),
        Pilot::Human { device: None },
    );
    let mut writer = SessionWriter::create(dir, meta, false).unwrap();
    for (i, f) in frames.iter().enumerate() {
        let obs = sudav::flight::Observation {
            index: i,
            t_s: i as f64 / 15.0,
            frame: f.clone(),
            pose: None,
            heading_rad: None,
        };
        writer.write(&obs, 0.0, false).unwrap();
    }
    writer.finish(None).unwrap();
    frames
}

#[test]
fn session_features_are_cached_and_exported() {
    let tmp = tempfile::tempdir().unwrap();
    let session = tmp.path().join("s1");
    // 12 frames so that names sort numerically, not just lexically.
    let frames = write_session(&session, 12);
    let out = tmp.path().join("out.npy");
    let status = sudav()
        .arg("features")
        .arg(&session)
        .arg("-o")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let m = FeatureMatrix::load_npy(&out).unwrap();
    let expected = extract_frames(&frames, &FeatureSpec::default(), &|_| {}).unwrap();
    assert_eq!((m.rows, m.cols), (12, 2646));
    assert_eq!(m, expected, "rows must be the frames in order");

    let cached: Vec<_> = std::fs::read_dir(session.join("features"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(cached.len(), 1, "{cached:?}");
    let stamp = std::fs::metadata(&cached[0]).unwrap().modified().unwrap();
    // A second run reuses the cache (the file is not rewritten).
    let again = sudav().arg("features").arg(&session).output().unwrap();
    assert!(again.status.success());
    assert_eq!(
        std::fs::metadata(&cached[0]).unwrap().modified().unwrap(),
        stamp
    );
    // A different spec makes a different cache entry.
    let spec = tmp.path().join("spec.json");
    let s = FeatureSpec {
        grid: 5,
        ..FeatureSpec::default()
    };
    std::fs::write(&spec, serde_json::to_string(&s).unwrap()).unwrap();
    assert!(sudav()
        .arg("features")
        .arg(&session)
        .arg("--spec")
        .arg(&spec)
        .status()
        .unwrap()
        .success());
    assert_eq!(
        std::fs::read_dir(session.join("features")).unwrap().count(),
        2
    );
}

#[test]
fn image_files_of_any_size_and_colour() {
    let tmp = tempfile::tempdir().unwrap();
    let rgb = image::RgbImage::from_fn(640, 480, |x, y| {
        image::Rgb([(x % 256) as u8, (y % 256) as u8, 128])
    });
    let a = tmp.path().join("a.png");
    let b = tmp.path().join("b.jpg");
    rgb.save(&a).unwrap();
    rgb.save(&b).unwrap();
    let out = tmp.path().join("img.npy");
    let status = sudav()
        .arg("features")
        .arg(&a)
        .arg(&b)
        .arg("-o")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let m = FeatureMatrix::load_npy(&out).unwrap();
    assert_eq!((m.rows, m.cols), (2, 2646));
    assert!(m.data.iter().all(|v| v.is_finite()));
}

#[test]
fn unreadable_or_empty_images_are_named_in_the_error() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("broken.png");
    std::fs::write(&bad, b"not a png").unwrap();
    let empty = tmp.path().join("empty.png");
    std::fs::write(&empty, b"").unwrap();
    for file in [&bad, &empty, &tmp.path().join("missing.png")] {
        let out = sudav()
            .arg("features")
            .arg(file)
            .arg("-o")
            .arg(tmp.path().join("x.npy"))
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.starts_with("error: "), "{err}");
        assert!(
            err.contains(&*file.file_name().unwrap().to_string_lossy()),
            "{err}"
        );
        assert_eq!(err.lines().count(), 1, "{err}");
    }
    // Images need an output file.
    let out = sudav().arg("features").arg(&bad).output().unwrap();
    assert!(!out.status.success());
}

#[test]
fn a_png_without_its_flown_row_is_not_a_feature_row() {
    // A writer killed between renaming a PNG and appending its row leaves an orphan frame.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    write_session(&dir, 3);
    std::fs::copy(dir.join("frames/000000.png"), dir.join("frames/000003.png")).unwrap();
    let out = tmp.path().join("f.npy");
    let status = sudav()
        .arg("features")
        .arg(&dir)
        .arg("-o")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    assert_eq!(FeatureMatrix::load_npy(&out).unwrap().rows, 3);
}

/// Runs `sudav args...`, expecting success; its stderr.
fn run_ok(args: &[&std::ffi::OsStr]) -> String {
    let out = sudav().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{args:?}\n{err}");
    err
}

/// `features`, `train` and `predict` read a session whose feature cache cannot be written,
/// warning that it is not cached; no cache appears.
fn commands_warn_without_a_cache(tmp: &Path, session: &Path) {
    let out = tmp.join("out.npy");
    let model = tmp.join("model");
    let err = run_ok(&[
        "features".as_ref(),
        session.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert!(
        err.contains("warning: the features are not cached"),
        "{err}"
    );
    assert_eq!(FeatureMatrix::load_npy(&out).unwrap().rows, 4);
    let err = run_ok(&[
        "train".as_ref(),
        session.as_os_str(),
        "-o".as_ref(),
        model.as_os_str(),
    ]);
    assert!(err.contains("are not cached"), "{err}");
    let err = run_ok(&["predict".as_ref(), model.as_os_str(), session.as_os_str()]);
    assert!(
        err.contains("warning: the features are not cached"),
        "{err}"
    );
}

#[test]
fn a_session_whose_cache_cannot_be_written_is_read_with_a_warning() {
    // `features` is a file where the cache directory would go: no process can create it, root
    // included.
    let tmp = tempfile::tempdir().unwrap();
    let session = tmp.path().join("s");
    write_session(&session, 4);
    std::fs::write(session.join("features"), b"not a directory").unwrap();
    commands_warn_without_a_cache(tmp.path(), &session);
}

#[test]
fn a_read_only_session_is_read_with_a_warning() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let session = tmp.path().join("s");
    write_session(&session, 4);
    let mode =
        |p: &Path, m: u32| std::fs::set_permissions(p, std::fs::Permissions::from_mode(m)).unwrap();
    mode(&session, 0o555);
    // Root writes through the permission bits: there a read-only directory is not one.
    let probe = session.join("probe");
    if std::fs::write(&probe, b"x").is_ok() {
        let _ = std::fs::remove_file(&probe);
        mode(&session, 0o755);
        eprintln!(
            "skipped: this process writes into a read-only directory (root); see the test above"
        );
        return;
    }
    commands_warn_without_a_cache(tmp.path(), &session);
    assert!(!session.join("features").exists());
    mode(&session, 0o755);
}

/// `features` and `predict` print the session's own warnings (here a torn last row of
/// flown.csv left by a killed writer), as `train` and `relabel` do.
#[test]
fn features_and_predict_print_the_sessions_warnings() {
    use crate::common::sim::{open_forest, sim_session, tiny_model, TempDir};
    let tmp = TempDir::new("features-warnings");
    let dir = tmp.0.join("s");
    let settings = sudav::sim::SimSettings::default();
    let mut pilot = sudav::policy::ModelPolicy::new(tiny_model()).unwrap();
    sim_session(&dir, open_forest(&settings), &mut pilot, 4);
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(dir.join("flown.csv"))
        .unwrap();
    std::io::Write::write_all(&mut f, b"4,0.26,0.3").unwrap();
    drop(f);
    let model = tmp.0.join("m");
    tiny_model().save(&model).unwrap();
    let runs = [
        sudav()
            .arg("features")
            .arg(&dir)
            .arg("-o")
            .arg(tmp.0.join("x.npy"))
            .output()
            .unwrap(),
        sudav()
            .arg("predict")
            .arg(&model)
            .arg(&dir)
            .output()
            .unwrap(),
        sudav()
            .args(["predict", "--as-flown"])
            .arg(&model)
            .arg(&dir)
            .output()
            .unwrap(),
    ];
    for out in runs {
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{err}");
        assert!(
            err.contains("warning:") && err.contains("torn last line"),
            "{err}"
        );
    }
}

#[test]
fn a_session_frame_of_another_size_is_an_error_naming_it_in_every_command() {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good");
    write_session(&good, 4);
    let model = tmp.path().join("model");
    crate::common::cli::succeeded(
        sudav()
            .arg("train")
            .arg(&good)
            .arg("-o")
            .arg(&model)
            .output()
            .unwrap(),
    );
    let bad = tmp.path().join("bad");
    write_session(&bad, 4);
    image::GrayImage::from_pixel(10, 10, image::Luma([90]))
        .save(bad.join("frames").join("000002.png"))
        .unwrap();
    // The same rule as relabel and dagger (Session::load_frame): the frame, its size and the
    // camera's, never a silent resample.
    let runs: [Vec<std::ffi::OsString>; 3] = [
        vec!["features".into(), bad.clone().into()],
        vec![
            "train".into(),
            bad.clone().into(),
            "-o".into(),
            tmp.path().join("m2").into(),
        ],
        vec!["predict".into(), model.clone().into(), bad.clone().into()],
    ];
    for args in runs {
        let out = sudav().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(
            err.contains("000002.png") && err.contains("10x10") && err.contains("320x240"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn a_killed_cache_writers_temporary_is_never_read_and_is_swept_by_the_next_write() {
    let tmp = tempfile::tempdir().unwrap();
    let session = tmp.path().join("s");
    write_session(&session, 3);
    let run = || {
        crate::common::cli::succeeded(sudav().arg("features").arg(&session).output().unwrap());
    };
    run();
    let cache = session.join("features");
    let names = || -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&cache)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let key = names()[0].clone();
    // A writer killed mid-write (pid 999999 runs nothing) left its temporary, without the cache.
    std::fs::remove_file(cache.join(&key)).unwrap();
    let stale = format!(".{key}.tmp-999999");
    std::fs::write(cache.join(&stale), b"torn").unwrap();
    run();
    assert_eq!(
        names(),
        vec![key],
        "the stale temporary is swept, the cache rewritten"
    );
    // The session itself still opens without a word about it.
    assert!(sudav::session::Session::open(&session)
        .unwrap()
        .warnings
        .is_empty());
}
