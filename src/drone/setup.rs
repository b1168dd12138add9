//! The configuration sudav writes to the drone at every connection (protocol doc §4): its own
//! multiconfig session, profile and application (ids derived as the SDK derives them), navdata
//! demo mode, the front camera in H.264 360p, an altitude ceiling above the requested altitude,
//! and the flight limits. The client sends each key as `CONFIG_IDS` + `CONFIG` and waits for
//! the ACK of state bit 6 before the next one (`client.rs`).
//!
//! Why sudav opens its own session instead of reading the active ids from the config dump on
//! TCP 5559: the drone keeps these keys from whatever application ran last, and with another
//! application's session active it drops every `CONFIG` that does not carry that session's ids.
//! Writing into the other application's session would change its settings for its next flight;
//! switching to a session of our own, as the SDK does at start (`ardrone_general_navdata.c`),
//! needs no second connection, changes nothing that belongs to the other application, and the
//! values sudav writes are then the ones in force.

use crate::{Error, Result};

/// The SDK version string the SDK mixes into the application id (`ardrone_gen_appid`; the
/// ardrone_autonomy driver passes "2.0").
pub const SDK_VERSION: &str = "2.0";
/// The application name whose CRC-32 is sudav's application id.
pub const APPLICATION_NAME: &str = "sudav";
/// The user (profile) name whose CRC-32 is sudav's profile id.
pub const PROFILE_NAME: &str = "sudav";
/// The name whose CRC-32 is sudav's session id (fixed; see [`ConfigIds::sudav`]).
pub const SESSION_NAME: &str = "sudav:session";
/// The default id of a session, profile or application (`DEFAULT_CONFIG_ID`).
pub const DEFAULT_ID: &str = "00000000";

/// `video:video_codec` value of H.264 360p live (`H264_360P_CODEC`, 0x81).
pub const H264_360P_CODEC: u32 = 129;
/// `video:video_channel` value of the front camera (`ZAP_CHANNEL_HORI`).
pub const FRONT_CAMERA: u32 = 0;
/// The drone's default ceiling, millimetres (`default_altitude_max`).
pub const DEFAULT_ALTITUDE_MAX_MM: u32 = 3000;
/// Margin of the ceiling above the requested altitude, millimetres.
pub const CEILING_MARGIN_MM: u32 = 1000;
/// The lowest ceiling sudav sets, millimetres (above the ~1 m the take-off climbs to).
pub const MIN_CEILING_MM: u32 = 2000;
/// The SDK's default full-scale tilt, radians (`MAX_EULER_ANGLES_REF`, 12 degrees).
pub const EULER_ANGLE_MAX_RAD: f32 = 12.0 * std::f32::consts::PI / 180.0;
/// The SDK's default full-scale vertical speed, mm/s (`default_control_vz_max`).
pub const CONTROL_VZ_MAX_MM_S: f32 = 700.0;
/// The SDK's default full-scale yaw rate, rad/s (`default_control_yaw`, 100 degrees/s).
pub const CONTROL_YAW_RAD_S: f32 = 100.0 * std::f32::consts::PI / 180.0;

/// CRC-32 (IEEE 802.3, reflected, as PNG and zlib; the SDK's `ardrone_crc_32`).
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

/// A multiconfig id as the SDK prints it: 8 lowercase hex digits (`"%08x"`).
pub fn format_id(id: u32) -> String {
    format!("{id:08x}")
}

/// A float value as the SDK writes it in `CONFIG` (`"%f"`: six decimals).
pub fn format_float(x: f32) -> String {
    format!("{x:.6}")
}

/// A boolean value as the SDK writes it in `CONFIG` (`TRUE` / `FALSE`).
pub fn format_bool(b: bool) -> &'static str {
    if b {
        "TRUE"
    } else {
        "FALSE"
    }
}

/// The (session, profile, application) ids carried by every `CONFIG_IDS`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ConfigIds {
    /// Session id (8 hex digits).
    pub session: String,
    /// Profile (user) id (8 hex digits).
    pub profile: String,
    /// Application id (8 hex digits).
    pub application: String,
}

impl ConfigIds {
    /// The default ids (`00000000` each): the drone's default configuration.
    pub fn defaults() -> Self {
        ConfigIds {
            session: DEFAULT_ID.into(),
            profile: DEFAULT_ID.into(),
            application: DEFAULT_ID.into(),
        }
    }

    /// sudav's ids, derived as the SDK derives them (`ardrone_gen_ids.c`): the application id is
    /// the CRC-32 of `"sudav:2.0"`, the profile id the CRC-32 of the user name `"sudav"`. The SDK
    /// draws a random session id per run after deleting every session on the drone (`-all`);
    /// sudav deletes nothing that belongs to other applications, so it reuses one fixed session
    /// (the CRC-32 of `"sudav:session"`) instead of leaving a new one on the drone per run.
    pub fn sudav() -> Self {
        let id = |text: &str| format_id(crc32(text.as_bytes()));
        ConfigIds {
            session: id(SESSION_NAME),
            profile: id(PROFILE_NAME),
            application: id(&format!("{APPLICATION_NAME}:{SDK_VERSION}")),
        }
    }

