//! The frame-by-frame relabelling interface as a state machine: keys in, labels out.
//!
//! `cli/relabel.rs` shows the state (frame, the model's and the expert's bars, progress) and
//! appends every [`Outcome::Save`] to `labels.csv` at once. Keys: left/right change the expert's
//! yaw by 0.1 (shift 0.5), digits (with `-` and `.`) type a value, Enter saves the expert's yaw
//! and goes on, `a` accepts the model's yaw, `s` skips, Backspace goes back one frame, `j N`
//! Enter jumps, `q` quits, `?` shows the keys, Esc cancels typing.
//!
//! [`fast`] adds, through [`RelabelState::key_at`] and [`RelabelState::tick`], slowed playback
//! (the held arrow or the joystick is the label), range operations and jumps.

pub mod fast;

pub mod scripted;

use crate::keys::{Key, KeyEvent, KeyKind};
use std::collections::BTreeMap;

pub use fast::{DEFAULT_DISAGREEMENT, DEFAULT_FPS, FPS_STEPS};

/// What the caller must do after a key.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// Nothing beyond redrawing.
    Nothing,
    /// Append this label now (the state already counts it and moved on).
    Save {
        /// The frame labelled.
        frame: usize,
        /// The label.
        yaw: f32,
    },
    /// Quit (every label is already saved).
    Quit,
}

/// Text being typed.
#[derive(Clone, Debug, PartialEq)]
pub enum Entry {
    /// Not typing.
    None,
    /// A yaw value (digits, `-`, `.`).
    Value(String),
    /// A frame number after `j`.
    Jump(String),
}

/// The relabelling state of one session.
#[derive(Clone, Debug)]
pub struct RelabelState {
    n: usize,
    pos: usize,
    expert: f32,
    entry: Entry,
    help: bool,
    at_end: bool,
    message: String,
    labels: BTreeMap<usize, f32>,
    mark: Option<usize>,
    crash: Option<usize>,
    disagree: f32,
    play: fast::Playback,
}

impl RelabelState {
    /// A state for `n` frames with the labels already saved, at the first unlabelled frame.
    pub fn new(n: usize, labels: BTreeMap<usize, f32>) -> Self {
        let first = (0..n).find(|i| !labels.contains_key(i));
        let mut s = RelabelState {
            n,
            pos: 0,
            expert: 0.0,
            entry: Entry::None,
            help: false,
            at_end: false,
            message: String::new(),
            labels,
            mark: None,
            crash: None,
            disagree: DEFAULT_DISAGREEMENT,
            play: fast::Playback::default(),
        };
        match first {
            Some(i) => {
                // Start from the label just before, as if the frames had been labelled in a row.
                if let Some(prev) = i.checked_sub(1).and_then(|p| s.labels.get(&p)) {
                    s.expert = *prev;
                }
                s.go_to(i);
                if i > 0 {
                    s.message = format!("resumed at frame {i}, the first unlabelled one");
                }
            }
            None => {
                s.go_to(0);
                s.message = "every frame is labelled already".into();
            }
        }
        s
    }

    /// The current frame.
    pub fn pos(&self) -> usize {
        self.pos
    }
    /// The frame count.
    pub fn frames(&self) -> usize {
        self.n
    }
    /// The expert's yaw being edited.
    pub fn expert(&self) -> f32 {
        self.expert
    }
    /// The saved label of a frame.
    pub fn label(&self, i: usize) -> Option<f32> {
        self.labels.get(&i).copied()
    }
    /// How many frames have a label.
    pub fn labelled(&self) -> usize {
        self.labels.len()
    }
    /// What is being typed.
    pub fn entry(&self) -> &Entry {
        &self.entry
    }
    /// Whether the key help is shown.
    pub fn help(&self) -> bool {
        self.help
    }
    /// Whether the last frame was passed (nothing left ahead).
    pub fn at_end(&self) -> bool {
        self.at_end
    }
    /// The last message for the status line.
    pub fn message(&self) -> &str {
        &self.message
    }

