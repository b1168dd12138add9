//! `navdata.csv` beside a drone session's `flown.csv`: one row of navdata per recorded frame
//! (battery, altitude, control state, attitude, velocities, state bits), append-only and written
//! through to the file row by row, so a killed process loses at most the row in flight.

use super::client::Status;
use super::navdata::ctrl;
use crate::{Error, Result};
use std::fmt::Write as _;
use std::fs::{File, OpenOptions};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The file name of the navdata log inside a session directory.
pub const NAVDATA_FILE: &str = "navdata.csv";

/// The header of `navdata.csv`; `frame` and `t_s` join it with `flown.csv`.
pub const NAVDATA_HEADER: &str = "frame,t_s,navdata_age_ms,battery_pct,altitude_m,ctrl_state,\
ctrl_minor,psi_deg,theta_deg,phi_deg,vx_mps,vy_mps,vz_mps,state,phase";

/// The flight phase of a recorded frame (the `phase` column; sessions written before it have
/// no such column, and readers take the column by name).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlightPhase {
    /// Flying forward: the pilot's forward switch on and the last PCMD not a hover.
    Forward,
    /// Hovering (before or after forward flight, the switch off, or a safety hover).
    Hover,
}

impl FlightPhase {
    /// The column's text: `forward` or `hover`.
    pub fn name(self) -> &'static str {
        match self {
            FlightPhase::Forward => "forward",
            FlightPhase::Hover => "hover",
        }
    }
}

/// The navdata values of one frame, taken from a [`Status`] when the frame arrives.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NavRow {
    /// Age of the newest navdata packet at the snapshot, seconds (`None`: none yet).
    pub navdata_age_s: Option<f64>,
    /// Demo values, when the latest packet had the demo option.
    pub demo: Option<super::navdata::Demo>,
    /// Drone state bits of the latest packet (0 without navdata).
    pub state: u32,
    /// The frame's flight phase (empty in the file when unknown).
    pub phase: Option<FlightPhase>,
}

impl NavRow {
    /// The values of `status` (no allocation).
    pub fn of(status: &Status) -> NavRow {
        NavRow {
            navdata_age_s: status.navdata_age.map(|a| a.as_secs_f64()),
            demo: status.navdata.as_ref().and_then(|n| n.demo),
            state: status.state(),
            phase: None,
        }
    }
}

/// Appends navdata rows to `DIR/navdata.csv`.
pub struct NavdataLog {
    path: PathBuf,
    file: File,
    line: String,
    rows: usize,
}

impl NavdataLog {
    /// Starts `dir/navdata.csv` with its header, replacing any earlier one (the caller decides,
    /// as the session writer does, whether `dir` may be written).
    pub fn create(dir: impl AsRef<Path>) -> Result<NavdataLog> {
        let path = dir.as_ref().join(NAVDATA_FILE);
        crate::atomic::write(&path, format!("{NAVDATA_HEADER}\n").as_bytes())?;
        let file = OpenOptions::new()
            .append(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        Ok(NavdataLog {
            path,
            file,
            line: String::new(),
            rows: 0,
        })
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Rows written so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Appends the row of frame `frame` (flight time `t_s`) in one write.
    pub fn append(&mut self, frame: usize, t_s: f64, row: &NavRow) -> Result<()> {
        format_row(&mut self.line, frame, t_s, row);
        self.file
            .write_all(self.line.as_bytes())
            .map_err(|e| Error::io(&self.path, e))?;
        self.file.flush().map_err(|e| Error::io(&self.path, e))?;
        self.rows += 1;
        Ok(())
    }

    /// Syncs the file to disk (at the end of the flight).
    pub fn sync(&self) -> Result<()> {
        self.file.sync_all().map_err(|e| Error::io(&self.path, e))
    }
}

/// Formats one CSV row (with its line break) into `line`; demo fields are empty without demo.
pub fn format_row(line: &mut String, frame: usize, t_s: f64, row: &NavRow) {
    line.clear();
    // Writing to a String cannot fail.
    let _ = write!(line, "{frame},{t_s:.4},");
    if let Some(age) = row.navdata_age_s {
        let _ = write!(line, "{:.1}", age * 1e3);
    }
    match &row.demo {
        Some(d) => {
            let _ = write!(
                line,
                ",{},{:.3},{},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
                d.battery_percent,
                f64::from(d.altitude_mm) / 1000.0,
                ctrl::name(d.major()),
                d.minor(),
                d.psi_mdeg / 1000.0,
                d.theta_mdeg / 1000.0,
                d.phi_mdeg / 1000.0,
                d.vx / 1000.0,
                d.vy / 1000.0,
                d.vz / 1000.0
            );
        }
        None => line.push_str(",,,,,,,,,,"),
    }
    let _ = writeln!(
        line,
        ",0x{:08X},{}",
        row.state,
        row.phase.map_or("", FlightPhase::name)
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drone::navdata::Demo;

    #[test]
    fn rows_have_the_header_columns() {
        let columns = NAVDATA_HEADER.split(',').count();
        let demo = Demo {
            ctrl_state: (3 << 16) | 1,
            battery_percent: 87,
            psi_mdeg: -12_500.0,
            altitude_mm: 1_234,
            vx: 250.0,
            ..Demo::default()
        };
        let mut line = String::new();
        let row = NavRow {
            navdata_age_s: Some(0.012),
            demo: Some(demo),
            state: 0x8000_0001,
            phase: Some(FlightPhase::Forward),
        };
        format_row(&mut line, 7, 1.5, &row);
        assert_eq!(
            line,
            "7,1.5000,12.0,87,1.234,FLYING,1,-12.500,0.000,0.000,0.250,0.000,0.000,0x80000001,forward\n"
        );
        assert_eq!(line.trim_end().split(',').count(), columns);
        format_row(&mut line, 0, 0.0, &NavRow::default());
        assert_eq!(line.trim_end().split(',').count(), columns);
        assert_eq!(line, "0,0.0000,,,,,,,,,,,,0x00000000,\n");
    }

    #[test]
    fn log_appends_after_the_header() {
        let dir = std::env::temp_dir().join(format!("sudav-navlog-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut log = NavdataLog::create(&dir).unwrap();
        log.append(0, 0.25, &NavRow::default()).unwrap();
        log.append(1, 0.5, &NavRow::default()).unwrap();
        log.sync().unwrap();
        let text = std::fs::read_to_string(log.path()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[0], NAVDATA_HEADER);
        assert!(lines[2].starts_with("1,0.5000,"));
        assert_eq!(log.rows(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