    /// Whether all three are the default id.
    pub fn is_default(&self) -> bool {
        [&self.session, &self.profile, &self.application]
            .iter()
            .all(|id| id.as_str() == DEFAULT_ID)
    }

    /// The ids in `CONFIG_IDS` order, each checked to be exactly 8 hex digits.
    pub fn checked(&self) -> Result<[String; 3]> {
        let ids = [
            self.session.clone(),
            self.profile.clone(),
            self.application.clone(),
        ];
        for (what, id) in ["session", "profile", "application"].iter().zip(&ids) {
            if id.len() != 8 || !id.bytes().all(|b| b.is_ascii_hexdigit()) {
                return Err(Error::invalid(
                    format!("{what} id"),
                    format!("{id:?} (must be exactly 8 hex digits)"),
                ));
            }
        }
        Ok(ids)
    }
}

/// What sudav configures on the drone, in SI-suffixed units.
#[derive(Clone, Debug, PartialEq)]
pub struct Setup {
    /// The ids sent with every `CONFIG`; non-default ids are switched to first.
    pub ids: ConfigIds,
    /// `control:altitude_max`, millimetres.
    pub altitude_max_mm: u32,
    /// `control:euler_angle_max`, radians.
    pub euler_angle_max_rad: f32,
    /// `control:control_vz_max`, mm/s.
    pub control_vz_max_mm_s: f32,
    /// `control:control_yaw`, rad/s.
    pub control_yaw_rad_s: f32,
    /// `control:outdoor`: flying outside (wind compensation).
    pub outdoor: bool,
    /// `control:flight_without_shell`: flying without the indoor hull.
    pub without_shell: bool,
}

impl Default for Setup {
    fn default() -> Self {
        Setup {
            ids: ConfigIds::sudav(),
            altitude_max_mm: ceiling_mm(1.0),
            euler_angle_max_rad: EULER_ANGLE_MAX_RAD,
            control_vz_max_mm_s: CONTROL_VZ_MAX_MM_S,
            control_yaw_rad_s: CONTROL_YAW_RAD_S,
            outdoor: false,
            without_shell: false,
        }
    }
}

/// The ceiling for a flight at `altitude_m`: [`CEILING_MARGIN_MM`] above it, at least
/// [`MIN_CEILING_MM`] (a NaN or negative altitude counts as 0).
pub fn ceiling_mm(altitude_m: f32) -> u32 {
    let mm = if altitude_m.is_finite() && altitude_m > 0.0 {
        (altitude_m * 1000.0).round().min(100_000.0) as u32
    } else {
        0
    };
    (mm + CEILING_MARGIN_MM).max(MIN_CEILING_MM)
}

impl Setup {
    /// One line saying what is configured, for the user.
    pub fn describe(&self) -> String {
        let session = if self.ids.is_default() {
            "the default session".to_string()
        } else {
            format!("sudav's own session {}", self.ids.session)
        };
        format!(
            "{session}, H.264 360p from the front camera, ceiling {:.1} m, {}, {}, limits \
             {:.0} deg tilt / {:.1} m/s climb / {:.0} deg/s yaw",
            f64::from(self.altitude_max_mm) / 1000.0,
            if self.outdoor { "outdoor" } else { "indoor" },
            if self.without_shell {
                "no indoor hull"
            } else {
                "indoor hull"
            },
            self.euler_angle_max_rad.to_degrees(),
            self.control_vz_max_mm_s / 1000.0,
            self.control_yaw_rad_s.to_degrees()
        )
    }

