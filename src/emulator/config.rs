//! The emulated drone's configuration store: every key as text (as the drone keeps it), the
//! SDK defaults, the values the flight controller reads, and the dump sent on TCP 5559.

use std::collections::BTreeMap;

/// Firmware version the emulator claims (`general:num_version_soft` and FTP `version.txt`).
pub const FIRMWARE_VERSION: &str = "2.4.8";

/// The SDK defaults of the keys the emulator knows, in dump order.
const DEFAULTS: &[(&str, &str)] = &[
    ("general:num_version_config", "1"),
    ("general:num_version_mb", "34"),
    ("general:num_version_soft", FIRMWARE_VERSION),
    ("general:drone_serial", "XXXXXXXXXX"),
    ("general:ardrone_name", "sudav_emulator"),
    ("general:com_watchdog", "2"),
    ("general:navdata_demo", "FALSE"),
    ("general:navdata_options", "65537"),
    ("control:altitude_max", "3000"),
    ("control:altitude_min", "50"),
    ("control:control_level", "0"),
    ("control:euler_angle_max", "0.209440"),
    ("control:control_vz_max", "700.000000"),
    ("control:control_yaw", "1.745329"),
    ("control:outdoor", "FALSE"),
    ("control:flight_without_shell", "FALSE"),
    ("control:outdoor_euler_angle_max", "0.349066"),
    ("control:outdoor_control_vz_max", "1000.000000"),
    ("control:outdoor_control_yaw", "3.490659"),
    ("control:flight_anim", "0,0"),
    ("network:ssid_single_player", "ardrone2_sudav"),
    ("video:codec_fps", "30"),
    ("video:video_codec", "129"),
    ("video:video_channel", "0"),
    ("video:bitrate_ctrl_mode", "0"),
    ("video:bitrate", "1000"),
    ("video:max_bitrate", "1000"),
    ("video:video_on_usb", "FALSE"),
    ("leds:leds_anim", "0,0,0"),
    ("detect:detect_type", "3"),
    ("custom:application_id", "00000000"),
    (
        "custom:application_desc",
        "Default application configuration",
    ),
    ("custom:profile_id", "00000000"),
    ("custom:profile_desc", "Default profile configuration"),
    ("custom:session_id", "00000000"),
    ("custom:session_desc", "Default session configuration"),
];

/// Keys that live per session/profile/application and so need CONFIG_IDS under multiconfig.
fn is_multiconfig_key(key: &str) -> bool {
    key.starts_with("video:")
        || key.starts_with("custom:")
        || matches!(
            key,
            "general:navdata_options"
                | "control:euler_angle_max"
                | "control:control_vz_max"
                | "control:control_yaw"
        )
}

/// Flight limits derived from the store (outdoor or indoor set), in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlightLimits {
    /// Full-scale roll/pitch, radians.
    pub euler_angle_max_rad: f64,
    /// Full-scale vertical speed, m/s.
    pub vz_max_m_s: f64,
    /// Full-scale yaw rate, rad/s.
    pub yaw_max_rad_s: f64,
    /// Lowest altitude in flight, metres.
    pub altitude_min_m: f64,
    /// Ceiling, metres.
    pub altitude_max_m: f64,
}

/// The video settings the stream follows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VideoSettings {
    /// `video:video_codec` (129 = H.264 360p, 131 = H.264 720p; others stream 360p).
    pub codec: u32,
    /// `video:video_channel` (0 front camera, 1 bottom camera).
    pub channel: u32,
    /// `video:codec_fps`.
    pub fps: u32,
}

impl VideoSettings {
    /// Displayed (width, height) for the codec: 1280 x 720 for 131, otherwise 640 x 360.
    pub fn display_size(&self) -> (u16, u16) {
        if self.codec == 131 || self.codec == 0x86 {
            (1280, 720)
        } else {
            (640, 360)
        }
    }
}

/// Every configuration key as text, plus the multiconfig ids of the last CONFIG_IDS.
#[derive(Clone, Debug)]
pub struct ConfigStore {
    values: BTreeMap<String, String>,
    order: Vec<String>,
    /// The (session, profile, application) ids of the last CONFIG_IDS, if any.
    pub last_ids: Option<[String; 3]>,
}

impl Default for ConfigStore {
    fn default() -> Self {
        Self::new()
    }
}

impl ConfigStore {
    /// A store holding the SDK defaults.
    pub fn new() -> Self {
        let mut store = ConfigStore {
            values: BTreeMap::new(),
            order: Vec::new(),
            last_ids: None,
        };
        for (k, v) in DEFAULTS {
            store.set(k, v);
        }
        store
    }

    /// Stores `value` under `key` (new keys are appended to the dump).
    pub fn set(&mut self, key: &str, value: &str) {
        let value = if key == "custom:session_id" && value == "-all" {
            "00000000"
        } else {
            value
        };
        if self
            .values
            .insert(key.to_string(), value.to_string())
            .is_none()
        {
            self.order.push(key.to_string());
        }
    }

