//! Relabelling a whole flight quickly: slowed playback, range operations and jumps, on top of
//! the frame-by-frame keys of [`RelabelState::key`].
//!
//! **Slowed playback** (Ross et al.'s way): space (or `p`) plays the frames at
//! [`RelabelState::fps`]; each frame is labelled, when playback leaves it, with the value held at
//! that instant. Terminals send no key releases, only presses and auto-repeats, so a held arrow is
//! a stream of presses: an arrow counts as *held* for [`HOLD_FIRST_S`] after its first press
//! (the keyboard's delay before auto-repeat) and, once repeats come, for [`HOLD_REPEAT_S`] after
//! the latest one (a source that reports releases ends it at the release). While left (right)
//! is held the value is `-turn` (`+turn`); shift makes it full scale; with no arrow held it is
//! the joystick's axis, or 0 (straight on). Up / down change `turn` by 0.1. `[` / `]` slow down / speed up, Backspace pauses and steps back, `r` replays
//! the last [`REPLAY_S`] seconds of playback (relabelling them), space pauses.
//!
//! **Ranges and jumps** (playing or not): `m` marks the current frame; `A` accepts the model's
//! yaw for every frame from the mark to the current one, `K` keeps the expert's current yaw for
//! them; `c` jumps to the crash frame, `u` to the next unlabelled frame, `d` to the next frame
//! where the model and the label in force there (the nearest label at or before it, else the
//! expert's yaw) differ by more than [`RelabelState::disagreement`].
//!
//! Everything is driven by [`RelabelState::key_at`] and [`RelabelState::tick`] with the caller's
//! clock, so it is tested without a terminal. [`RelabelState::key`] is unchanged: a caller that
//! drives only it (a scripted labeller) gets the frame-by-frame keys exactly as before.

use super::{round2, Entry, Outcome, RelabelState};
use crate::keys::{Key, KeyEvent, KeyKind};

/// Seconds an arrow counts as held after its first press (covers the auto-repeat delay).
pub const HOLD_FIRST_S: f64 = 0.6;
/// Seconds an arrow counts as held after an auto-repeat (a longer gap means it is up).
pub const HOLD_REPEAT_S: f64 = 0.15;
/// Seconds of playback that `r` replays.
pub const REPLAY_S: f64 = 2.0;
/// The playback rates `[` and `]` step through, frames per second.
pub const FPS_STEPS: [f64; 9] = [1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 15.0, 20.0, 30.0];
/// The slowest and fastest playback rate, frames per second.
pub const FPS_RANGE: (f64, f64) = (0.5, 30.0);
/// The default playback rate, frames per second.
pub const DEFAULT_FPS: f64 = 5.0;
/// The default turn of a held arrow in playback.
pub const DEFAULT_TURN: f32 = 0.5;
/// The default disagreement threshold of `d`.
pub const DEFAULT_DISAGREEMENT: f32 = 0.3;

/// The playback part of the state.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Playback {
    pub(super) playing: bool,
    pub(super) fps: f64,
    /// When the current frame is left (playing).
    next_s: f64,
    /// The held arrow: direction (-1 / +1), full scale, first press and latest press times.
    arrow: Option<Arrow>,
    /// The joystick axis, if a stick moved.
    pub(super) stick: Option<f32>,
    pub(super) turn: f32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Arrow {
    dir: f32,
    full: bool,
    first_s: f64,
    last_s: f64,
}

impl Arrow {
    fn held_at(&self, t_s: f64) -> bool {
        let hold = if self.last_s > self.first_s {
            HOLD_REPEAT_S
        } else {
            HOLD_FIRST_S
        };
        t_s < self.last_s + hold
    }
}

impl Default for Playback {
    fn default() -> Self {
        Playback {
            playing: false,
            fps: DEFAULT_FPS,
            next_s: 0.0,
            arrow: None,
            stick: None,
            turn: DEFAULT_TURN,
        }
    }
}

/// The frames from `a` to `b` in order, both included.
fn span(a: usize, b: usize) -> std::ops::RangeInclusive<usize> {
    a.min(b)..=a.max(b)
}

impl RelabelState {
    /// The same state with the crash frame (`c` jumps there) set.
    pub fn with_crash(mut self, crash: Option<usize>) -> Self {
        self.crash = crash.filter(|&c| c < self.n);
        self
    }

