//! A scripted labeller that gives only what a person at the relabel terminal can give: one yaw
//! per frame, typed with the arrow keys (0.1 steps) into the same [`RelabelState`] a person's
//! keys drive, with the person's noise and the frames they skip.
//!
//! For each frame it takes the true command (in the simulator: the visible expert's whole
//! command, as a pilot would steer), adds normal noise of `noise_sd`, clamps to `[-1, 1]`,
//! rounds to the keys' 0.1 steps, and presses Left / Right (with shift for steps of 0.5) from
//! the value the interface carries over until it shows that yaw, then Enter; a fraction
//! `skip_fraction` of the frames get `s` instead.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::{Outcome, RelabelState};
use crate::keys::{Key, KeyEvent};
use crate::{Error, Result};

/// How the scripted person labels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersonLabeller {
    /// Standard deviation of the person's error before rounding (command units).
    pub noise_sd: f64,
    /// Fraction of frames skipped (left unlabelled).
    pub skip_fraction: f64,
}

impl Default for PersonLabeller {
    fn default() -> Self {
        PersonLabeller {
            noise_sd: 0.1,
            skip_fraction: 0.1,
        }
    }
}

/// What a scripted labelling gave.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScriptedLabels {
    /// The saved labels by frame, as the interface saved them.
    pub labels: BTreeMap<usize, f32>,
    /// Keys pressed.
    pub keys: usize,
}

impl PersonLabeller {
    /// Refuses a noise that is negative or not finite and a skip fraction outside `[0, 1)`.
    pub fn validate(&self) -> Result<()> {
        if !(self.noise_sd.is_finite() && self.noise_sd >= 0.0) {
            return Err(Error::invalid(
                "labeller",
                format!("noise_sd must be finite and >= 0, not {}", self.noise_sd),
            ));
        }
        if !(0.0..1.0).contains(&self.skip_fraction) {
            return Err(Error::invalid(
                "labeller",
                format!(
                    "skip_fraction must be in [0, 1), not {}",
                    self.skip_fraction
                ),
            ));
        }
        Ok(())
    }

    /// Labels frames `0..truth.len()` whose true commands are `truth`, through a fresh
    /// [`RelabelState`]; `seed` makes the person's noise and skips.
    pub fn label(&self, truth: &[f32], seed: u64) -> Result<ScriptedLabels> {
        self.validate()?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x9e2_50f);
        let noise = Normal::new(0.0, self.noise_sd)
            .map_err(|e| Error::invalid("labeller", e.to_string()))?;
        let mut state = RelabelState::new(truth.len(), BTreeMap::new());
        let mut out = ScriptedLabels::default();
        for (i, &t) in truth.iter().enumerate() {
            if state.pos() != i || state.at_end() {
                return Err(Error::invalid(
                    "labeller",
                    format!("the interface is at frame {}, expected {i}", state.pos()),
                ));
            }
            let mut press = |state: &mut RelabelState, key: KeyEvent| {
                out.keys += 1;
                state.key(&key, None)
            };
            if rng.gen::<f64>() < self.skip_fraction {
                press(&mut state, KeyEvent::press(Key::Char('s')));
                continue;
            }
            let want = ((f64::from(t) + noise.sample(&mut rng)).clamp(-1.0, 1.0) * 10.0).round();
            // The interface's value is a multiple of 0.1 (it starts at 0 and moves in 0.1 and
            // 0.5 steps), so count in tenths.
            loop {
                let have = (f64::from(state.expert()) * 10.0).round();
                let diff = want - have;
                if diff == 0.0 {
                    break;
                }
                let key = if diff > 0.0 { Key::Right } else { Key::Left };
                let event = if diff.abs() >= 5.0 {
                    KeyEvent::press(key).with_shift()
                } else {
                    KeyEvent::press(key)
                };
                press(&mut state, event);
            }
            match press(&mut state, KeyEvent::press(Key::Enter)) {
                Outcome::Save { frame, yaw } => {
                    out.labels.insert(frame, yaw);
                }
                other => {
                    return Err(Error::invalid(
                        "labeller",
                        format!("Enter at frame {i} gave {other:?}, not a saved label"),
                    ))
                }
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_tenths_near_the_truth_with_a_tenth_skipped() {
        let truth: Vec<f32> = (0..5000).map(|i| ((i as f32) * 0.01).sin() * 1.2).collect();
        let got = PersonLabeller::default().label(&truth, 7).unwrap();
        let n = got.labels.len() as f64;
        let skipped = 1.0 - n / truth.len() as f64;
        assert!((skipped - 0.1).abs() < 0.015, "skipped {skipped}");
        let mut se = 0.0;
        for (&f, &y) in &got.labels {
            assert!((-1.0..=1.0).contains(&y));
            assert!(
                ((y * 10.0).round() - y * 10.0).abs() < 1e-4,
                "{y} is not a tenth"
            );
            se += (f64::from(y) - f64::from(truth[f].clamp(-1.0, 1.0))).powi(2);
        }
        // Noise of sd 0.1 plus rounding (sd 0.1 / sqrt(12)), less where the clamp cuts it.
        let rmse = (se / n).sqrt();
        assert!((0.08..0.12).contains(&rmse), "rmse {rmse}");
    }

    #[test]
    fn exact_person_types_the_rounded_truth_with_few_keys() {
        let person = PersonLabeller {
            noise_sd: 0.0,
            skip_fraction: 0.0,
        };
        let got = person
            .label(&[0.0, 0.34, 0.36, -0.9, -0.9, 2.0], 1)
            .unwrap();
        let want = [0.0, 0.3, 0.4, -0.9, -0.9, 1.0];
        for (f, w) in want.iter().enumerate() {
            assert!(
                (got.labels[&f] - w).abs() < 1e-6,
                "frame {f}: {}",
                got.labels[&f]
            );
        }
        // One Enter per frame, and from the value carried over: 3 Right; 1 Right; 0.4 to -0.9:
        // shift-Left twice and 3 Left; nothing; -0.9 to 1.0: shift-Right 3 times and 4 Right.
        assert_eq!(got.keys, 6 + 3 + 1 + 5 + 7);
    }

    #[test]
    fn same_seed_same_labels_and_bad_settings_refused() {
        let truth = vec![0.2f32; 100];
        let p = PersonLabeller::default();
        assert_eq!(p.label(&truth, 3).unwrap(), p.label(&truth, 3).unwrap());
        assert_ne!(p.label(&truth, 3).unwrap(), p.label(&truth, 4).unwrap());
        let bad = PersonLabeller {
            skip_fraction: 1.0,
            ..p
        };
        assert!(bad.label(&truth, 1).is_err());
        let bad = PersonLabeller {
            noise_sd: f64::NAN,
            ..p
        };
        assert!(bad.label(&truth, 1).is_err());
    }
}
