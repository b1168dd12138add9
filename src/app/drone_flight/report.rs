//! What the drone flight tells its caller: progress [`Event`]s as it flies, and the [`Report`]
//! (with the [`Failure`], if any) when it is down.

use crate::drone::client::Status;
use crate::drone::safety::LandReason;
use crate::flight::Ending;
use crate::Error;
use std::path::PathBuf;

/// What the flight tells its caller as it goes.
pub enum Event<'a> {
    /// A progress line ("airborne at 1.00 m, battery 80 %", "hovering: ...").
    Progress(&'a str),
    /// The drone is connected: from now on the pilot's keys are read (the terminal goes raw).
    Connected,
    /// The drone is down (or landing gave up): the keys are no longer read.
    Landed,
}

/// Where a flight failed, for the message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Creating the session directory (nothing flew).
    CreateSession,
    /// Connecting (nothing flew).
    Connect,
    /// The caller's event handler (setting the terminal up).
    Caller,
    /// Clearing an emergency and the pre-flight gate (nothing flew).
    Preflight,
    /// Flat trim, take-off and the climb.
    TakeOff,
    /// Waiting for the start key.
    Hover,
    /// The forward flight.
    Forward,
    /// The landing.
    Landing,
    /// Finishing the session files.
    SaveSession,
}

/// A failure of the flight and the phase it happened in.
#[derive(Debug)]
pub struct Failure {
    /// Where.
    pub phase: Phase,
    /// What.
    pub error: Error,
}

pub(super) fn at(phase: Phase) -> impl FnOnce(Error) -> Failure {
    move |error| Failure { phase, error }
}

/// The saved session of a flight.
#[derive(Clone, Debug)]
pub struct SessionReport {
    /// Its directory.
    pub dir: PathBuf,
    /// Frames written.
    pub frames: usize,
    /// Rows of navdata.csv.
    pub navdata_rows: usize,
}

/// How the flight went (also when it failed after connecting).
pub struct Report {
    /// Frames commanded in forward flight.
    pub frames: usize,
    /// Seconds of forward flight.
    pub forward_s: f64,
    /// How it ended (`None`: it never flew forward and nothing ended it).
    pub ending: Option<Ending>,
    /// The drone's state after the landing.
    pub status: Status,
    /// The session, if one was saved.
    pub session: Option<SessionReport>,
    /// The first failure, if any (the drone has landed anyway).
    pub failure: Option<Failure>,
}

impl Report {
    /// Frames per second of forward flight.
    pub fn fps(&self) -> f64 {
        if self.forward_s > 0.0 {
            self.frames as f64 / self.forward_s
        } else {
            0.0
        }
    }
}

/// The name of a safety landing's reason in messages.
pub fn land_reason_name(r: LandReason) -> &'static str {
    match r {
        LandReason::Interrupted => "interrupted",
        LandReason::NavdataLost => "navdata lost",
        LandReason::LowBattery => "low battery",
        LandReason::Fault(_) => "fault bit",
    }
}
