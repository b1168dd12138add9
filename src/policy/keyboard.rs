//! Terminal keys as pilot inputs: arrows steer, space starts / pauses, q ends.

use super::PilotInput;
use crate::{Error, Result};
use crossterm::event::{self, Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use std::time::Duration;

/// The yaw step of an arrow key press.
pub const STEP: f32 = 0.2;
/// The yaw step of a shifted arrow key press.
pub const BIG_STEP: f32 = 0.5;

/// The pilot input of a key (`None` for keys that mean nothing to a pilot).
///
/// Left / right: turn by 0.2 (with shift 0.5); down or `c`: centre; space: start / pause;
/// `q`, Esc or Ctrl-C: end the flight.
pub fn key_input(key: &KeyEvent) -> Option<PilotInput> {
    if key.kind == KeyEventKind::Release {
        return None;
    }
    let step = if key.modifiers.contains(KeyModifiers::SHIFT) {
        BIG_STEP
    } else {
        STEP
    };
    if key.code == KeyCode::Char('c') && key.modifiers.contains(KeyModifiers::CONTROL) {
        return Some(PilotInput::Quit);
    }
    match key.code {
        KeyCode::Left => Some(PilotInput::SteerBy(-step)),
        KeyCode::Right => Some(PilotInput::SteerBy(step)),
        KeyCode::Down | KeyCode::Char('c') => Some(PilotInput::Centre),
        KeyCode::Char(' ') => Some(PilotInput::ToggleFlight),
        KeyCode::Char('q') | KeyCode::Char('Q') | KeyCode::Esc => Some(PilotInput::Quit),
        _ => None,
    }
}

/// Where pilot inputs come from.
pub trait InputSource {
    /// The next input, waiting at most `timeout` for one.
    fn next(&mut self, timeout: Duration) -> Result<Option<PilotInput>>;
}

/// Keys of the terminal (which must be in raw mode for single key presses).
#[derive(Default)]
pub struct TerminalKeys;

impl InputSource for TerminalKeys {
    fn next(&mut self, timeout: Duration) -> Result<Option<PilotInput>> {
        let term = |e: std::io::Error| Error::Link(format!("terminal input: {e}"));
        let mut timeout = timeout;
        loop {
            if !event::poll(timeout).map_err(term)? {
                return Ok(None);
            }
            if let Event::Key(k) = event::read().map_err(term)? {
                if let Some(input) = key_input(&k) {
                    return Ok(Some(input));
                }
            }
            // Skip keys that mean nothing and other events, without waiting again.
            timeout = Duration::ZERO;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrows_space_and_q() {
        let k = |c| KeyEvent::new(c, KeyModifiers::NONE);
        assert_eq!(
            key_input(&k(KeyCode::Left)),
            Some(PilotInput::SteerBy(-STEP))
        );
        assert_eq!(
            key_input(&k(KeyCode::Right)),
            Some(PilotInput::SteerBy(STEP))
        );
        assert_eq!(
            key_input(&KeyEvent::new(KeyCode::Left, KeyModifiers::SHIFT)),
            Some(PilotInput::SteerBy(-BIG_STEP))
        );
        assert_eq!(
            key_input(&k(KeyCode::Char(' '))),
            Some(PilotInput::ToggleFlight)
        );
        assert_eq!(key_input(&k(KeyCode::Char('q'))), Some(PilotInput::Quit));
        assert_eq!(key_input(&k(KeyCode::Char('x'))), None);
        let ctrl_c = KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL);
        assert_eq!(key_input(&ctrl_c), Some(PilotInput::Quit));
        assert_eq!(key_input(&k(KeyCode::Char('c'))), Some(PilotInput::Centre));
    }
}
