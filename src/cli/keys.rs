//! The terminal's keys (crossterm) and the `--window` view's keys (OpenCV) as the library's
//! [`KeyEvent`]s: the one place that reads key events for the cockpit, the relabel interface and
//! the drone's safety keys. A person watching the window presses q there, not in the terminal,
//! so the window's keys go to the same consumers.

use crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use std::collections::VecDeque;
use std::sync::Mutex;
use std::time::Duration;
use sudav::keys::{Key, KeyEvent, KeyKind, KeySource};

/// Keys pressed in an OpenCV window, waiting for [`TerminalKeys`] (the window is drawn on its
/// own thread, the keys are read on the flight's).
static WINDOW_KEYS: Mutex<VecDeque<KeyEvent>> = Mutex::new(VecDeque::new());

/// The most window keys kept unread (a window nobody reads from does not grow without bound).
const WINDOW_KEYS_MAX: usize = 64;

/// The library's key event of an OpenCV `waitKeyEx` code (`None` for -1, "no key", and for
/// codes that mean nothing to the key maps). Qt (Debian's OpenCV) gives ASCII for keys with
/// one (Esc 27, Enter 13, Backspace 8, letters in lower case, `!` 33) and the X keysym for the
/// rest (the arrows 0xff51-0xff54); GTK gives X keysyms throughout.
pub fn window_key(code: i32) -> Option<KeyEvent> {
    let key = match code {
        27 | 0xff1b => Key::Esc,
        10 | 13 | 0xff0d | 0xff8d => Key::Enter,
        8 | 0xff08 => Key::Backspace,
        0xff51 => Key::Left,
        0xff52 => Key::Up,
        0xff53 => Key::Right,
        0xff54 => Key::Down,
        32..=126 => Key::Char(char::from(code as u8)),
        _ => return None,
    };
    let shifted = matches!(key, Key::Char(c) if c.is_ascii_uppercase());
    let event = KeyEvent::press(key);
    Some(if shifted { event.with_shift() } else { event })
}

/// Lets the OpenCV windows redraw for a millisecond and keeps the key pressed in one, if any,
/// for [`TerminalKeys`].
pub fn pump_window() {
    if let Ok(code) = opencv::highgui::wait_key_ex(1) {
        if let Some(key) = window_key(code) {
            push_window_key(key);
        }
    }
}

/// Queues a key pressed in a window (the oldest is dropped when nobody reads them).
fn push_window_key(key: KeyEvent) {
    let mut q = WINDOW_KEYS.lock().unwrap_or_else(|e| e.into_inner());
    if q.len() >= WINDOW_KEYS_MAX {
        q.pop_front();
    }
    q.push_back(key);
}

/// The oldest key pressed in a window and not yet read.
fn next_window_key() -> Option<KeyEvent> {
    WINDOW_KEYS
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .pop_front()
}

/// The library's key event of a terminal key event.
pub fn key_event(key: &event::KeyEvent) -> KeyEvent {
    let code = match key.code {
        KeyCode::Char(c) => Key::Char(c),
        KeyCode::Left => Key::Left,
        KeyCode::Right => Key::Right,
        KeyCode::Up => Key::Up,
        KeyCode::Down => Key::Down,
        KeyCode::Enter => Key::Enter,
        KeyCode::Esc => Key::Esc,
        KeyCode::Backspace => Key::Backspace,
        _ => Key::Other,
    };
    KeyEvent {
        key: code,
        shift: key.modifiers.contains(KeyModifiers::SHIFT),
        ctrl: key.modifiers.contains(KeyModifiers::CONTROL),
        kind: match key.kind {
            KeyEventKind::Press => KeyKind::Press,
            KeyEventKind::Repeat => KeyKind::Repeat,
            KeyEventKind::Release => KeyKind::Release,
        },
    }
}

/// Keys of the terminal (which must be in raw mode for single key presses) and of the
/// `--window` view, whichever was pressed.
#[derive(Clone, Copy, Debug, Default)]
pub struct TerminalKeys;

