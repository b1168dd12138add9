//! Flight policies on disk: the directories older sudav versions wrote (gate and hold inside
//! `model.json`) still load and fly the same commands, and the `policy.json` layout round-trips.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use sudav::features::{FeatureSpec, Workspace};
use sudav::image::GrayFrame;
use sudav::model::{FitOptions, KernelRidge, Model};
use sudav::policy::{ComposedPolicy, FlightPolicy, Gate, HeadingHold, ModelPolicy};

/// The fixture: `model/` exactly as sudav 3edfc58 wrote a gated DAgger model with a heading
/// hold (its README has the program), and the commands that version flew with it.
fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/legacy-gated-policy")
}

/// The feature spec of the fixture's models.
fn spec() -> FeatureSpec {
    FeatureSpec {
        width: 48,
        height: 36,
        grid: 2,
        tensor_bins: 4,
        radon_angles: 2,
        radon_bins: 2,
        ..FeatureSpec::default()
    }
}

/// Frame `k` of the fixture: three dark bars whose places depend on `k`, on a noisy bright
/// background (the same function as in the fixture's README).
fn frame(k: u64) -> GrayFrame {
    let (w, h) = (48usize, 36usize);
    let mut state = k.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    let mut data = Vec::with_capacity(w * h);
    for _y in 0..h {
        for x in 0..w {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = (state >> 59) as u8;
            let bar = (0..3u64).any(|j| {
                let x0 = ((k * 17 + j * 13) % 48) as usize;
                x >= x0 && x < x0 + 3 + j as usize
            });
            data.push(if bar { 40 + noise } else { 180 + noise });
        }
    }
    GrayFrame {
        width: w,
        height: h,
        data,
    }
}

/// (frame, heading, command bits) the fixture's sudav flew.
fn expected() -> Vec<(u64, Option<f64>, u32)> {
    let text = std::fs::read_to_string(fixture().join("expected-commands.json")).unwrap();
    let rows: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    rows.iter()
        .map(|r| {
            (
                r["frame"].as_u64().unwrap(),
                r["heading_rad"].as_f64(),
                r["command_bits"].as_u64().unwrap() as u32,
            )
        })
        .collect()
}

/// The commands `policy` flies for the expected rows' frames and headings.
fn commands(policy: &ComposedPolicy) -> Vec<u32> {
    let mut pilot = ModelPolicy::new(policy.clone()).unwrap();
    expected()
        .iter()
        .map(|&(k, heading, _)| pilot.command_of(&frame(k), heading).unwrap().to_bits())
        .collect()
}

