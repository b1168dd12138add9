//! Labels per minute of each relabelling mode, from scripted keys with a person's timings:
//! the key scripts drive the real `RelabelState` (its saves are counted, its clock is the
//! script's), on a synthetic 2,000-frame flight (200 m at 0.1 m per frame).
//!
//! ```sh
//! cargo run --example relabel_speed
//! ```
//!
//! The timings are the keystroke-level model's (Card, Moran & Newell 1980): a key 0.2 s, a
//! decision ("mental preparation") 1.35 s; a glance at a frame whose label does not change
//! 0.5 s; in playback a reaction time of 0.3 s, a keyboard auto-repeat of 30 Hz after 0.5 s, and
//! one 2 s replay per 10 s of footage. The flight's true labels are stretches of 10 to 60 frames
//! of one yaw (half of them straight on, the rest +-0.3, +-0.6 or +-1); the model is within 0.1
//! of the truth on 60 % of the stretches and off by 0.4 to 0.8 on the rest.

use std::collections::{BTreeMap, BTreeSet};
use sudav::keys::{Key, KeyEvent, KeyKind};
use sudav::relabel::{Outcome, RelabelState};

const FRAMES: usize = 2000;
const KEY_S: f64 = 0.2;
const DECIDE_S: f64 = 1.35;
const GLANCE_S: f64 = 0.5;
const REACTION_S: f64 = 0.3;
const REPEAT_DELAY_S: f64 = 0.5;
const REPEAT_HZ: f64 = 30.0;

/// A small LCG: the flight is the same on every run.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The true labels and the model's yaw of every frame.
fn flight() -> (Vec<f32>, Vec<f32>) {
    let mut r = Lcg(0x5eed);
    let (mut truth, mut model) = (Vec::new(), Vec::new());
    while truth.len() < FRAMES {
        let len = 10 + (r.next() * 51.0) as usize;
        let yaw: f32 = if r.next() < 0.5 {
            0.0
        } else {
            let m = [0.3, 0.6, 1.0][(r.next() * 3.0) as usize % 3];
            if r.next() < 0.5 {
                -m
            } else {
                m
            }
        };
        let good = r.next() < 0.6;
        for _ in 0..len {
            let off = if good {
                (r.next() as f32 - 0.5) * 0.2
            } else {
                let d = 0.4 + 0.4 * r.next() as f32;
                if r.next() < 0.5 {
                    -d
                } else {
                    d
                }
            };
            truth.push(yaw);
            model.push((yaw + off).clamp(-1.0, 1.0));
        }
    }
    truth.truncate(FRAMES);
    model.truncate(FRAMES);
    (truth, model)
}

/// A run: the state, the script's clock and what was saved.
struct Run {
    s: RelabelState,
    t: f64,
    labels: BTreeMap<usize, f32>,
    keys: usize,
}

impl Run {
    fn new() -> Run {
        Run {
            s: RelabelState::new(FRAMES, BTreeMap::new()),
            t: 0.0,
            labels: BTreeMap::new(),
            keys: 0,
        }
    }

    fn take(&mut self, out: Vec<Outcome>) {
        for o in out {
            if let Outcome::Save { frame, yaw } = o {
                self.labels.insert(frame, yaw);
            }
        }
    }

    /// A key after `think_s` of looking, then the key's own time.
    fn key(&mut self, key: KeyEvent, think_s: f64, model: &[f32]) {
        self.t += think_s + KEY_S;
        self.keys += 1;
        let out = self.s.key_at(&key, self.t, &mut |i| model.get(i).copied());
        self.take(out);
    }

    /// Frame by frame: arrows from the carried-over value to the truth (shift for 0.5 steps),
    /// then Enter; a glance when nothing changes, a decision when it does.
    fn label_frame(&mut self, truth: f32, model: &[f32]) {
        let diff = ((truth - self.s.expert()) * 10.0).round() as i32;
        let think = if diff == 0 { GLANCE_S } else { DECIDE_S };
        let (big, small) = (diff.abs() / 5, diff.abs() % 5);
        let dir = if diff < 0 { Key::Left } else { Key::Right };
        let mut first = true;
        for k in 0..big + small {
            let key = KeyEvent::press(dir);
            let key = if k < big { key.with_shift() } else { key };
            self.key(key, if first { think } else { 0.0 }, model);
            first = false;
        }
        self.key(
            KeyEvent::press(Key::Enter),
            if first { think } else { 0.0 },
            model,
        );
    }

    fn report(&self, name: &str, truth: &[f32]) -> (f64, f64) {
        let n = self.labels.len();
        let sse: f64 = self
            .labels
            .iter()
            .map(|(&i, &y)| f64::from(y - truth[i]).powi(2))
            .sum();
        let per_min = n as f64 / (self.t / 60.0);
        let rmse = (sse / n.max(1) as f64).sqrt();
        println!(
            "| {name} | {n} | {:.1} | {} | {per_min:.0} | {rmse:.3} |",
            self.t / 60.0,
            self.keys
        );
        (per_min, rmse)
    }
}

fn frame_by_frame(truth: &[f32], model: &[f32]) {
    let mut r = Run::new();
    while !r.s.at_end() {
        r.label_frame(truth[r.s.pos()], model);
    }
    r.report("frame by frame (arrows, Enter)", truth);
}

