//! The restricted CSV of the session files: comma-separated, no quoting, `\n` line ends (a `\r`
//! before it is accepted), one header line. Reading keeps line numbers and notices a torn last
//! line (one without its `\n`, as a killed writer leaves it).

use crate::{Error, Result};
use std::path::Path;

/// One data line of a file.
pub(crate) struct Line<'a> {
    /// 1-based line number.
    pub number: usize,
    /// The comma-separated fields, each trimmed of surrounding blanks.
    pub fields: Vec<&'a str>,
    /// Whether this is the last line and it has no line end (possibly torn).
    pub unterminated: bool,
}

/// Splits `text` into its header fields and data lines; blank lines are skipped.
pub(crate) fn split<'a>(path: &Path, text: &'a str) -> Result<(Vec<&'a str>, Vec<Line<'a>>)> {
    split_lines(path, text, false)
}

/// [`split`] for files people write: blank lines and lines starting with `#` are skipped
/// everywhere, also before the header (line numbers still count them).
pub(crate) fn split_commented<'a>(
    path: &Path,
    text: &'a str,
) -> Result<(Vec<&'a str>, Vec<Line<'a>>)> {
    split_lines(path, text, true)
}

fn split_lines<'a>(
    path: &Path,
    text: &'a str,
    comments: bool,
) -> Result<(Vec<&'a str>, Vec<Line<'a>>)> {
    let ends_with_newline = text.ends_with('\n');
    let raw: Vec<&str> = text.split_terminator('\n').collect();
    let skipped = |l: &str| comments && (l.trim().is_empty() || l.trim_start().starts_with('#'));
    let Some(first) = raw.iter().position(|l| !skipped(l)) else {
        return Err(Error::parse(
            path,
            1,
            "empty file: the header line is missing",
        ));
    };
    let header = fields(raw[first]);
    let mut lines = Vec::with_capacity(raw.len());
    let last = raw.len() - 1;
    for (i, l) in raw.iter().enumerate().skip(first + 1) {
        let l = l.strip_suffix('\r').unwrap_or(l);
        if l.trim().is_empty() || skipped(l) {
            continue;
        }
        lines.push(Line {
            number: i + 1,
            fields: fields(l),
            unterminated: i == last && !ends_with_newline,
        });
    }
    Ok((header, lines))
}

fn fields(line: &str) -> Vec<&str> {
    let line = line.strip_suffix('\r').unwrap_or(line);
    line.split(',').map(str::trim).collect()
}

/// Checks a header against the expected column names.
pub(crate) fn check_header(path: &Path, header: &[&str], expected: &[&str]) -> Result<()> {
    if header != expected {
        return Err(Error::parse(
            path,
            1,
            format!(
                "header is `{}`, expected `{}`",
                header.join(","),
                expected.join(",")
            ),
        ));
    }
    Ok(())
}

/// Parses a field as `T`, naming the column and the value when it fails.
pub(crate) fn parse_field<T: std::str::FromStr>(
    path: &Path,
    line: usize,
    column: &str,
    value: &str,
) -> Result<T> {
    value.parse::<T>().map_err(|_| {
        Error::parse(
            path,
            line,
            format!("{column}: cannot parse `{value}` as a number"),
        )
    })
}

/// Parses a finite floating-point field.
pub(crate) fn parse_finite(path: &Path, line: usize, column: &str, value: &str) -> Result<f64> {
    let v: f64 = parse_field(path, line, column, value)?;
    if !v.is_finite() {
        return Err(Error::parse(
            path,
            line,
            format!("{column}: `{value}` is not a finite number"),
        ));
    }
    Ok(v)
}

/// Parses a yaw command or label: finite and within `[-1, 1]`.
pub(crate) fn parse_yaw(path: &Path, line: usize, column: &str, value: &str) -> Result<f32> {
    let v = parse_finite(path, line, column, value)?;
    if !(-1.0..=1.0).contains(&v) {
        return Err(Error::parse(
            path,
            line,
            format!("{column}: {value} is outside [-1, 1]"),
        ));
    }
    Ok(v as f32)
}

/// The reason of a parse error without its file and line (for warnings that carry their own).
pub(crate) fn reason(e: &Error) -> String {
    match e {
        Error::Parse { reason, .. } => reason.clone(),
        other => other.to_string(),
    }
}

/// A name column (`labeller`, `source`): a valid token, or an error naming the file and line.
pub(crate) fn parse_token<'a>(
    path: &Path,
    line: usize,
    column: &str,
    value: &'a str,
) -> Result<&'a str> {
    if super::is_valid_token(value) {
        Ok(value)
    } else {
        Err(Error::parse(
            path,
            line,
            format!("{column}: `{value}` is not a valid name"),
        ))
    }
}