    fn go_to(&mut self, i: usize) {
        self.pos = i.min(self.n.saturating_sub(1));
        self.at_end = false;
        // A frame's saved label, else the value carried over from the last frame.
        if let Some(&y) = self.labels.get(&self.pos) {
            self.expert = y;
        }
    }

    fn advance(&mut self) {
        if self.pos + 1 < self.n {
            self.go_to(self.pos + 1);
        } else {
            self.at_end = true;
            self.message = "last frame done: Backspace goes back, j N jumps, q quits".into();
        }
    }

    fn save(&mut self, yaw: f32) -> Outcome {
        let yaw = yaw.clamp(-1.0, 1.0);
        let frame = self.pos;
        self.labels.insert(frame, yaw);
        self.expert = yaw;
        self.message = format!("frame {frame}: saved {yaw:+.2}");
        self.advance();
        Outcome::Save { frame, yaw }
    }

    /// Handles a key; `model` is the model's yaw for the current frame, if there is one.
    pub fn key(&mut self, key: &KeyEvent, model: Option<f32>) -> Outcome {
        if key.kind == KeyKind::Release || self.n == 0 {
            return if key.key == Key::Char('q') {
                Outcome::Quit
            } else {
                Outcome::Nothing
            };
        }
        if key.key == Key::Char('c') && key.ctrl {
            return Outcome::Quit;
        }
        match std::mem::replace(&mut self.entry, Entry::None) {
            Entry::Value(mut text) => return self.typing_value(key, &mut text),
            Entry::Jump(mut text) => return self.typing_jump(key, &mut text),
            Entry::None => {}
        }
        let step = if key.shift { 0.5 } else { 0.1 };
        match key.key {
            Key::Left => self.expert = round2((self.expert - step).max(-1.0)),
            Key::Right => self.expert = round2((self.expert + step).min(1.0)),
            Key::Enter if self.at_end => self.message = "no frame ahead".into(),
            Key::Enter => return self.save(self.expert),
            Key::Char('a') if self.at_end => {}
            Key::Char('a') => match model {
                Some(m) => return self.save(m),
                None => self.message = "no model yaw for this frame".into(),
            },
            Key::Char('s') if !self.at_end => {
                self.message = format!("frame {} skipped", self.pos);
                self.advance();
            }
            Key::Backspace => {
                if self.at_end {
                    self.at_end = false;
                } else if self.pos > 0 {
                    self.go_to(self.pos - 1);
                }
            }
            Key::Char('j') => self.entry = Entry::Jump(String::new()),
            Key::Char('q') => return Outcome::Quit,
            Key::Char('?') => self.help = !self.help,
            Key::Char(c) if c.is_ascii_digit() || c == '-' || c == '.' => {
                self.entry = Entry::Value(c.to_string());
            }
            _ => {}
        }
        Outcome::Nothing
    }

    fn typing_value(&mut self, key: &KeyEvent, text: &mut String) -> Outcome {
        match key.key {
            Key::Char(c) if (c.is_ascii_digit() || c == '.' || c == '-') && text.len() < 8 => {
                text.push(c)
            }
            Key::Backspace => {
                text.pop();
                if text.is_empty() {
                    return Outcome::Nothing;
                }
            }
            Key::Esc => return Outcome::Nothing,
            Key::Enter => match text.parse::<f32>() {
                Ok(v) if v.is_finite() && (-1.0..=1.0).contains(&v) && !self.at_end => {
                    return self.save(v)
                }
                _ => {
                    self.message = format!("`{text}` is not a yaw in [-1, 1]");
                    return Outcome::Nothing;
                }
            },
            _ => {}
        }
        self.entry = Entry::Value(std::mem::take(text));
        Outcome::Nothing
    }