    /// The keys in the order they are sent: the session, application and profile switches (the
    /// SDK's order; only for non-default ids), `general:navdata_demo`, the video keys, then
    /// `control:outdoor` before the limits (the drone files a limit under the indoor or outdoor
    /// set the flag selects), the ceiling and the hull.
    pub fn keys(&self) -> Vec<(&'static str, String)> {
        let mut keys = Vec::with_capacity(12);
        if !self.ids.is_default() {
            keys.push(("custom:session_id", self.ids.session.clone()));
            keys.push(("custom:application_id", self.ids.application.clone()));
            keys.push(("custom:profile_id", self.ids.profile.clone()));
        }
        keys.push(("general:navdata_demo", format_bool(true).into()));
        keys.push(("video:video_codec", H264_360P_CODEC.to_string()));
        keys.push(("video:video_channel", FRONT_CAMERA.to_string()));
        keys.push(("control:outdoor", format_bool(self.outdoor).into()));
        keys.push((
            "control:euler_angle_max",
            format_float(self.euler_angle_max_rad),
        ));
        keys.push((
            "control:control_vz_max",
            format_float(self.control_vz_max_mm_s),
        ));
        keys.push(("control:control_yaw", format_float(self.control_yaw_rad_s)));
        keys.push(("control:altitude_max", self.altitude_max_mm.to_string()));
        keys.push((
            "control:flight_without_shell",
            format_bool(self.without_shell).into(),
        ));
        keys
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drone::at::{AtCommand, AtSequencer};

    #[test]
    fn crc32_is_the_standard_one() {
        // The CRC-32 check value of the catalogue of parametrised CRCs, and zlib's crc32.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"sudav:2.0"), 0x94F3_C597);
    }

    #[test]
    fn sudav_ids_are_the_sdk_derivation() {
        // Computed independently with Python's zlib.crc32 and "%08x".
        let ids = ConfigIds::sudav();
        assert_eq!(ids.application, "94f3c597");
        assert_eq!(ids.profile, "aeefd0bf");
        assert_eq!(ids.session, "b017d598");
        assert!(!ids.is_default());
        assert!(ConfigIds::defaults().is_default());
        assert!(ids.checked().is_ok());
        let bad = ConfigIds {
            profile: "0000000g".into(),
            ..ConfigIds::defaults()
        };
        let err = bad.checked().unwrap_err().to_string();
        assert!(err.contains("profile id"), "{err}");
        let short = ConfigIds {
            session: "0000000".into(),
            ..ConfigIds::defaults()
        };
        assert!(short.checked().is_err());
    }

    #[test]
    fn values_use_the_sdk_text_formats_and_units() {
        // The SDK prints floats with "%f" and booleans as TRUE/FALSE (ardrone_at_mutex.c);
        // its defaults are 12000 mdeg, 700 mm/s and 100000 mdeg/s.
        assert_eq!(format_float(EULER_ANGLE_MAX_RAD), "0.209440");
        assert_eq!(format_float(CONTROL_VZ_MAX_MM_S), "700.000000");
        assert_eq!(format_float(CONTROL_YAW_RAD_S), "1.745329");
        assert_eq!(format_bool(true), "TRUE");
        assert_eq!(format_bool(false), "FALSE");
        assert_eq!(ceiling_mm(4.0), 5000);
        assert_eq!(ceiling_mm(1.0), 2000);
        assert_eq!(ceiling_mm(0.0), 2000);
        assert_eq!(ceiling_mm(f32::NAN), 2000);
        assert!(ceiling_mm(2.5) > DEFAULT_ALTITUDE_MAX_MM);
    }

    #[test]
    fn keys_in_sdk_order_and_as_at_text() {
        let setup = Setup {
            altitude_max_mm: ceiling_mm(4.0),
            outdoor: true,
            without_shell: true,
            ..Setup::default()
        };
        let keys = setup.keys();
        let names: Vec<&str> = keys.iter().map(|(k, _)| *k).collect();
        assert_eq!(
            names,
            [
                "custom:session_id",
                "custom:application_id",
                "custom:profile_id",
                "general:navdata_demo",
                "video:video_codec",
                "video:video_channel",
                "control:outdoor",
                "control:euler_angle_max",
                "control:control_vz_max",
                "control:control_yaw",
                "control:altitude_max",
                "control:flight_without_shell",
            ]
        );
        let text = |k: &str| keys.iter().find(|(n, _)| *n == k).unwrap().1.clone();
        assert_eq!(text("video:video_codec"), "129");
        assert_eq!(text("video:video_channel"), "0");
        assert_eq!(text("control:altitude_max"), "5000");
        assert_eq!(text("control:outdoor"), "TRUE");
        assert_eq!(text("control:flight_without_shell"), "TRUE");
        // AT*CONFIG_IDS=seq,"ses","usr","app" then AT*CONFIG=seq,"key","value" (at_msgs.h;
        // cvdrone's command.cpp sends the same text).
        let ids = setup.ids.checked().unwrap();
        let [session, profile, application] = ids;
        let mut seq = AtSequencer::new();
        let grams = seq.pack(&[
            AtCommand::ConfigIds {
                session,
                profile,
                application,
            },
            AtCommand::config("control:altitude_max", &text("control:altitude_max")).unwrap(),
        ]);
        assert_eq!(
            String::from_utf8(grams[0].clone()).unwrap(),
            "AT*CONFIG_IDS=1,\"b017d598\",\"aeefd0bf\",\"94f3c597\"\r\
             AT*CONFIG=2,\"control:altitude_max\",\"5000\"\r"
        );
        // Default ids switch nothing.
        let plain = Setup {
            ids: ConfigIds::defaults(),
            ..Setup::default()
        };
        assert_eq!(plain.keys()[0].0, "general:navdata_demo");
    }
}
