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
            match ev.event {
                EventType::AxisChanged(Axis::LeftStickX, v, _) => {
                    return Some(PilotInput::SteerTo(dead_zone(v)))
                }
                EventType::ButtonPressed(Button::South | Button::Start, _) => {
                    return Some(PilotInput::ToggleFlight)
                }
                EventType::ButtonPressed(Button::Select, _) => return Some(PilotInput::Quit),
                _ => {}
            }
        }
        None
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
}