    /// The same state playing back at `fps` frames per second (clamped to [`FPS_RANGE`]).
    pub fn with_fps(mut self, fps: f64) -> Self {
        self.play.fps = clamp_fps(fps);
        self
    }

    /// The same state with the threshold of `d` (the model against the label in force).
    pub fn with_disagreement(mut self, threshold: f32) -> Self {
        self.disagree = if threshold.is_finite() {
            threshold.abs()
        } else {
            DEFAULT_DISAGREEMENT
        };
        self
    }

    /// Whether playback is running.
    pub fn playing(&self) -> bool {
        self.play.playing
    }
    /// The playback rate, frames per second.
    pub fn fps(&self) -> f64 {
        self.play.fps
    }
    /// The yaw a held arrow gives in playback (shift: full scale).
    pub fn turn(&self) -> f32 {
        self.play.turn
    }
    /// The threshold of the disagreement jump.
    pub fn disagreement(&self) -> f32 {
        self.disagree
    }
    /// The marked frame (the start of a range), if any.
    pub fn mark(&self) -> Option<usize> {
        self.mark
    }
    /// The frame where the flight crashed, if known.
    pub fn crash(&self) -> Option<usize> {
        self.crash
    }

    /// The playback value at `t_s`: a held arrow's turn, else the stick, else 0.
    pub fn held_value(&self, t_s: f64) -> f32 {
        match self.play.arrow {
            Some(a) if a.held_at(t_s) => a.dir * if a.full { 1.0 } else { self.play.turn },
            _ => self.play.stick.unwrap_or(0.0),
        }
    }

    /// The joystick's axis moved to `yaw` at `t_s`: in playback it is the value while no arrow
    /// is held; paused, it sets the expert's yaw (to 0.01).
    pub fn stick(&mut self, yaw: f32, t_s: f64) {
        let yaw = if yaw.is_finite() {
            yaw.clamp(-1.0, 1.0)
        } else {
            0.0
        };
        self.play.stick = Some(yaw);
        if self.play.playing {
            self.expert = self.held_value(t_s);
        } else {
            self.expert = round2(yaw);
        }
    }

    /// Starts playback at `t_s` from the current frame (from its start when past the end).
    pub fn play(&mut self, t_s: f64) {
        if self.n == 0 {
            return;
        }
        if self.at_end {
            self.at_end = false;
        }
        self.play.playing = true;
        self.play.next_s = t_s + 1.0 / self.play.fps;
        self.entry = Entry::None;
        self.expert = self.held_value(t_s);
        self.message = format!("playing at {} fps: space pauses", fmt_fps(self.play.fps));
    }

    /// Pauses playback (the current frame keeps no new label).
    pub fn pause(&mut self) {
        if self.play.playing {
            self.play.playing = false;
            self.message = format!("paused at frame {}", self.pos);
        }
    }

    /// Advances playback to `t_s`: every frame whose display time is over is labelled with the
    /// value held when it is left, and the next one is shown. At most a second of frames is
    /// caught up at once (a stalled caller does not label a stretch with one stale value).
    pub fn tick(&mut self, t_s: f64) -> Vec<Outcome> {
        let mut out = Vec::new();
        if !self.play.playing {
            return out;
        }
        let period = 1.0 / self.play.fps;
        if t_s - self.play.next_s > 1.0 {
            self.play.next_s = t_s - 1.0;
        }
        while self.play.playing && t_s >= self.play.next_s {
            let leave_s = self.play.next_s;
            let yaw = self.held_value(leave_s);
            let last = self.pos + 1 >= self.n;
            out.push(self.save(yaw));
            self.play.next_s += period;
            if last {
                self.play.playing = false;
                self.message = format!("playback reached the last frame; {}", self.message);
            }
        }
        if self.play.playing {
            self.expert = self.held_value(t_s);
        }
        out
    }