impl KeySource for TerminalKeys {
    fn next_key(&mut self, timeout: Duration) -> sudav::Result<Option<KeyEvent>> {
        if let Some(key) = next_window_key() {
            return Ok(Some(key));
        }
        let mut timeout = timeout;
        loop {
            if !event::poll(timeout).map_err(terminal_input)? {
                return Ok(None);
            }
            if let Event::Key(k) = event::read().map_err(terminal_input)? {
                return Ok(Some(key_event(&k)));
            }
            // Skip other events (resizes, the mouse), without waiting again.
            timeout = Duration::ZERO;
        }
    }
}

fn terminal_input(e: std::io::Error) -> sudav::Error {
    sudav::Error::Terminal(format!("terminal input: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_modifiers_and_kinds_carry_over() {
        let shift_left = event::KeyEvent::new(KeyCode::Left, KeyModifiers::SHIFT);
        assert_eq!(
            key_event(&shift_left),
            KeyEvent::press(Key::Left).with_shift()
        );
        let ctrl_c = event::KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL);
        assert_eq!(
            key_event(&ctrl_c),
            KeyEvent::press(Key::Char('c')).with_ctrl()
        );
        let mut release = event::KeyEvent::from(KeyCode::Char('q'));
        release.kind = KeyEventKind::Release;
        assert_eq!(key_event(&release).kind, KeyKind::Release);
        assert_eq!(
            key_event(&event::KeyEvent::from(KeyCode::Tab)).key,
            Key::Other
        );
    }

    /// The codes of OpenCV's Qt backend (`window_QT.cpp`: `QTest::keyToAscii`, else the native
    /// X keysym) and of its GTK backend (X keysyms, `/usr/include/X11/keysymdef.h`).
    #[test]
    fn window_codes_of_qt_and_gtk() {
        assert_eq!(window_key(-1), None);
        assert_eq!(window_key(113), Some(KeyEvent::press(Key::Char('q'))));
        assert_eq!(
            window_key(81),
            Some(KeyEvent::press(Key::Char('Q')).with_shift())
        );
        assert_eq!(window_key(33), Some(KeyEvent::press(Key::Char('!'))));
        for esc in [27, 0xff1b] {
            assert_eq!(window_key(esc), Some(KeyEvent::press(Key::Esc)));
        }
        for enter in [13, 10, 0xff0d] {
            assert_eq!(window_key(enter), Some(KeyEvent::press(Key::Enter)));
        }
        assert_eq!(window_key(0xff51), Some(KeyEvent::press(Key::Left)));
        assert_eq!(window_key(0xff53), Some(KeyEvent::press(Key::Right)));
        assert_eq!(window_key(0xff52), Some(KeyEvent::press(Key::Up)));
        assert_eq!(window_key(0xff54), Some(KeyEvent::press(Key::Down)));
        // Shift alone (0xffe1) and function keys mean nothing to the key maps.
        assert_eq!(window_key(0xffe1), None);
        assert_eq!(window_key(0xffbe), None);
    }

    #[test]
    fn window_keys_reach_the_terminal_key_source_first_and_in_order() {
        push_window_key(KeyEvent::press(Key::Char('q')));
        push_window_key(KeyEvent::press(Key::Esc));
        let mut keys = TerminalKeys;
        assert_eq!(
            keys.next_key(Duration::ZERO).unwrap(),
            Some(KeyEvent::press(Key::Char('q')))
        );
        assert_eq!(
            keys.next_key(Duration::ZERO).unwrap(),
            Some(KeyEvent::press(Key::Esc))
        );
        for _ in 0..2 * WINDOW_KEYS_MAX {
            push_window_key(KeyEvent::press(Key::Char('x')));
        }
        let mut n = 0;
        while next_window_key().is_some() {
            n += 1;
        }
        assert_eq!(n, WINDOW_KEYS_MAX);
    }
}