    /// The text value of `key`.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.values.get(key).map(String::as_str)
    }

    /// `key` as a boolean (`TRUE`, case-insensitive, or a non-zero integer).
    pub fn get_bool(&self, key: &str) -> bool {
        self.get(key).is_some_and(parse_bool)
    }

    /// `key` as a float, or `default` when absent or unparsable.
    pub fn get_f64(&self, key: &str, default: f64) -> f64 {
        self.get(key)
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .unwrap_or(default)
    }

    /// `key` as an unsigned integer, or `default` when absent or unparsable.
    pub fn get_u32(&self, key: &str, default: u32) -> u32 {
        self.get(key)
            .and_then(|v| v.trim().parse::<u32>().ok())
            .unwrap_or(default)
    }

    /// Whether a custom (non-default) session, profile or application is active.
    pub fn custom_ids_active(&self) -> bool {
        [
            "custom:session_id",
            "custom:profile_id",
            "custom:application_id",
        ]
        .iter()
        .any(|k| self.get(k).is_some_and(|v| v != "00000000"))
    }

    /// Whether the multiconfig drop rule (§4.3) rejects a CONFIG of `key` preceded by `ids`.
    pub fn drops(&self, key: &str, ids: Option<&[String; 3]>) -> bool {
        if !is_multiconfig_key(key) || !self.custom_ids_active() {
            return false;
        }
        let active = [
            self.get("custom:session_id").unwrap_or(""),
            self.get("custom:profile_id").unwrap_or(""),
            self.get("custom:application_id").unwrap_or(""),
        ];
        match ids {
            Some(ids) => ids
                .iter()
                .zip(active)
                .any(|(a, b)| !a.eq_ignore_ascii_case(b)),
            None => true,
        }
    }

    /// The current flight limits (the `outdoor_*` set when `control:outdoor` is TRUE).
    pub fn limits(&self) -> FlightLimits {
        let outdoor = self.get_bool("control:outdoor");
        let pick = |indoor: &str, out: &str, default: f64| {
            if outdoor {
                self.get_f64(out, default)
            } else {
                self.get_f64(indoor, default)
            }
        };
        FlightLimits {
            euler_angle_max_rad: pick(
                "control:euler_angle_max",
                "control:outdoor_euler_angle_max",
                0.20944,
            )
            .clamp(0.0, 0.52),
            vz_max_m_s: pick(
                "control:control_vz_max",
                "control:outdoor_control_vz_max",
                700.0,
            )
            .clamp(0.0, 2000.0)
                / 1000.0,
            yaw_max_rad_s: pick(
                "control:control_yaw",
                "control:outdoor_control_yaw",
                1.745329,
            )
            .clamp(0.0, 6.11),
            altitude_min_m: self.get_f64("control:altitude_min", 50.0).max(0.0) / 1000.0,
            altitude_max_m: self.get_f64("control:altitude_max", 3000.0).max(0.0) / 1000.0,
        }
    }

    /// The current video settings.
    pub fn video(&self) -> VideoSettings {
        VideoSettings {
            codec: self.get_u32("video:video_codec", 129),
            channel: self.get_u32("video:video_channel", 0),
            fps: self.get_u32("video:codec_fps", 30).clamp(1, 30),
        }
    }

    /// The config dump of TCP 5559: `section:key = value\n` per key (without the final 0x00).
    pub fn dump(&self) -> String {
        let mut out = String::new();
        for key in &self.order {
            if let Some(v) = self.values.get(key) {
                out.push_str(key);
                out.push_str(" = ");
                out.push_str(v);
                out.push('\n');
            }
        }
        out
    }

    /// The custom-configuration list of TCP 5559 (§4.4) without the final 0x00.
    pub fn custom_list(&self) -> String {
        let mut out = String::new();
        for (header, id_key, desc_key) in [
            ("[common]", "", ""),
            (
                "[applis]",
                "custom:application_id",
                "custom:application_desc",
            ),
            ("[profiles]", "custom:profile_id", "custom:profile_desc"),
            ("[sessions]", "custom:session_id", "custom:session_desc"),
        ] {
            out.push_str(header);
            out.push('\r');
            if let (Some(id), Some(desc)) = (self.get(id_key), self.get(desc_key)) {
                if id != "00000000" {
                    out.push_str(id);
                    out.push(',');
                    out.push_str(desc);
                    out.push('\r');
                }
            }
        }
        out
    }
}

/// `TRUE`/`FALSE` (any case) or an integer, as the drone reads booleans.
pub fn parse_bool(v: &str) -> bool {
    let v = v.trim();
    v.eq_ignore_ascii_case("TRUE") || v.parse::<i64>().is_ok_and(|n| n != 0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_give_sdk_limits() {
        let c = ConfigStore::new();
        let l = c.limits();
        assert!((l.euler_angle_max_rad - 0.20944).abs() < 1e-6);
        assert!((l.vz_max_m_s - 0.7).abs() < 1e-9);
        assert!((l.yaw_max_rad_s - 1.745329).abs() < 1e-9);
        assert_eq!(c.video().display_size(), (640, 360));
    }

    #[test]
    fn outdoor_selects_outdoor_limits() {
        let mut c = ConfigStore::new();
        c.set("control:outdoor", "TRUE");
        assert!((c.limits().euler_angle_max_rad - 0.349066).abs() < 1e-9);
    }

    #[test]
    fn dump_echoes_custom_ids_and_required_keys() {
        let mut c = ConfigStore::new();
        c.set("custom:session_id", "d2e081a3");
        let d = c.dump();
        assert!(d.contains("custom:session_id = d2e081a3\n"));
        for k in [
            "general:num_version_soft = 2.4.8\n",
            "general:navdata_demo = FALSE\n",
            "video:video_codec = 129\n",
        ] {
            assert!(d.contains(k), "{k}");
        }
    }

    #[test]
    fn drop_rule_only_with_custom_ids() {
        let mut c = ConfigStore::new();
        assert!(!c.drops("video:video_codec", None));
        c.set("custom:session_id", "d2e081a3");
        assert!(c.drops("video:video_codec", None));
        assert!(!c.drops("general:navdata_demo", None));
        let ids = [
            "d2e081a3".to_string(),
            "00000000".to_string(),
            "00000000".to_string(),
        ];
        assert!(!c.drops("video:video_codec", Some(&ids)));
    }
}