#[test]
fn a_gated_model_directory_of_the_older_layout_loads_and_flies_the_same_commands() {
    let dir = fixture().join("model");
    assert!(!dir.join("policy.json").exists());
    let policy = ComposedPolicy::load(&dir).unwrap();
    let hold = policy.hold.expect("the fixture has a heading hold");
    assert_eq!((hold.gain_per_rad, hold.goal_rad), (2.0, 0.0));
    let gate = policy.gate.as_ref().expect("the fixture is gated");
    assert_eq!(gate.power, 3.0);
    assert!(gate.model.shares_support(&policy.avoid));
    assert_eq!(policy.spec(), Some(&spec()));
    let want: Vec<u32> = expected().iter().map(|r| r.2).collect();
    assert_eq!(want.len(), 72);
    assert_eq!(commands(&policy), want, "bit-identical commands");
    // Some commands are gated holds, some clamped: the fixture exercises every part.
    let distinct: std::collections::BTreeSet<u32> = want.iter().copied().collect();
    assert!(distinct.len() > 40, "{distinct:?}");

    // Saved again it is the new layout, and flies the same.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("p");
    policy.save(&out).unwrap();
    for f in ["policy.json", "avoid/model.json", "gate/model.json"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let back = ComposedPolicy::load(&out).unwrap();
    assert_eq!(commands(&back), want);
    // model.json is the regressor's alone now.
    let json = std::fs::read_to_string(out.join("avoid/model.json")).unwrap();
    for field in ["heading_hold_gain", "gate_power", "\"gate\""] {
        assert!(!json.contains(field), "{field} in {json}");
    }
}

#[test]
fn the_older_layout_names_its_bad_fields() {
    let tmp = tempfile::tempdir().unwrap();
    let copy = |to: &Path| {
        for sub in ["", "gate"] {
            std::fs::create_dir_all(to.join(sub)).unwrap();
            for e in std::fs::read_dir(fixture().join("model").join(sub)).unwrap() {
                let e = e.unwrap();
                if e.file_type().unwrap().is_file() {
                    std::fs::copy(e.path(), to.join(sub).join(e.file_name())).unwrap();
                }
            }
        }
    };
    let dir = tmp.path().join("m");
    copy(&dir);
    let e = load_error_with(
        &dir.join("gate/model.json"),
        "\"gate_power\": 3.0",
        "\"gate_power\": -1.0",
        &dir,
    );
    assert!(
        e.contains("gate_power") && e.contains("gate/model.json"),
        "{e}"
    );
    // The plain model loader knows nothing of flying.
    let e = Model::load(&dir).unwrap_err().to_string();
    assert!(
        e.contains("unknown field `gate`") && e.contains("model.json"),
        "{e}"
    );
}

/// The error loading the policy in `dir` gives after `from` (which `file` must hold) is replaced
/// by `to` in `file`.
fn load_error_with(file: &Path, from: &str, to: &str, dir: &Path) -> String {
    let text = std::fs::read_to_string(file).unwrap();
    assert!(text.contains(from), "{text}");
    std::fs::write(file, text.replace(from, to)).unwrap();
    ComposedPolicy::load(dir).unwrap_err().to_string()
}

/// A gated policy with a hold on synthetic frames, fitted as `sudav dagger` fits one.
fn gated_policy() -> ComposedPolicy {
    gated_policy_of(0.4, 20)
}

/// [`gated_policy`] fitted to the avoidance `0.3 cos(k * frequency)` with `landmarks`.
fn gated_policy_of(frequency: f64, landmarks: usize) -> ComposedPolicy {
    let spec = spec();
    let d = spec.len();
    let mut ws = Workspace::new(&spec).unwrap();
    let mut buf = vec![0.0f32; d];
    let (mut x, mut y, mut free) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..50u64 {
        ws.extract(&frame(k + 100), &mut buf).unwrap();
        x.extend_from_slice(&buf);
        y.push((k as f64 * frequency).cos() * 0.3);
        free.push(0.4 + 0.8 * (k as f64 * 0.2).sin());
    }
    let opts = FitOptions {
        spec: Some(spec),
        landmarks: Some(landmarks),
        lambda: Some(0.02),
        clamp: false,
        ..FitOptions::default()
    };
    let mut fits = KernelRidge::fit_targets(&x, d, &[&y, &free], None, &opts).unwrap();
    let (gate, _) = fits.pop().unwrap();
    let (avoid, _) = fits.pop().unwrap();
    ComposedPolicy {
        avoid: Arc::new(avoid),
        gate: Some(Gate {
            model: Arc::new(gate),
            power: 2.5,
        }),
        hold: Some(HeadingHold {
            gain_per_rad: 1.5,
            goal_rad: 0.25,
            max: Some(0.6),
        }),
        joint: None,
        avoid_gain: 1.0,
    }
}

#[test]
fn the_policy_layout_round_trips_and_a_bare_model_stays_a_model_directory() {
    let policy = gated_policy();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("p");
    policy.save(&dir).unwrap();
    let text = std::fs::read_to_string(dir.join("policy.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["format"], "sudav-policy/1");
    assert_eq!(v["avoid"], "avoid");
    assert_eq!(v["gate"]["model"], "gate");
    assert_eq!(v["gate"]["power"], 2.5);
    assert_eq!(v["hold"]["goal_rad"], 0.25);
    assert_eq!(v["hold"]["max"], 0.6);
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
    let back = ComposedPolicy::load(&dir).unwrap();
    assert_eq!(back.hold, policy.hold);
    assert_eq!(back.gate.as_ref().map(|g| g.power), Some(2.5));
    assert_eq!(commands(&back), commands(&policy));

    // A gated policy cannot be updated with plain labels (its gate has no targets in them).
    let mut p = back.clone();
    let e = p
        .update(&vec![0.0; spec().len()], &[0.1], None)
        .unwrap_err();
    assert!(e.to_string().contains("gated"), "{e}");

    // A bad policy.json names itself and what is wrong.
    let edit = |from: &str, to: &str| {
        std::fs::write(dir.join("policy.json"), text.replace(from, to)).unwrap();
        ComposedPolicy::load(&dir).unwrap_err().to_string()
    };
    let e = edit("sudav-policy/1", "sudav-policy/7");
    assert!(
        e.contains("sudav-policy/7") && e.contains("policy.json"),
        "{e}"
    );
    let e = edit("\"power\": 2.5", "\"power\": 0.0");
    assert!(e.contains("power") && e.contains("policy.json"), "{e}");
    let e = edit("\"max\": 0.6", "\"max\": -0.6");
    assert!(e.contains("max") && e.contains("policy.json"), "{e}");
    std::fs::write(dir.join("policy.json"), &text).unwrap();

    // The avoidance model alone is saved as its bare model directory (over an earlier policy).
    let bare = ComposedPolicy::from(policy.avoid.clone());
    bare.save(&dir).unwrap();
    assert!(!dir.join("policy.json").exists());
    assert!(Model::load(&dir).is_ok());
    let back = ComposedPolicy::load(&dir).unwrap();
    assert!(back.gate.is_none() && back.hold.is_none());
    let mut a = ModelPolicy::new(back).unwrap();
    let mut b = ModelPolicy::new(policy.avoid.clone()).unwrap();
    let f = frame(7);
    assert_eq!(
        a.command_of(&f, Some(0.3)).unwrap(),
        b.command_of(&f, Some(0.3)).unwrap()
    );
}

#[test]
fn an_avoidance_gain_scales_the_avoidance_alone_and_is_kept_in_policy_json() {
    let plain = gated_policy();
    let gained = ComposedPolicy {
        avoid_gain: 1.5,
        ..plain.clone()
    };
    let (mut a, mut b) = (
        ModelPolicy::new(plain.clone()).unwrap(),
        ModelPolicy::new(gained.clone()).unwrap(),
    );
    // Where the heading is unknown the hold is out: the command is 1.5 x the avoidance, clamped.
    // At a known heading the gated hold is added unscaled: the difference is 0.5 x the avoidance.
    let mut turned = 0;
    for k in 0..20 {
        let f = frame(k);
        let yaw = a.yaw_of(&f).unwrap();
        let expected = (1.5 * yaw).clamp(-1.0, 1.0);
        assert!((b.command_of(&f, None).unwrap() - expected).abs() < 1e-6);
        let (ca, cb) = (
            a.command_of(&f, Some(0.4)).unwrap(),
            b.command_of(&f, Some(0.4)).unwrap(),
        );
        if ca.abs() < 0.9 && cb.abs() < 0.9 {
            assert!((cb - ca - 0.5 * yaw).abs() < 1e-5, "{ca} {cb} {yaw}");
            turned += usize::from(yaw.abs() > 0.01);
        }
    }
    assert!(turned > 5, "the frames must ask for some avoidance");

    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("p");
    gained.save(&dir).unwrap();
    let text = std::fs::read_to_string(dir.join("policy.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["avoid_gain"], 1.5);
    assert_eq!(ComposedPolicy::load(&dir).unwrap().avoid_gain, 1.5);
    // A policy flown as fitted writes no gain, and a policy.json without one flies 1.
    plain.save(&dir).unwrap();
    let text = std::fs::read_to_string(dir.join("policy.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert!(v.get("avoid_gain").is_none(), "{text}");
    assert_eq!(ComposedPolicy::load(&dir).unwrap().avoid_gain, 1.0);
    // A bare avoidance model with a gain needs policy.json to carry it.
    let bare = ComposedPolicy {
        avoid_gain: 1.3,
        ..ComposedPolicy::from(plain.avoid.clone())
    };
    bare.save(&dir).unwrap();
    assert!(dir.join("policy.json").is_file());
    assert_eq!(ComposedPolicy::load(&dir).unwrap().avoid_gain, 1.3);
    // A gain that is not a positive number names the file.
    let e = load_error_with(
        &dir.join("policy.json"),
        "\"avoid_gain\": 1.3",
        "\"avoid_gain\": -2.0",
        &dir,
    );
    assert!(
        e.contains("avoidance gain") && e.contains("policy.json"),
        "{e}"
    );
}

#[test]
fn an_ensemble_flies_the_mean_of_its_members_commands_and_round_trips() {
    let a = gated_policy();
    let b = ComposedPolicy {
        avoid_gain: 1.6,
        hold: Some(HeadingHold {
            gain_per_rad: 2.0,
            goal_rad: -0.1,
            max: None,
        }),
        ..gated_policy_of(0.7, 15)
    };
    let c = ComposedPolicy::from(gated_policy_of(0.2, 25).avoid);
    let members = vec![a.clone(), b.clone(), c.clone()];
    let ensemble = FlightPolicy::mean(members.clone()).unwrap();
    // The truth: each member flown on its own, the three commands averaged by hand.
    let mut alone: Vec<ModelPolicy> = members
        .iter()
        .map(|m| ModelPolicy::new(m.clone()).unwrap())
        .collect();
    let mut mean = ModelPolicy::new(ensemble.clone()).unwrap();
    assert_eq!(mean.members(), 3);
    let mut spread = 0.0f32;
    for k in 0..30u64 {
        let f = frame(k);
        for heading in [None, Some(0.5), Some(-1.2)] {
            let each: Vec<f32> = alone
                .iter_mut()
                .map(|p| p.command_of(&f, heading).unwrap())
                .collect();
            let expected = (each[0] + each[1] + each[2]) / 3.0;
            let got = mean.command_of(&f, heading).unwrap();
            assert!((got - expected).abs() < 1e-6, "{got} {expected} {each:?}");
            spread = spread.max((each[0] - each[1]).abs());
        }
    }
    assert!(
        spread > 0.05,
        "the members must disagree for the test to mean something"
    );
    // One member flies its own command, bit for bit.
    let mut one = ModelPolicy::new(FlightPolicy::from(b.clone())).unwrap();
    for k in 0..10u64 {
        let f = frame(k);
        assert_eq!(
            one.command_of(&f, Some(0.3)).unwrap().to_bits(),
            alone[1].command_of(&f, Some(0.3)).unwrap().to_bits()
        );
    }

    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("e");
    // An ensemble replaces a single policy's directory, and a single policy an ensemble's.
    a.save(&dir).unwrap();
    ensemble.save(&dir).unwrap();
    assert!(!dir.join("policy.json").exists());
    let text = std::fs::read_to_string(dir.join("ensemble.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["format"], "sudav-ensemble/1");
    assert_eq!(
        v["members"],
        serde_json::json!(["member-0", "member-1", "member-2"])
    );
    let back = FlightPolicy::load(&dir).unwrap();
    assert_eq!(back.members().len(), 3);
    let mut flown = ModelPolicy::new(back).unwrap();
    for k in 0..10u64 {
        let f = frame(k);
        assert_eq!(
            flown.command_of(&f, Some(0.5)).unwrap().to_bits(),
            mean.command_of(&f, Some(0.5)).unwrap().to_bits()
        );
    }
    // An ensemble flies; it is not one policy to update.
    let e = ComposedPolicy::load(&dir).unwrap_err().to_string();
    assert!(e.contains("ensemble") && e.contains("member-K"), "{e}");
    // A bad ensemble.json names itself and what is wrong.
    let edit = |from: &str, to: &str| {
        assert!(text.contains(from), "{text}");
        std::fs::write(dir.join("ensemble.json"), text.replace(from, to)).unwrap();
        FlightPolicy::load(&dir).unwrap_err().to_string()
    };
    let e = edit("sudav-ensemble/1", "sudav-ensemble/9");
    assert!(
        e.contains("ensemble.json") && e.contains("sudav-ensemble/9"),
        "{e}"
    );
    let e = edit("\"member-2\"", "\"../elsewhere\"");
    assert!(
        e.contains("ensemble.json") && e.contains("../elsewhere"),
        "{e}"
    );
    let e = edit("\"member-2\"", "\"member-7\"");
    assert!(
        e.contains("ensemble.json") && e.contains("member-7: no such directory"),
        "{e}"
    );
    let e = edit("\"members\": [", "\"members\": [\"member-0\"], \"was\": [");
    assert!(e.contains("ensemble.json") && e.contains("was"), "{e}");
    std::fs::write(dir.join("ensemble.json"), &text).unwrap();
    a.save(&dir).unwrap();
    assert!(!dir.join("ensemble.json").exists());
    assert_eq!(commands(&ComposedPolicy::load(&dir).unwrap()), commands(&a));
    // No members make no ensemble.
    assert!(FlightPolicy::mean(Vec::new()).is_err());
}
