//! Key presses as the library sees them, free of any terminal crate: the cockpit, the drone's
//! safety keys and the relabelling state machine take these; `cli/keys.rs` reads the terminal
//! and converts its events.

use crate::Result;
use std::time::Duration;

/// A key, as far as any of the library's key maps tell keys apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    /// A character key (with shift already applied: `Q`, `!`).
    Char(char),
    /// The left arrow.
    Left,
    /// The right arrow.
    Right,
    /// The up arrow.
    Up,
    /// The down arrow.
    Down,
    /// Enter / Return.
    Enter,
    /// Escape.
    Esc,
    /// Backspace.
    Backspace,
    /// Any other key (it means nothing to the library's key maps).
    Other,
}

/// Whether a key went down, repeats while held, or went up (terminals that do not report
/// repeats and releases send only presses).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyKind {
    /// The key went down.
    Press,
    /// The key is held and repeats.
    Repeat,
    /// The key went up.
    Release,
}

/// One key event: the key, the modifiers the key maps use, and its kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct KeyEvent {
    /// Which key.
    pub key: Key,
    /// Whether shift was held.
    pub shift: bool,
    /// Whether control was held.
    pub ctrl: bool,
    /// Press, repeat or release.
    pub kind: KeyKind,
}

impl KeyEvent {
    /// A press of `key` without modifiers.
    pub fn press(key: Key) -> Self {
        KeyEvent {
            key,
            shift: false,
            ctrl: false,
            kind: KeyKind::Press,
        }
    }

    /// The same event with shift held.
    pub fn with_shift(self) -> Self {
        KeyEvent {
            shift: true,
            ..self
        }
    }

    /// The same event with control held.
    pub fn with_ctrl(self) -> Self {
        KeyEvent { ctrl: true, ..self }
    }

    /// The same event as a different kind (a release, a repeat).
    pub fn with_kind(self, kind: KeyKind) -> Self {
        KeyEvent { kind, ..self }
    }
}

/// Where key events come from (the terminal, handed in by the caller; a script in tests).
pub trait KeySource {
    /// The next key event, waiting at most `timeout` for one (`None`: none came). Events that
    /// are not keys (resizes, the mouse) are skipped without waiting again.
    fn next_key(&mut self, timeout: Duration) -> Result<Option<KeyEvent>>;
}

impl<K: KeySource + ?Sized> KeySource for &mut K {
    fn next_key(&mut self, timeout: Duration) -> Result<Option<KeyEvent>> {
        (**self).next_key(timeout)
    }
}

impl<K: KeySource + ?Sized> KeySource for Box<K> {
    fn next_key(&mut self, timeout: Duration) -> Result<Option<KeyEvent>> {
        (**self).next_key(timeout)
    }
}