    /// Handles a key at `t_s` with the playback, range and jump keys as well as those of
    /// [`RelabelState::key`] (which it calls for them, with `model(pos)`); `model(i)` is the
    /// model's yaw for frame `i`. Returns the labels to append (and a quit).
    pub fn key_at(
        &mut self,
        key: &KeyEvent,
        t_s: f64,
        model: &mut dyn FnMut(usize) -> Option<f32>,
    ) -> Vec<Outcome> {
        let typing = self.entry != Entry::None;
        if key.kind == KeyKind::Release && self.play.playing && !typing {
            // A source that reports releases (not a plain terminal) ends the hold at once.
            let dir = match key.key {
                Key::Left => -1.0,
                Key::Right => 1.0,
                _ => 0.0,
            };
            if self.play.arrow.is_some_and(|a| a.dir == dir) {
                self.play.arrow = None;
                self.expert = self.held_value(t_s);
            }
            return Vec::new();
        }
        if key.kind == KeyKind::Release || self.n == 0 || typing || key.ctrl {
            return vec![self.key(key, model(self.pos))];
        }
        match key.key {
            Key::Char(' ') | Key::Char('p') => {
                if self.play.playing {
                    self.pause();
                } else {
                    self.play(t_s);
                }
            }
            Key::Char('[') => self.step_fps(-1, t_s),
            Key::Char(']') => self.step_fps(1, t_s),
            Key::Up => self.step_turn(0.1),
            Key::Down => self.step_turn(-0.1),
            Key::Char('m') => {
                if self.mark == Some(self.pos) {
                    self.mark = None;
                    self.message = "mark cleared".into();
                } else {
                    self.mark = Some(self.pos);
                    self.message = format!("marked frame {}: A accepts, K keeps", self.pos);
                }
            }
            Key::Char('A') => {
                return self.range_from_mark(|s, a, b| s.accept_model_range(a, b, model))
            }
            Key::Char('K') => {
                let yaw = self.expert;
                return self.range_from_mark(|s, a, b| s.keep_range(a, b, yaw));
            }
            Key::Char('c') => self.jump_crash(t_s),
            Key::Char('u') => self.jump_unlabelled(t_s),
            Key::Char('d') => self.jump_disagreement(t_s, model),
            Key::Char('r') => self.replay(t_s),
            Key::Left | Key::Right if self.play.playing => {
                let dir = if key.key == Key::Left { -1.0 } else { 1.0 };
                let arrow = match self.play.arrow {
                    Some(a) if a.dir == dir && a.full == key.shift && a.held_at(t_s) => {
                        Arrow { last_s: t_s, ..a }
                    }
                    _ => Arrow {
                        dir,
                        full: key.shift,
                        first_s: t_s,
                        last_s: t_s,
                    },
                };
                self.play.arrow = Some(arrow);
                self.expert = self.held_value(t_s);
            }
            Key::Backspace if self.play.playing => {
                self.pause();
                if self.pos > 0 {
                    self.go_to(self.pos - 1);
                }
                self.message = format!("paused, back to frame {}", self.pos);
            }
            Key::Char('q') => return vec![Outcome::Quit],
            Key::Char('?') => self.help = !self.help,
            _ if self.play.playing => {
                self.message = "playing: space pauses".into();
            }
            _ => return vec![self.key(key, model(self.pos))],
        }
        Vec::new()
    }

    fn range_from_mark(
        &mut self,
        f: impl FnOnce(&mut Self, usize, usize) -> Vec<Outcome>,
    ) -> Vec<Outcome> {
        match self.mark {
            Some(m) => {
                self.pause();
                let out = f(self, m, self.pos);
                self.mark = None;
                out
            }
            None => {
                self.message = "no mark: m marks the first frame of the range".into();
                Vec::new()
            }
        }
    }

    /// Labels the frames from `a` to `b` (both included, either order) with the model's yaw
    /// (frames without one are left alone) and goes to the frame after them.
    pub fn accept_model_range(
        &mut self,
        a: usize,
        b: usize,
        model: &mut dyn FnMut(usize) -> Option<f32>,
    ) -> Vec<Outcome> {
        let yaws: Vec<(usize, Option<f32>)> = span(a, b)
            .filter(|&i| i < self.n)
            .map(|i| (i, model(i)))
            .collect();
        let missing = yaws.iter().filter(|(_, y)| y.is_none()).count();
        let out = self.label_range(yaws.into_iter().filter_map(|(i, y)| y.map(|y| (i, y))));
        if missing > 0 {
            self.message = format!("{}; {missing} without a model yaw", self.message);
        }
        out
    }

