//! A gamepad through `gilrs`: the left stick's x axis is the yaw command, A (south) or Start
//! starts / pauses, Select (back) ends the flight.

use super::PilotInput;
use crate::{Error, Result};
use gilrs::{Axis, Button, EventType, Gilrs};

/// Stick positions within this of the centre count as zero.
pub const DEAD_ZONE: f32 = 0.06;

/// An open gamepad.
pub struct Joystick {
    gilrs: Gilrs,
    name: String,
}

impl Joystick {
    /// Opens the first connected gamepad; an error when gilrs cannot run or sees none.
    pub fn open() -> Result<Joystick> {
        let gilrs = Gilrs::new()
            .map_err(|e| Error::invalid("joystick", format!("gilrs cannot start: {e}")))?;
        let name = match gilrs.gamepads().next() {
            Some((_, pad)) => pad.name().to_string(),
            None => {
                return Err(Error::invalid(
                    "joystick",
                    "no gamepad connected (gilrs sees none)",
                ))
            }
        };
        Ok(Joystick { gilrs, name })
    }

    /// The gamepad's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The next pending input, without waiting.
    pub fn poll(&mut self) -> Option<PilotInput> {
        while let Some(ev) = self.gilrs.next_event() {
            let input = match ev.event {
                EventType::AxisChanged(axis, v, _) => axis_input(axis, v),
                EventType::ButtonPressed(button, _) => button_input(button),
                _ => None,
            };
            if input.is_some() {
                return input;
            }
        }
        None
    }
}

/// What a stick moved to `v` means: the left stick's x axis sets the yaw (after the dead zone);
/// the other axes mean nothing.
pub fn axis_input(axis: Axis, v: f32) -> Option<PilotInput> {
    match axis {
        Axis::LeftStickX => Some(PilotInput::SteerTo(dead_zone(v))),
        _ => None,
    }
}

/// What a pressed button means: A (south) or Start starts / pauses, Select ends the flight.
pub fn button_input(button: Button) -> Option<PilotInput> {
    match button {
        Button::South | Button::Start => Some(PilotInput::ToggleFlight),
        Button::Select => Some(PilotInput::Quit),
        _ => None,
    }
}

/// Applies the dead zone and rescales the rest to `[-1, 1]`.
pub fn dead_zone(v: f32) -> f32 {
    if !v.is_finite() || v.abs() <= DEAD_ZONE {
        return 0.0;
    }
    ((v.abs() - DEAD_ZONE) / (1.0 - DEAD_ZONE))
        .min(1.0)
        .copysign(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dead_zone_is_continuous_and_full_scale() {
        assert_eq!(dead_zone(0.05), 0.0);
        assert_eq!(dead_zone(-1.0), -1.0);
        assert_eq!(dead_zone(1.0), 1.0);
        assert!(dead_zone(DEAD_ZONE + 1e-4).abs() < 1e-3);
        assert_eq!(dead_zone(f32::NAN), 0.0);
    }

    #[test]
    fn the_left_stick_steers_and_three_buttons_start_pause_and_end() {
        assert_eq!(
            axis_input(Axis::LeftStickX, -1.0),
            Some(PilotInput::SteerTo(-1.0))
        );
        assert_eq!(
            axis_input(Axis::LeftStickX, 0.03),
            Some(PilotInput::SteerTo(0.0))
        );
        assert_eq!(axis_input(Axis::LeftStickY, 1.0), None);
        assert_eq!(axis_input(Axis::RightStickX, 1.0), None);
        assert_eq!(button_input(Button::South), Some(PilotInput::ToggleFlight));
        assert_eq!(button_input(Button::Start), Some(PilotInput::ToggleFlight));
        assert_eq!(button_input(Button::Select), Some(PilotInput::Quit));
        assert_eq!(button_input(Button::East), None);
    }
}