/// Playback at `fps`: the person holds the arrow the frame shown `REACTION_S` ago calls for
/// (none for |yaw| < 0.25, the plain arrow (0.5) below 0.75, shift (1.0) above), with the
/// keyboard's auto-repeat (with `stick`, a joystick at the truth of that frame instead); every
/// 10 s of footage a 2 s replay (`r`) of what was just played.
fn playback(truth: &[f32], model: &[f32], fps: f64, stick: bool) {
    let mut r = Run::new();
    r.s = RelabelState::new(FRAMES, BTreeMap::new()).with_fps(fps);
    r.key(KeyEvent::press(Key::Char(' ')), DECIDE_S, model);
    let dt = 0.01;
    let mut held: Option<(Key, bool, f64, f64)> = None; // key, shift, down at, next press
    let mut next_replay = r.t + 10.0;
    let mut shown: Vec<(f64, usize)> = vec![(r.t, r.s.pos())];
    while r.s.playing() {
        r.t += dt;
        let out = r.s.tick(r.t);
        r.take(out);
        if shown.last().map(|&(_, p)| p) != Some(r.s.pos()) {
            shown.push((r.t, r.s.pos()));
        }
        // The frame the person reacts to: the one shown REACTION_S ago.
        let seen = shown
            .iter()
            .rev()
            .find(|&&(t, _)| t <= r.t - REACTION_S)
            .map_or(shown[0].1, |&(_, p)| p);
        let y = truth[seen];
        if stick && (r.s.held_value(r.t) - y).abs() > 1e-6 {
            r.s.stick(y, r.t);
        }
        let want = match y.abs() {
            a if a < 0.25 => None,
            a => Some((if y < 0.0 { Key::Left } else { Key::Right }, a >= 0.75)),
        };
        let want = if stick { None } else { want };
        match (want, held) {
            (None, _) => held = None,
            (Some((k, sh)), Some((hk, hs, _, _))) if k == hk && sh == hs => {}
            (Some((k, sh)), _) => held = Some((k, sh, r.t, r.t)),
        }
        if let Some((k, sh, down, next)) = held {
            if r.t >= next {
                let kind = if next > down {
                    KeyKind::Repeat
                } else {
                    KeyKind::Press
                };
                let mut ev = KeyEvent::press(k).with_kind(kind);
                if sh {
                    ev = ev.with_shift();
                }
                let out = r.s.key_at(&ev, r.t, &mut |i| model.get(i).copied());
                r.take(out);
                r.keys += usize::from(kind == KeyKind::Press);
                let after = if next > down {
                    1.0 / REPEAT_HZ
                } else {
                    REPEAT_DELAY_S
                };
                held = Some((k, sh, down, next + after));
            }
        }
        if r.t >= next_replay && r.s.playing() {
            let out = r.s.key_at(&KeyEvent::press(Key::Char('r')), r.t, &mut |i| {
                model.get(i).copied()
            });
            r.take(out);
            r.keys += 1;
            next_replay = r.t + 10.0 + 2.0;
            shown.push((r.t, r.s.pos()));
        }
    }
    let how = if stick { "joystick" } else { "held arrows" };
    r.report(&format!("playback at {fps} fps ({how})"), truth);
}

/// Range accept: `m`, `d` to the next frame where the model leaves the last label by more than
/// 0.3, Backspace, `A` (the model's yaw for the stretch), then the frame there by hand.
fn range_accept(truth: &[f32], model: &[f32]) {
    let mut r = Run::new();
    let mut seen = BTreeSet::new();
    while !r.s.at_end() {
        let pos = r.s.pos();
        r.key(KeyEvent::press(Key::Char('m')), 0.0, model);
        r.key(KeyEvent::press(Key::Char('d')), DECIDE_S, model);
        let to = r.s.pos();
        if to == pos {
            // Nothing ahead disagrees: accept to the last frame (j N Enter, A).
            r.key(KeyEvent::press(Key::Char('j')), 0.0, model);
            for c in (FRAMES - 1).to_string().chars() {
                r.key(KeyEvent::press(Key::Char(c)), 0.0, model);
            }
            r.key(KeyEvent::press(Key::Enter), 0.0, model);
            r.key(KeyEvent::press(Key::Char('A')), 0.0, model);
            break;
        }
        if to > pos + 1 {
            r.key(KeyEvent::press(Key::Backspace), 0.0, model);
            r.key(KeyEvent::press(Key::Char('A')), DECIDE_S, model);
        } else {
            r.key(KeyEvent::press(Key::Backspace), 0.0, model);
            r.key(KeyEvent::press(Key::Char('m')), 0.0, model); // clears the mark
        }
        // The disagreeing frame and those after it until the model agrees again, by hand.
        r.label_frame(truth[r.s.pos()], model);
        while !r.s.at_end() && (model[r.s.pos()] - truth[r.s.pos()]).abs() > 0.3 {
            r.label_frame(truth[r.s.pos()], model);
        }
        if !seen.insert(r.s.pos()) {
            break;
        }
    }
    r.report(
        "range accept (m, d, Backspace, A; by hand where the model is off)",
        truth,
    );
}

fn main() {
    let (truth, model) = flight();
    println!("| mode | frames labelled | minutes | key presses | labels / min | RMSE vs truth |");
    println!("| --- | ---: | ---: | ---: | ---: | ---: |");
    frame_by_frame(&truth, &model);
    for fps in [2.0, 5.0, 10.0, 15.0] {
        playback(&truth, &model, fps, false);
    }
    for fps in [5.0, 15.0] {
        playback(&truth, &model, fps, true);
    }
    range_accept(&truth, &model);
}
