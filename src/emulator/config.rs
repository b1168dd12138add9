//! The emulated drone's configuration store: every key as text (as the drone keeps it), the
//! SDK defaults, the values the flight controller reads, and the dump sent on TCP 5559.

use std::collections::BTreeMap;

/// The default id of a session, profile or application.
pub const DEFAULT_ID: &str = "00000000";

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
    ("control:indoor_euler_angle_max", "0.209440"),
    ("control:indoor_control_vz_max", "700.000000"),
    ("control:indoor_control_yaw", "1.745329"),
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

/// The ids a foreign application's session uses in [`ConfigStore::foreign_session`] (cvdrone's
/// fixed session, profile and application ids).
pub const FOREIGN_IDS: [&str; 3] = ["d2e081a3", "be27e2e4", "d87f7e0c"];

/// The limits `control:outdoor` switches between their `indoor_*` and `outdoor_*` sets.
const LIMIT_KEYS: [&str; 3] = ["euler_angle_max", "control_vz_max", "control_yaw"];

/// The keys that switch the active session, profile and application, in `CONFIG_IDS` order.
const ID_KEYS: [&str; 3] = [
    "custom:session_id",
    "custom:profile_id",
    "custom:application_id",
];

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
    /// Whether the live stream of the codec is MPEG-4 Visual (128 MPEG-4 360p, 130 MPEG-4 360p
    /// with 720p recording, 132 its SLRS variant, 136 MPEG-4 360p with H.264 360p recording).
    pub fn mpeg4_live(&self) -> bool {
        matches!(self.codec, 128 | 130 | 132 | 136)
    }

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
        .any(|k| self.get(k).is_some_and(|v| v != DEFAULT_ID))
    }

    /// The active (session, profile, application) ids.
    pub fn active_ids(&self) -> [&str; 3] {
        ID_KEYS.map(|k| self.get(k).unwrap_or(DEFAULT_ID))
    }

    /// Makes another application's session, profile and application ([`FOREIGN_IDS`]) active,
    /// as a drone last flown by that application is until it reboots.
    pub fn foreign_session(&mut self) {
        for (key, id) in ID_KEYS.iter().zip(FOREIGN_IDS) {
            self.set(key, id);
        }
    }

    /// Whether the multiconfig rule (§4.3) drops a CONFIG of `key` = `value` preceded by `ids`
    /// (the last CONFIG_IDS, if it came right before). With only default ids active every CONFIG
    /// is applied, with or without CONFIG_IDS (what clients written from the public docs do).
    /// With a custom session, profile or application active, a CONFIG is applied only when its
    /// CONFIG_IDS carry the active ids; a CONFIG of `custom:session_id` opens the session its
    /// CONFIG_IDS name (the SDK's switch: the new session in the ids and as the value), and one
    /// of `custom:profile_id` / `custom:application_id` inside the active session switches the
    /// profile / application to the one its CONFIG_IDS name.
    pub fn drops(&self, key: &str, value: &str, ids: Option<&[String; 3]>) -> bool {
        if !self.custom_ids_active() {
            return false;
        }
        let Some(ids) = ids else {
            return true;
        };
        let active = self.active_ids();
        let same = |i: usize| ids[i].eq_ignore_ascii_case(active[i]);
        match ID_KEYS.iter().position(|k| *k == key) {
            Some(0) => !ids[0].eq_ignore_ascii_case(value),
            Some(i) => !(same(0) && ids[i].eq_ignore_ascii_case(value)),
            None => !(same(0) && same(1) && same(2)),
        }
    }

    /// Stores a key a client sent, with the drone's side effects (DG): `control:outdoor` loads
    /// the `outdoor_*` (or `indoor_*`) limits into `euler_angle_max`, `control_vz_max` and
    /// `control_yaw`, and a write of one of those three is also filed under the set the current
    /// `control:outdoor` selects.
    pub fn apply(&mut self, key: &str, value: &str) {
        self.set(key, value);
        if key == "control:outdoor" {
            let prefix = if parse_bool(value) {
                "outdoor"
            } else {
                "indoor"
            };
            for name in LIMIT_KEYS {
                if let Some(v) = self
                    .get(&format!("control:{prefix}_{name}"))
                    .map(String::from)
                {
                    self.set(&format!("control:{name}"), &v);
                }
            }
        } else if let Some(name) = key
            .strip_prefix("control:")
            .filter(|n| LIMIT_KEYS.contains(n))
        {
            let prefix = if self.get_bool("control:outdoor") {
                "outdoor"
            } else {
                "indoor"
            };
            self.set(&format!("control:{prefix}_{name}"), value);
        }
    }

    /// The current flight limits (`euler_angle_max`, `control_vz_max`, `control_yaw`, which
    /// `control:outdoor` loads from its set), and the altitude range.
    pub fn limits(&self) -> FlightLimits {
        FlightLimits {
            euler_angle_max_rad: self
                .get_f64("control:euler_angle_max", 0.20944)
                .clamp(0.0, 0.52),
            vz_max_m_s: self
                .get_f64("control:control_vz_max", 700.0)
                .clamp(0.0, 2000.0)
                / 1000.0,
            yaw_max_rad_s: self
                .get_f64("control:control_yaw", 1.745329)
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
        c.apply("control:outdoor", "TRUE");
        let l = c.limits();
        assert!((l.euler_angle_max_rad - 0.349066).abs() < 1e-9);
        assert!((l.vz_max_m_s - 1.0).abs() < 1e-9);
        // A limit written while outdoor is the active one and is filed under outdoor_*.
        c.apply("control:euler_angle_max", "0.209440");
        assert!((c.limits().euler_angle_max_rad - 0.20944).abs() < 1e-9);
        assert_eq!(c.get("control:outdoor_euler_angle_max"), Some("0.209440"));
        c.apply("control:outdoor", "FALSE");
        assert_eq!(
            c.get("control:euler_angle_max"),
            Some("0.209440"),
            "indoor set"
        );
        c.apply("control:control_yaw", "3.0");
        assert_eq!(c.get("control:indoor_control_yaw"), Some("3.0"));
        c.apply("control:outdoor", "TRUE");
        assert_eq!(c.get("control:control_yaw"), Some("3.490659"));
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
        let ids = |a: &str, b: &str, c: &str| [a.to_string(), b.to_string(), c.to_string()];
        let mut c = ConfigStore::new();
        // Default ids: everything goes, with or without CONFIG_IDS.
        assert!(!c.drops("video:video_codec", "129", None));
        assert!(!c.drops("control:altitude_max", "4000", None));
        assert!(!c.drops("video:video_codec", "129", Some(&ids("1", "2", "3"))));
        c.foreign_session();
        assert_eq!(c.active_ids(), FOREIGN_IDS);
        // A foreign session: no ids or the default ids are dropped, for every category.
        assert!(c.drops("video:video_codec", "129", None));
        assert!(c.drops("general:navdata_demo", "TRUE", None));
        let default = ids("00000000", "00000000", "00000000");
        assert!(c.drops("control:altitude_max", "4000", Some(&default)));
        let foreign = ids(FOREIGN_IDS[0], FOREIGN_IDS[1], FOREIGN_IDS[2]);
        assert!(!c.drops("control:altitude_max", "4000", Some(&foreign)));
        // The SDK's switch: CONFIG_IDS with the new ids, then custom:session_id = the new one.
        let own = ids("b017d598", "aeefd0bf", "94f3c597");
        assert!(!c.drops("custom:session_id", "b017d598", Some(&own)));
        assert!(c.drops("custom:session_id", "b017d598", None));
        assert!(c.drops("custom:session_id", "12345678", Some(&own)));
        assert!(
            c.drops("custom:application_id", "94f3c597", Some(&own)),
            "foreign session"
        );
        c.set("custom:session_id", "b017d598");
        assert!(!c.drops("custom:application_id", "94f3c597", Some(&own)));
        assert!(
            c.drops("video:video_codec", "129", Some(&own)),
            "profile, app foreign"
        );
        c.set("custom:application_id", "94f3c597");
        c.set("custom:profile_id", "aeefd0bf");
        assert!(!c.drops("video:video_codec", "129", Some(&own)));
        assert!(c.drops("video:video_codec", "129", Some(&foreign)));
    }
}