    /// Labels the frames from `a` to `b` (both included, either order) with `yaw` and goes to
    /// the frame after them.
    pub fn keep_range(&mut self, a: usize, b: usize, yaw: f32) -> Vec<Outcome> {
        let n = self.n;
        self.label_range(span(a, b).filter(|&i| i < n).map(|i| (i, yaw)))
    }

    fn label_range(&mut self, labels: impl Iterator<Item = (usize, f32)>) -> Vec<Outcome> {
        let mut out = Vec::new();
        let mut last = None;
        for (frame, yaw) in labels {
            let yaw = yaw.clamp(-1.0, 1.0);
            self.labels.insert(frame, yaw);
            self.expert = yaw;
            out.push(Outcome::Save { frame, yaw });
            last = Some(frame);
        }
        match (out.first(), last) {
            (Some(Outcome::Save { frame: first, .. }), Some(last)) => {
                self.message = format!("frames {first}..{last}: {} labels saved", out.len());
                self.go_to(last);
                self.advance();
            }
            _ => self.message = "no frame labelled".into(),
        }
        out
    }

    /// Jumps to the crash frame (playback, if running, goes on from there).
    pub fn jump_crash(&mut self, t_s: f64) {
        match self.crash {
            Some(c) => {
                self.jump(c, t_s);
                self.message = format!("frame {c}: the flight crashed here");
            }
            None => self.message = "no crash in this flight".into(),
        }
    }

    /// Jumps to the next frame without a label (from the start again past the last frame).
    pub fn jump_unlabelled(&mut self, t_s: f64) {
        let from = if self.at_end { self.n } else { self.pos + 1 };
        let next = (from..self.n)
            .chain(0..from.min(self.n))
            .find(|i| !self.labels.contains_key(i));
        match next {
            Some(i) => {
                self.jump(i, t_s);
                self.message = format!("frame {i}: the next unlabelled one");
            }
            None => self.message = "every frame is labelled".into(),
        }
    }

    /// Jumps to the next frame after the current one where the model's yaw and the label in
    /// force there (the nearest label at or before it, else the expert's yaw) differ by more
    /// than the threshold.
    pub fn jump_disagreement(&mut self, t_s: f64, model: &mut dyn FnMut(usize) -> Option<f32>) {
        let mut found = None;
        for i in self.pos + 1..self.n {
            let Some(m) = model(i) else { continue };
            let reference = self
                .labels
                .range(..=i)
                .next_back()
                .map_or(self.expert, |(_, &y)| y);
            if (m - reference).abs() > self.disagree {
                found = Some((i, m, reference));
                break;
            }
        }
        match found {
            Some((i, m, r)) => {
                self.jump(i, t_s);
                self.message = format!(
                    "frame {i}: model {m:+.2} against {r:+.2} (more than {:.2} apart)",
                    self.disagree
                );
            }
            None => {
                self.message = format!(
                    "no frame ahead where the model and the label differ by more than {:.2}",
                    self.disagree
                )
            }
        }
    }

    fn jump(&mut self, i: usize, t_s: f64) {
        self.go_to(i);
        if self.play.playing {
            self.play.next_s = t_s + 1.0 / self.play.fps;
        }
    }

    /// Goes back [`REPLAY_S`] seconds of playback (at the current rate) and plays from there.
    pub fn replay(&mut self, t_s: f64) {
        let back = ((REPLAY_S * self.play.fps).round() as usize).max(1);
        let from = if self.at_end {
            self.n.saturating_sub(back)
        } else {
            self.pos.saturating_sub(back)
        };
        self.go_to(from);
        self.play(t_s);
        self.message = format!(
            "replaying from frame {from} at {} fps",
            fmt_fps(self.play.fps)
        );
    }

    fn step_fps(&mut self, dir: i32, t_s: f64) {
        let f = self.play.fps;
        let next = if dir > 0 {
            FPS_STEPS.iter().copied().find(|&s| s > f + 1e-9)
        } else {
            FPS_STEPS.iter().rev().copied().find(|&s| s < f - 1e-9)
        };
        if let Some(fps) = next {
            self.play.fps = fps;
            if self.play.playing {
                self.play.next_s = self.play.next_s.min(t_s + 1.0 / fps);
            }
        }
        self.message = format!("playback at {} fps", fmt_fps(self.play.fps));
    }

    fn step_turn(&mut self, delta: f32) {
        self.play.turn = round2((self.play.turn + delta).clamp(0.1, 1.0));
        self.message = format!("a held arrow plays \u{b1}{:.1}", self.play.turn);
    }
}

