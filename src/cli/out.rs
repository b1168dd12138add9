//! Printing that survives a closed reader: `sudav fly ... | head -1` or a terminal that went away
//! must not panic the way `println!` does ("failed printing to stdout").
//!
//! [`outln!`] writes one line to stdout and returns from the caller with the write's error: a
//! closed pipe becomes [`Closed`], which `main` turns into a quiet exit (status 0) after the
//! command has cleaned up (a drone flight lands and closes its session first). [`warnln!`]
//! writes warnings and progress to stderr and ignores a closed one.

use std::fmt;
use std::io::{self, Write};

/// The reader of stdout or stderr went away (EPIPE): nothing more can be printed.
#[derive(Debug)]
pub struct Closed(pub &'static str);

impl fmt::Display for Closed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} was closed", self.0)
    }
}

impl std::error::Error for Closed {}

/// Writes one line of `args` to `out`, named `name` in errors.
fn line(mut out: impl Write, name: &'static str, args: fmt::Arguments<'_>) -> anyhow::Result<()> {
    match out
        .write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush())
    {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Err(Closed(name).into()),
        Err(e) => Err(anyhow::Error::new(e).context(format!("writing {name}"))),
    }
}

/// Writes one line to stdout; [`Closed`] when its reader went away.
pub fn stdout_line(args: fmt::Arguments<'_>) -> anyhow::Result<()> {
    line(io::stdout().lock(), "standard output", args)
}

/// Writes one line to stderr; [`Closed`] when its reader went away.
pub fn stderr_line(args: fmt::Arguments<'_>) -> anyhow::Result<()> {
    line(io::stderr().lock(), "standard error", args)
}

/// Writes bytes to stdout; [`Closed`] when its reader went away.
pub fn stdout_bytes(bytes: &[u8]) -> anyhow::Result<()> {
    let mut out = io::stdout().lock();
    match out.write_all(bytes).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Err(Closed("standard output").into()),
        Err(e) => Err(anyhow::Error::new(e).context("writing standard output")),
    }
}

/// Whether `err` is (or was caused by) a closed stdout or stderr, or any broken pipe.
pub fn is_closed(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause.is::<Closed>()
            || cause
                .downcast_ref::<io::Error>()
                .is_some_and(|e| e.kind() == io::ErrorKind::BrokenPipe)
    })
}

/// `println!` that returns from the enclosing function (`anyhow::Result`) when stdout fails.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::cli::out::stdout_line(format_args!($($arg)*))?
    };
}

/// `eprintln!` for warnings and progress where no error can be returned: a closed stderr is
/// ignored (the command's result still reaches stdout or the exit status).
macro_rules! warnln {
    ($($arg:tt)*) => {
        {
            let _ = $crate::cli::out::stderr_line(format_args!($($arg)*));
        }
    };
}

pub(crate) use {outln, warnln};

#[cfg(test)]
mod tests {
    use super::*;

    struct Broken;
    impl Write for Broken {
        fn write(&mut self, _: &[u8]) -> io::Result<usize> {
            Err(io::Error::from(io::ErrorKind::BrokenPipe))
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_broken_pipe_is_closed_and_other_errors_are_not() {
        let err = line(Broken, "standard output", format_args!("x")).unwrap_err();
        assert!(is_closed(&err), "{err}");
        assert!(!is_closed(&anyhow::anyhow!("disk full")));
        let wrapped = anyhow::Error::new(io::Error::from(io::ErrorKind::BrokenPipe)).context("a");
        assert!(is_closed(&wrapped));
        let mut v = Vec::new();
        line(&mut v, "x", format_args!("a {}", 1)).unwrap();
        assert_eq!(v, b"a 1\n");
    }
}
