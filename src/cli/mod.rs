//! One file per subcommand: argument checks, progress output, calls into the library.

pub mod bench;
pub mod check;
pub mod compare;
pub mod dagger;
pub mod drone_flight;
pub mod emulate;
pub mod features;
pub mod fly;
pub mod keys;
pub mod out;
pub mod predict;
pub mod record;
pub mod relabel;
pub mod term;
pub mod train;
pub mod watch;

/// Prints an error as one line, `error: <what>`, with its causes joined by `: `.
pub fn report_error(err: &anyhow::Error) {
    let mut line = format!("error: {err}");
    for cause in err.chain().skip(1) {
        let cause = cause.to_string();
        if !line.contains(&cause) {
            line.push_str(": ");
            line.push_str(&cause);
        }
    }
    // A closed stderr cannot show the error either: the exit status still does.
    let _ = out::stderr_line(format_args!("{line}"));
}
