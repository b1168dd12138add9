//! The simulator settings of the studies that take them from the environment.
use sudav::sim::SimSettings;

/// The settings in the JSON file `SETTINGS` names (the defaults without it); an error names
/// the file and what was wrong with it.
pub fn settings_from_env() -> Result<SimSettings, String> {
    let Ok(p) = std::env::var("SETTINGS") else {
        return Ok(SimSettings::default());
    };
    let text = std::fs::read_to_string(&p).map_err(|e| format!("SETTINGS {p}: {e}"))?;
    serde_json::from_str(&text).map_err(|e| format!("SETTINGS {p}: {e}"))
}
