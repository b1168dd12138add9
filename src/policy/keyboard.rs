//! Terminal keys as pilot inputs: arrows steer, space starts / pauses, q ends; and a drone
//! pilot's safety keys (q / Esc / Ctrl-C land, `!` cuts the motors).

use super::PilotInput;
use crate::drone::vehicle::{DroneKeys, KeyAction};
use crate::stop::StopHandle;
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
        let mut timeout = timeout;
        loop {
            if !event::poll(timeout).map_err(terminal_input)? {
                return Ok(None);
            }
            if let Event::Key(k) = event::read().map_err(terminal_input)? {
                if let Some(input) = key_input(&k) {
                    return Ok(Some(input));
                }
            }
            // Skip keys that mean nothing and other events, without waiting again.
            timeout = Duration::ZERO;
        }
    }
}

fn terminal_input(e: std::io::Error) -> Error {
    Error::Terminal(format!("terminal input: {e}"))
}

/// What a key asks of a drone: space or Enter start, q / Esc / Ctrl-C land, `!` cuts the
/// motors (`None` for other keys).
pub fn drone_key(key: &KeyEvent) -> Option<KeyAction> {
    match key.code {
        KeyCode::Char(' ') | KeyCode::Enter => Some(KeyAction::Start),
        KeyCode::Char('q') | KeyCode::Esc => Some(KeyAction::Land),
        KeyCode::Char('c') if key.modifiers.contains(KeyModifiers::CONTROL) => {
            Some(KeyAction::Land)
        }
        KeyCode::Char('!') => Some(KeyAction::Emergency),
        _ => None,
    }
}

/// The drone pilot's keys from the terminal (in raw mode), for the drone vehicle.
#[derive(Default)]
pub struct TerminalDroneKeys;

impl DroneKeys for TerminalDroneKeys {
    fn poll(&mut self, timeout: Duration) -> Result<Option<KeyAction>> {
        let mut timeout = timeout;
        loop {
            if !event::poll(timeout).map_err(terminal_input)? {
                return Ok(None);
            }
            if let Event::Key(k) = event::read().map_err(terminal_input)? {
                if k.kind == KeyEventKind::Press {
                    if let Some(action) = drone_key(&k) {
                        return Ok(Some(action));
                    }
                }
            }
            timeout = Duration::ZERO;
        }
    }
}

/// Terminal keys of a person flying a drone through the cockpit: the steering keys of
/// [`key_input`], and the safety keys (q / Esc / Ctrl-C land, `!` cuts the motors) handed to
/// the vehicle's [`StopHandle`], which ends the flight at the next command (landing or cutting
/// the motors itself).
pub struct DroneCockpitKeys {
    /// Where the safety keys go.
    pub stop: StopHandle,
}

impl InputSource for DroneCockpitKeys {
    fn next(&mut self, timeout: Duration) -> Result<Option<PilotInput>> {
        let mut timeout = timeout;
        loop {
            if !event::poll(timeout).map_err(terminal_input)? {
                return Ok(None);
            }
            if let Event::Key(k) = event::read().map_err(terminal_input)? {
                if k.kind != KeyEventKind::Release {
                    match drone_key(&k) {
                        Some(KeyAction::Land) => self.stop.land(),
                        Some(KeyAction::Emergency) => self.stop.emergency(),
                        Some(KeyAction::Start) | None => {
                            if let Some(input) = key_input(&k) {
                                return Ok(Some(input));
                            }
                        }
                    }
                }
            }
            // Keys that mean nothing to the cockpit: look for the next without waiting again.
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
