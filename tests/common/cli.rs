//! Running the `sudav` binary from a test: the command, and a check that it succeeded.

use std::process::{Command, Output};

/// The `sudav` binary built for these tests.
pub fn sudav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sudav"))
}

/// Panics with the command's stderr unless it exited with success; returns the output.
pub fn succeeded(out: Output) -> Output {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}
