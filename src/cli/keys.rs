//! The terminal's keys (crossterm) as the library's [`KeyEvent`]s: the one place that reads key
//! events from the terminal for the cockpit and the drone's safety keys.

use crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use std::time::Duration;
use sudav::keys::{Key, KeyEvent, KeyKind, KeySource};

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

/// Keys of the terminal (which must be in raw mode for single key presses).
#[derive(Clone, Copy, Debug, Default)]
pub struct TerminalKeys;

impl KeySource for TerminalKeys {
    fn next_key(&mut self, timeout: Duration) -> sudav::Result<Option<KeyEvent>> {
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
}
