//! `session.json`: what a session is (source, camera, vehicle, pilot, seed) and when it was made.

use crate::flight::Ending;
use serde::{Deserialize, Serialize};
use std::time::{SystemTime, UNIX_EPOCH};

/// The format string every `session.json` of this version carries.
pub const FORMAT: &str = "sudav-session/1";

/// Where the frames came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    /// The built-in forest simulator (flown.csv carries the pose columns).
    Sim,
    /// A real AR.Drone 2.0 (or its emulator).
    Drone,
    /// A video file.
    Video,
}

impl Source {
    /// The lower-case name used in `session.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Sim => "sim",
            Source::Drone => "drone",
            Source::Video => "video",
        }
    }
}

/// The camera that took the frames.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Frame width in pixels.
    pub width: usize,
    /// Frame height in pixels.
    pub height: usize,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
}

impl Default for Camera {
    /// The AR.Drone 2.0 front camera as the features read it: 320 x 240, 81 degrees.
    fn default() -> Self {
        Camera {
            width: 320,
            height: 240,
            hfov_deg: 81.0,
        }
    }
}

/// Who flew the session.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Pilot {
    /// A person, with the input device (`keyboard`, `joystick`, ...).
    Human {
        /// The input device.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        device: Option<String>,
    },
    /// The simulator's oracle expert.
    Expert,
    /// A trained model, by the path of its directory.
    Model {
        /// The model directory as given on the command line.
        path: String,
    },
}

impl Pilot {
    /// The short name written in flown.csv's `source` column and as the labeller of its labels.
    pub fn token(&self) -> &'static str {
        match self {
            Pilot::Human { .. } => "human",
            Pilot::Expert => "expert",
            Pilot::Model { .. } => "model",
        }
    }

    /// Whether the flown commands are demonstrations (labels): true for a person and the expert.
    pub fn is_demonstrator(&self) -> bool {
        !matches!(self, Pilot::Model { .. })
    }
}

/// The contents of `session.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SessionMeta {
    /// Always [`FORMAT`] for this version; readers refuse anything else.
    pub format: String,
    /// Where the frames came from.
    pub source: Source,
    /// The camera.
    pub camera: Camera,
    /// The vehicle's settings (simulator or drone), as the vehicle describes them.
    #[serde(default)]
    pub vehicle: serde_json::Value,
    /// The forest seed (simulator sessions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Who flew it.
    pub pilot: Pilot,
    /// The DAgger iteration this flight belongs to (absent outside DAgger).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dagger_iteration: Option<u32>,
    /// When the session was created, RFC 3339 UTC (`2026-12-13T05:00:00Z`).
    pub created: String,
    /// The sudav version that wrote it.
    pub sudav_version: String,
    /// How the flight ended; written when the writer finishes (absent if it was killed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ending: Option<Ending>,
    /// Whether `frames/` holds a PNG per row (absent: true). `false`: a session written without
    /// its frames, which stores the features of some of them instead (`stored-features.npy`).
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub frames: bool,
    /// Fields this version does not know; kept so that rewriting session.json loses nothing.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

impl SessionMeta {
    /// A new description for a session created now by this sudav version.
    pub fn new(source: Source, camera: Camera, pilot: Pilot) -> Self {
        SessionMeta {
            format: FORMAT.to_string(),
            source,
            camera,
            vehicle: serde_json::Value::Null,
            seed: None,
            pilot,
            dagger_iteration: None,
            created: rfc3339_utc(SystemTime::now()),
            sudav_version: env!("CARGO_PKG_VERSION").to_string(),
            ending: None,
            frames: true,
            extra: serde_json::Map::new(),
        }
    }
}

fn yes() -> bool {
    true
}

fn is_true(b: &bool) -> bool {
    *b
}

/// Formats a time as RFC 3339 in UTC with whole seconds, e.g. `2026-12-13T05:00:00Z`.
pub fn rfc3339_utc(t: SystemTime) -> String {
    let secs = match t.duration_since(UNIX_EPOCH) {
        Ok(d) => d.as_secs() as i64,
        Err(e) => -(e.duration().as_secs() as i64),
    };
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// Year, month, day of a day count since 1970-01-01 (H. Hinnant's civil-from-days algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn rfc3339_known_instants() {
        assert_eq!(rfc3339_utc(UNIX_EPOCH), "1970-01-01T00:00:00Z");
        // 2000-02-29 12:34:56 UTC = 951827696 (leap day of a century leap year).
        let t = UNIX_EPOCH + Duration::from_secs(951_827_696);
        assert_eq!(rfc3339_utc(t), "2000-02-29T12:34:56Z");
        // 2026-12-13 05:00:00 UTC = 1797138000.
        let t = UNIX_EPOCH + Duration::from_secs(1_797_138_000);
        assert_eq!(rfc3339_utc(t), "2026-12-13T05:00:00Z");
    }

    #[test]
    fn pilot_json_shape() {
        let p = Pilot::Model {
            path: "models/m1".into(),
        };
        let j = serde_json::to_string(&p).unwrap_or_default();
        assert_eq!(j, r#"{"kind":"model","path":"models/m1"}"#);
        let h: Pilot = serde_json::from_str(r#"{"kind":"human","device":"keyboard"}"#)
            .unwrap_or(Pilot::Expert);
        assert_eq!(
            h,
            Pilot::Human {
                device: Some("keyboard".into())
            }
        );
    }
}
