//! Keys as pilot inputs: arrows steer, space starts / pauses, q ends; and a drone pilot's
//! safety keys (q / Esc / Ctrl-C land, `!` cuts the motors). The keys come from a
//! [`KeySource`] the caller hands in (the terminal, read in `cli/keys.rs`).

use super::PilotInput;
use crate::drone::vehicle::{DroneKeys, KeyAction};
use crate::keys::{Key, KeyEvent, KeyKind, KeySource};
use crate::stop::StopHandle;
use crate::Result;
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
    if key.kind == KeyKind::Release {
        return None;
    }
    let step = if key.shift { BIG_STEP } else { STEP };
    if key.key == Key::Char('c') && key.ctrl {
        return Some(PilotInput::Quit);
    }
    match key.key {
        Key::Left => Some(PilotInput::SteerBy(-step)),
        Key::Right => Some(PilotInput::SteerBy(step)),
        Key::Down | Key::Char('c') => Some(PilotInput::Centre),
        Key::Char(' ') => Some(PilotInput::ToggleFlight),
        Key::Char('q') | Key::Char('Q') | Key::Esc => Some(PilotInput::Quit),
        _ => None,
    }
}

/// Where pilot inputs come from.
pub trait InputSource {
    /// The next input, waiting at most `timeout` for one.
    fn next(&mut self, timeout: Duration) -> Result<Option<PilotInput>>;
}

/// The pilot inputs of the keys of a [`KeySource`] (for the terminal: in raw mode, for single
/// key presses).
pub struct PilotKeys<K>(pub K);

impl<K: KeySource> InputSource for PilotKeys<K> {
    fn next(&mut self, timeout: Duration) -> Result<Option<PilotInput>> {
        let mut timeout = timeout;
        loop {
            let Some(k) = self.0.next_key(timeout)? else {
                return Ok(None);
            };
            if let Some(input) = key_input(&k) {
                return Ok(Some(input));
            }
            // Skip keys that mean nothing, without waiting again.
            timeout = Duration::ZERO;
        }
    }
}

/// What a key asks of a drone: space or Enter start, q / Esc / Ctrl-C land, `!` cuts the
/// motors (`None` for other keys).
pub fn drone_key(key: &KeyEvent) -> Option<KeyAction> {
    match key.key {
        Key::Char(' ') | Key::Enter => Some(KeyAction::Start),
        Key::Char('q') | Key::Esc => Some(KeyAction::Land),
        Key::Char('c') if key.ctrl => Some(KeyAction::Land),
        Key::Char('!') => Some(KeyAction::Emergency),
        _ => None,
    }
}

/// The drone pilot's keys from a [`KeySource`] (for the terminal: in raw mode), for the drone
/// vehicle; only presses count.
pub struct DroneSafetyKeys<K>(pub K);

impl<K: KeySource> DroneKeys for DroneSafetyKeys<K> {
    fn poll(&mut self, timeout: Duration) -> Result<Option<KeyAction>> {
        let mut timeout = timeout;
        loop {
            let Some(k) = self.0.next_key(timeout)? else {
                return Ok(None);
            };
            if k.kind == KeyKind::Press {
                if let Some(action) = drone_key(&k) {
                    return Ok(Some(action));
                }
            }
            timeout = Duration::ZERO;
        }
    }
}

/// Keys of a person flying a drone through the cockpit: the steering keys of [`key_input`],
/// and the safety keys (q / Esc / Ctrl-C land, `!` cuts the motors) handed to the vehicle's
/// [`StopHandle`], which ends the flight at the next command (landing or cutting the motors
/// itself).
pub struct DroneCockpitKeys<K> {
    /// Where the keys come from.
    pub keys: K,
    /// Where the safety keys go.
    pub stop: StopHandle,
}

impl<K: KeySource> InputSource for DroneCockpitKeys<K> {
    fn next(&mut self, timeout: Duration) -> Result<Option<PilotInput>> {
        let mut timeout = timeout;
        loop {
            let Some(k) = self.keys.next_key(timeout)? else {
                return Ok(None);
            };
            if k.kind != KeyKind::Release {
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
            // Keys that mean nothing to the cockpit: look for the next without waiting again.
            timeout = Duration::ZERO;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    /// Key events from a script, one per call, without waiting.
    struct Script(VecDeque<KeyEvent>);

    impl KeySource for Script {
        fn next_key(&mut self, _timeout: Duration) -> Result<Option<KeyEvent>> {
            Ok(self.0.pop_front())
        }
    }

    #[test]
    fn arrows_space_and_q() {
        let k = KeyEvent::press;
        assert_eq!(key_input(&k(Key::Left)), Some(PilotInput::SteerBy(-STEP)));
        assert_eq!(key_input(&k(Key::Right)), Some(PilotInput::SteerBy(STEP)));
        assert_eq!(
            key_input(&k(Key::Left).with_shift()),
            Some(PilotInput::SteerBy(-BIG_STEP))
        );
        assert_eq!(
            key_input(&k(Key::Char(' '))),
            Some(PilotInput::ToggleFlight)
        );
        assert_eq!(key_input(&k(Key::Char('q'))), Some(PilotInput::Quit));
        assert_eq!(key_input(&k(Key::Char('x'))), None);
        let ctrl_c = k(Key::Char('c')).with_ctrl();
        assert_eq!(key_input(&ctrl_c), Some(PilotInput::Quit));
        assert_eq!(key_input(&k(Key::Char('c'))), Some(PilotInput::Centre));
        assert_eq!(key_input(&k(Key::Left).with_kind(KeyKind::Release)), None);
    }

    #[test]
    fn readers_skip_keys_without_meaning_and_route_safety_keys() {
        let k = KeyEvent::press;
        let mut pilot = PilotKeys(Script(VecDeque::from([k(Key::Char('x')), k(Key::Right)])));
        assert_eq!(
            pilot.next(Duration::ZERO).unwrap(),
            Some(PilotInput::SteerBy(STEP))
        );
        assert_eq!(pilot.next(Duration::ZERO).unwrap(), None);

        let mut drone = DroneSafetyKeys(Script(VecDeque::from([
            k(Key::Char('q')).with_kind(KeyKind::Repeat),
            k(Key::Char('!')),
        ])));
        assert_eq!(
            drone.poll(Duration::ZERO).unwrap(),
            Some(KeyAction::Emergency)
        );

        let stop = StopHandle::new();
        let mut cockpit = DroneCockpitKeys {
            keys: Script(VecDeque::from([k(Key::Char('q')), k(Key::Left)])),
            stop: stop.clone(),
        };
        assert_eq!(
            cockpit.next(Duration::ZERO).unwrap(),
            Some(PilotInput::SteerBy(-STEP))
        );
        assert_eq!(
            stop.requested(),
            Some(crate::stop::StopReason::Land),
            "q lands"
        );
    }
}