fn clamp_fps(fps: f64) -> f64 {
    if fps.is_finite() {
        fps.clamp(FPS_RANGE.0, FPS_RANGE.1)
    } else {
        DEFAULT_FPS
    }
}

fn fmt_fps(fps: f64) -> String {
    if fps.fract() == 0.0 {
        format!("{fps:.0}")
    } else {
        format!("{fps:.1}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn press(k: Key) -> KeyEvent {
        KeyEvent::press(k)
    }

    /// Runs `script` (time, key) with a tick every 10 ms until `until_s`; returns the saves.
    fn drive(
        s: &mut RelabelState,
        script: &[(f64, KeyEvent)],
        until_s: f64,
        model: &mut dyn FnMut(usize) -> Option<f32>,
    ) -> Vec<(usize, f32)> {
        let mut saves = Vec::new();
        let mut keys = script.iter().peekable();
        let record = |o: Vec<Outcome>, saves: &mut Vec<(usize, f32)>| {
            for o in o {
                if let Outcome::Save { frame, yaw } = o {
                    saves.push((frame, yaw));
                }
            }
        };
        let steps = (until_s * 100.0).round() as usize;
        for k in 0..=steps {
            let t = k as f64 / 100.0;
            while let Some((tk, key)) = keys.next_if(|(tk, _)| *tk <= t) {
                let o = s.key_at(key, *tk, model);
                record(o, &mut saves);
            }
            let o = s.tick(t);
            record(o, &mut saves);
        }
        saves
    }

    fn none(_: usize) -> Option<f32> {
        None
    }

    #[test]
    fn playback_labels_each_frame_with_the_value_held_when_it_is_left() {
        let mut s = RelabelState::new(20, BTreeMap::new()).with_fps(4.0);
        let mut script = vec![(0.0, press(Key::Char(' '))), (0.30, press(Key::Right))];
        // Auto-repeat after a 0.5 s delay, every 50 ms until 1.30 s: held until 1.45 s.
        for k in 0..=10 {
            let t = 0.80 + 0.05 * f64::from(k);
            script.push((t, press(Key::Right).with_kind(KeyKind::Repeat)));
        }
        // One shifted press at 2.05 s: held (full scale) until 2.65 s.
        script.push((2.05, press(Key::Left).with_shift()));
        let saves = drive(&mut s, &script, 2.9, &mut none);
        // Frame k is left at (k + 1) * 0.25 s.
        let want = [0.0, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0, 0.0, -1.0, -1.0, 0.0];
        let got: Vec<f32> = saves.iter().map(|&(_, y)| y).collect();
        assert_eq!(got, want);
        assert_eq!(
            saves.iter().map(|&(f, _)| f).collect::<Vec<_>>(),
            (0..11).collect::<Vec<_>>()
        );
        assert_eq!(s.pos(), 11);
        assert!(s.playing());
        assert_eq!(s.labelled(), 11);
    }

    #[test]
    fn the_stick_is_the_value_when_no_arrow_is_held_and_turn_is_adjustable() {
        let mut s = RelabelState::new(10, BTreeMap::new()).with_fps(4.0);
        s.key_at(&press(Key::Up), 0.0, &mut none);
        assert_eq!(s.turn(), 0.6);
        s.play(0.0);
        s.stick(-0.3, 0.1);
        assert_eq!(
            s.tick(0.25),
            vec![Outcome::Save {
                frame: 0,
                yaw: -0.3
            }]
        );
        s.key_at(&press(Key::Right), 0.3, &mut none);
        assert_eq!(s.tick(0.5), vec![Outcome::Save { frame: 1, yaw: 0.6 }]);
        assert_eq!(s.held_value(0.3 + HOLD_FIRST_S), -0.3, "back to the stick");
        s.key_at(
            &press(Key::Right).with_kind(KeyKind::Release),
            0.55,
            &mut none,
        );
        assert_eq!(s.held_value(0.56), -0.3, "a release ends the hold");
        // Paused, the stick sets the expert's yaw (to 0.01), and Enter saves it.
        s.key_at(&press(Key::Char(' ')), 0.6, &mut none);
        s.stick(0.456, 0.7);
        assert_eq!(s.expert(), 0.46);
        assert_eq!(
            s.key_at(&press(Key::Enter), 0.8, &mut none),
            vec![Outcome::Save {
                frame: 2,
                yaw: 0.46
            }]
        );
    }

    #[test]
    fn pause_step_back_replay_and_rates() {
        let mut s = RelabelState::new(30, BTreeMap::new()).with_fps(4.0);
        s.play(0.0);
        assert_eq!(s.tick(1.0).len(), 4, "frames 0..3 left at 0.25 .. 1.0 s");
        assert_eq!(s.pos(), 4);
        s.key_at(&press(Key::Backspace), 1.1, &mut none);
        assert!(!s.playing());
        assert_eq!(s.pos(), 3);
        assert!(s.tick(5.0).is_empty(), "paused: no labels");
        // `]` then `[` `[`: 4 is between the steps 3 and 5.
        s.key_at(&press(Key::Char(']')), 5.0, &mut none);
        assert_eq!(s.fps(), 5.0);
        s.key_at(&press(Key::Char('[')), 5.0, &mut none);
        s.key_at(&press(Key::Char('[')), 5.0, &mut none);
        assert_eq!(s.fps(), 2.0);
        // Replay: 2 s at 2 fps = 4 frames back from frame 3 is frame 0, playing again.
        s.key_at(&press(Key::Char('r')), 6.0, &mut none);
        assert!(s.playing());
        assert_eq!(s.pos(), 0);
        let saves = s.tick(7.0);
        assert_eq!(
            saves,
            vec![
                Outcome::Save { frame: 0, yaw: 0.0 },
                Outcome::Save { frame: 1, yaw: 0.0 }
            ]
        );
        // Catching up after a stall labels at most a second of frames.
        let mut s = RelabelState::new(100, BTreeMap::new()).with_fps(4.0);
        s.play(0.0);
        assert_eq!(s.tick(10.0).len(), 5, "left at 9, 9.25, 9.5, 9.75, 10 s");
        // Playback stops after the last frame.
        let mut s = RelabelState::new(3, BTreeMap::new()).with_fps(4.0);
        s.play(0.0);
        assert_eq!(s.tick(2.0).len(), 3);
        assert!(!s.playing());
        assert!(s.at_end());
    }

    #[test]
    fn range_accept_and_keep_from_the_mark() {
        let mut model = |i: usize| Some(i as f32 / 10.0);
        let mut s = RelabelState::new(10, BTreeMap::new());
        s.key_at(&press(Key::Char('A')), 0.0, &mut model);
        assert!(s.message().contains("no mark"));
        for c in ['j', '2'] {
            s.key_at(&press(Key::Char(c)), 0.0, &mut model);
        }
        s.key_at(&press(Key::Enter), 0.0, &mut model);
        s.key_at(&press(Key::Char('m')), 0.0, &mut model);
        assert_eq!(s.mark(), Some(2));
        for c in ['j', '5'] {
            s.key_at(&press(Key::Char(c)), 0.0, &mut model);
        }
        s.key_at(&press(Key::Enter), 0.0, &mut model);
        let out = s.key_at(&press(Key::Char('A')), 0.0, &mut model);
        let want: Vec<Outcome> = (2..=5)
            .map(|frame| Outcome::Save {
                frame,
                yaw: frame as f32 / 10.0,
            })
            .collect();
        assert_eq!(out, want);
        assert_eq!(s.pos(), 6);
        assert_eq!(s.mark(), None);
        // Keep: the expert's yaw (0.5, carried over, +0.1) for frames 6..=8, marked backwards.
        s.key_at(&press(Key::Right), 0.0, &mut model);
        for c in ['j', '8'] {
            s.key_at(&press(Key::Char(c)), 0.0, &mut model);
        }
        s.key_at(&press(Key::Enter), 0.0, &mut model);
        s.key_at(&press(Key::Char('m')), 0.0, &mut model);
        s.key_at(&press(Key::Backspace), 0.0, &mut model);
        s.key_at(&press(Key::Backspace), 0.0, &mut model);
        let out = s.key_at(&press(Key::Char('K')), 0.0, &mut model);
        assert_eq!(out.len(), 3);
        for (o, frame) in out.iter().zip(6..) {
            assert_eq!(*o, Outcome::Save { frame, yaw: 0.6 });
        }
        assert_eq!(s.pos(), 9);
        assert_eq!(s.labelled(), 7);
        // Frames without a model yaw are left alone.
        let mut s = RelabelState::new(5, BTreeMap::new());
        let mut odd = |i: usize| (i % 2 == 1).then_some(-0.2);
        assert_eq!(s.accept_model_range(4, 0, &mut odd).len(), 2);
        assert!(s.message().contains("3 without a model yaw"));
        assert_eq!(s.label(1), Some(-0.2));
        assert_eq!(s.label(2), None);
    }

    #[test]
    fn jumps_to_the_crash_the_unlabelled_and_the_disagreement() {
        let labels: BTreeMap<usize, f32> = [(0, 0.0), (1, 0.0), (2, 0.0), (5, 0.0)].into();
        let mut s = RelabelState::new(8, labels).with_crash(Some(7));
        assert_eq!(s.pos(), 3);
        let keys = |s: &mut RelabelState, c: char, m: &mut dyn FnMut(usize) -> Option<f32>| {
            s.key_at(&press(Key::Char(c)), 0.0, m);
            s.pos()
        };
        assert_eq!(keys(&mut s, 'c', &mut none), 7);
        assert_eq!(keys(&mut s, 'u', &mut none), 3, "wraps around");
        assert_eq!(keys(&mut s, 'u', &mut none), 4);
        assert_eq!(keys(&mut s, 'u', &mut none), 6, "5 is labelled");
        // Disagreement: model 0, 0.1, 0.2, 0.5, 0.5, 0.9, ...; labels 0 at 0..2 and 5, and the
        // expert's 0 elsewhere; threshold 0.3.
        let table = [0.0, 0.1, 0.2, 0.5, 0.5, 0.9, 0.1, 0.45];
        let mut model = |i: usize| table.get(i).copied();
        s.key_at(&press(Key::Char('j')), 0.0, &mut model);
        s.key_at(&press(Key::Char('0')), 0.0, &mut model);
        s.key_at(&press(Key::Enter), 0.0, &mut model);
        assert_eq!(keys(&mut s, 'd', &mut model), 3);
        // Label frame 3 with 0.5: frame 4 agrees with it, frame 5 against the 0 there (0.9).
        let o = s.keep_range(3, 3, 0.5);
        assert_eq!(o, vec![Outcome::Save { frame: 3, yaw: 0.5 }]);
        assert_eq!(s.pos(), 4);
        s.key_at(&press(Key::Backspace), 0.0, &mut model);
        assert_eq!(keys(&mut s, 'd', &mut model), 5);
        // Frame 7 (0.45) against the 0 of frame 5, which is in force there.
        assert_eq!(keys(&mut s, 'd', &mut model), 7);
        assert_eq!(keys(&mut s, 'd', &mut model), 7);
        assert!(s.message().contains("no frame ahead"));
        let mut s = RelabelState::new(3, BTreeMap::new());
        assert_eq!(keys(&mut s, 'c', &mut none), 0);
        assert!(s.message().contains("no crash"));
    }

    #[test]
    fn paused_the_frame_keys_act_exactly_as_key_does() {
        // The same script through key() and key_at(): the same outcomes and states.
        let script = [
            press(Key::Right),
            press(Key::Right).with_shift(),
            press(Key::Enter),
            press(Key::Left),
            press(Key::Char('s')),
            press(Key::Char('a')),
            press(Key::Backspace),
            press(Key::Char('-')),
            press(Key::Char('0')),
            press(Key::Char('.')),
            press(Key::Char('3')),
            press(Key::Enter),
            press(Key::Char('j')),
            press(Key::Char('1')),
            press(Key::Enter),
            press(Key::Enter),
            press(Key::Char('c')).with_ctrl(),
        ];
        let labels: BTreeMap<usize, f32> = [(0, 0.2)].into();
        let mut a = RelabelState::new(6, labels.clone());
        let mut b = RelabelState::new(6, labels);
        for key in &script {
            let model = Some(0.35);
            let oa = a.key(key, model);
            let ob = b.key_at(key, 0.0, &mut |_| model);
            assert_eq!(vec![oa], ob, "{key:?}");
            assert_eq!(
                (a.pos(), a.expert(), a.labelled()),
                (b.pos(), b.expert(), b.labelled())
            );
        }
    }
}