    fn typing_jump(&mut self, key: &KeyEvent, text: &mut String) -> Outcome {
        match key.key {
            Key::Char(c) if c.is_ascii_digit() && text.len() < 9 => text.push(c),
            Key::Char(' ') => {}
            Key::Backspace => {
                text.pop();
            }
            Key::Esc => return Outcome::Nothing,
            Key::Enter => {
                match text.parse::<usize>() {
                    Ok(i) if i < self.n => {
                        self.go_to(i);
                        self.message = format!("jumped to frame {i}");
                    }
                    _ => {
                        self.message =
                            format!("no frame `{text}` (0..{})", self.n.saturating_sub(1))
                    }
                }
                return Outcome::Nothing;
            }
            _ => {}
        }
        self.entry = Entry::Jump(std::mem::take(text));
        Outcome::Nothing
    }
}

fn round2(v: f32) -> f32 {
    (v * 100.0).round() / 100.0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(c: Key) -> KeyEvent {
        KeyEvent::press(c)
    }

    #[test]
    fn resume_edit_save_accept_skip_back_jump() {
        let mut labels = BTreeMap::new();
        labels.insert(0, 0.3);
        let mut s = RelabelState::new(5, labels);
        assert_eq!(s.pos(), 1, "resumes at the first unlabelled frame");
        assert_eq!(s.key(&k(Key::Right), None), Outcome::Nothing);
        assert_eq!(
            s.key(&KeyEvent::press(Key::Left).with_shift(), None),
            Outcome::Nothing
        );
        assert!(
            (s.expert() - (-0.1)).abs() < 1e-6,
            "0.3 carried over, +0.1, -0.5"
        );
        assert_eq!(
            s.key(&k(Key::Enter), None),
            Outcome::Save {
                frame: 1,
                yaw: s.label(1).unwrap()
            }
        );
        assert_eq!(s.pos(), 2);
        assert_eq!(
            s.key(&k(Key::Char('a')), Some(0.75)),
            Outcome::Save {
                frame: 2,
                yaw: 0.75
            }
        );
        assert_eq!(s.key(&k(Key::Char('s')), None), Outcome::Nothing);
        assert_eq!(s.pos(), 4);
        assert_eq!(s.key(&k(Key::Backspace), None), Outcome::Nothing);
        assert_eq!(s.pos(), 3);
        for c in ['-', '0', '.', '4'] {
            s.key(&k(Key::Char(c)), None);
        }
        assert_eq!(s.entry(), &Entry::Value("-0.4".into()));
        assert_eq!(
            s.key(&k(Key::Enter), None),
            Outcome::Save {
                frame: 3,
                yaw: -0.4
            }
        );
        s.key(&k(Key::Char('j')), None);
        s.key(&k(Key::Char('1')), None);
        s.key(&k(Key::Enter), None);
        assert_eq!(s.pos(), 1);
        assert_eq!(s.labelled(), 4);
        assert_eq!(s.key(&k(Key::Char('q')), None), Outcome::Quit);
    }

    #[test]
    fn bad_values_and_the_end() {
        let mut s = RelabelState::new(2, BTreeMap::new());
        for c in ['1', '.', '5'] {
            s.key(&k(Key::Char(c)), None);
        }
        assert_eq!(s.key(&k(Key::Enter), None), Outcome::Nothing);
        assert!(s.message().contains("not a yaw"));
        assert_eq!(
            s.key(&k(Key::Char('a')), None),
            Outcome::Nothing,
            "no model yaw"
        );
        s.key(&k(Key::Enter), None);
        s.key(&k(Key::Enter), None);
        assert!(s.at_end());
        assert_eq!(s.key(&k(Key::Enter), None), Outcome::Nothing);
        assert_eq!(s.labelled(), 2);
        s.key(&k(Key::Char('j')), None);
        s.key(&k(Key::Char('9')), None);
        s.key(&k(Key::Enter), None);
        assert!(s.message().contains("no frame `9`"));
    }
}
