//! Why a flight stops early, and the one way a stop is requested: a shared [`StopHandle`] that a
//! pilot's keys, a gamepad or the process's terminating signals (SIGINT, SIGTERM, SIGHUP,
//! SIGQUIT and SIGPIPE, through `signal-hook`) set, and that the vehicle reads before each
//! command.
//!
//! Each of these signals would otherwise end the process with the drone still in the air (a
//! closed terminal sends SIGHUP; a closed pipe on stdout or stderr sends SIGPIPE where the
//! process does not ignore it). With the handlers installed they only set the process's stop
//! flag: the drone's AT thread lands it, the flight loop ends with a landing, and the session
//! is closed with its ending before the process exits.
//!
//! A stop is not an error: it is asked for, and the flight ends with a landing.

use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{Arc, OnceLock};

/// Why a flight was asked to stop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// The pilot asked to land (q, Esc, Ctrl-C as a key).
    Land,
    /// The pilot asked for the emergency cut-off (`!`): the motors stop at once.
    Emergency,
    /// The pilot ended the flight (the cockpit's quit, a gamepad's Select).
    Quit,
    /// The process received a terminating signal (or panicked): land now.
    Signal,
}

impl StopReason {
    /// A short name for messages.
    pub fn name(self) -> &'static str {
        match self {
            StopReason::Land => "landing requested",
            StopReason::Emergency => "emergency cut-off requested",
            StopReason::Quit => "the pilot ended the flight",
            StopReason::Signal => "interrupted",
        }
    }

    fn code(self) -> u8 {
        match self {
            StopReason::Land => 1,
            StopReason::Quit => 2,
            StopReason::Signal => 3,
            StopReason::Emergency => 4,
        }
    }

    fn of_code(code: u8) -> Option<StopReason> {
        match code {
            1 => Some(StopReason::Land),
            2 => Some(StopReason::Quit),
            3 => Some(StopReason::Signal),
            4 => Some(StopReason::Emergency),
            _ => None,
        }
    }
}

/// A shared stop request: clones see the same request, from any thread. The first request
/// stays, except that an emergency cut-off replaces any other (it is the stronger action).
#[derive(Clone, Debug, Default)]
pub struct StopHandle(Arc<AtomicU8>);

impl StopHandle {
    /// A handle with no request.
    pub fn new() -> Self {
        Self::default()
    }

    /// Requests a stop for `reason`.
    pub fn request(&self, reason: StopReason) {
        if reason == StopReason::Emergency {
            self.0.store(reason.code(), Ordering::SeqCst);
        } else {
            let _ = self
                .0
                .compare_exchange(0, reason.code(), Ordering::SeqCst, Ordering::SeqCst);
        }
    }

    /// Requests a landing.
    pub fn land(&self) {
        self.request(StopReason::Land);
    }

    /// Requests the emergency cut-off.
    pub fn emergency(&self) {
        self.request(StopReason::Emergency);
    }

    /// The stop asked of this handle, if any (a process signal is [`signalled`]).
    pub fn requested(&self) -> Option<StopReason> {
        StopReason::of_code(self.0.load(Ordering::SeqCst))
    }

    /// The stop asked of this handle, or [`StopReason::Signal`] after a terminating signal.
    pub fn reason(&self) -> Option<StopReason> {
        self.requested()
            .or_else(|| signalled().then_some(StopReason::Signal))
    }
}

/// Terminating signals that end a flight with a landing instead of killing the process.
pub const SIGNALS: [i32; 5] = [
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
    signal_hook::consts::SIGQUIT,
    signal_hook::consts::SIGPIPE,
];

fn process_flag() -> &'static Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| Arc::new(AtomicBool::new(false)))
}

/// Installs the handlers of [`SIGNALS`] (once per process): each only sets the process's stop
/// flag, which every drone's AT thread and every [`StopHandle::reason`] read.
pub fn install_signal_handlers() -> std::io::Result<()> {
    static ONCE: OnceLock<Result<(), String>> = OnceLock::new();
    let done = ONCE.get_or_init(|| {
        for signal in SIGNALS {
            signal_hook::flag::register(signal, Arc::clone(process_flag()))
                .map_err(|e| format!("signal {signal}: {e}"))?;
        }
        Ok(())
    });
    done.clone().map_err(std::io::Error::other)
}

/// Sets the process's stop flag as a signal would (a panic does this: every drone lands).
pub fn raise_process_stop() {
    process_flag().store(true, Ordering::SeqCst);
}

/// Whether a terminating signal (or [`raise_process_stop`]) has asked this process to stop. It
/// stays set: nothing takes off again in this process.
pub fn signalled() -> bool {
    process_flag().load(Ordering::SeqCst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_request_stays_but_emergency_wins() {
        let h = StopHandle::new();
        assert_eq!(h.requested(), None);
        let other = h.clone();
        other.land();
        h.request(StopReason::Quit);
        assert_eq!(h.requested(), Some(StopReason::Land));
        h.emergency();
        assert_eq!(other.requested(), Some(StopReason::Emergency));
        other.land();
        assert_eq!(h.requested(), Some(StopReason::Emergency));
    }
}
