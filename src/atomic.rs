//! Replacing a file atomically: the content goes to a temporary beside it, which is renamed over
//! the name, so a reader sees the old file or the complete new one, never half of it.
//!
//! There is one temporary-name scheme, `.NAME.tmp-PID` (hidden, beside `NAME`, tagged with the
//! writing process): concurrent processes never share a temporary, readers can tell leftovers from
//! content ([`is_temporary`]), and the next write of `NAME` removes the leftovers that dead
//! processes left ([`sweep`]).

use crate::{Error, Result};
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// What the marker between the file name and the writer's PID reads.
const MARK: &str = ".tmp-";

/// How far a write goes beyond the rename.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Options {
    /// fsync the file before the rename and its directory after it, so the new content also
    /// survives a power loss (slower: for models and caches, not per frame).
    pub sync: bool,
    /// Remove the temporaries of this name that dead processes left, first (one listing of the
    /// directory: not for a file per frame in a directory the writer emptied itself).
    pub sweep: bool,
}

impl Options {
    /// Survives a killed process; stale temporaries of the name are removed.
    pub const SAFE: Options = Options {
        sync: false,
        sweep: true,
    };
    /// Also survives a power loss (file and directory fsynced).
    pub const DURABLE: Options = Options {
        sync: true,
        sweep: true,
    };
    /// Survives a killed process; no sweep, for files in a directory the writer made or emptied.
    pub const FRESH: Options = Options {
        sync: false,
        sweep: false,
    };
}

/// The temporary that this process writes `path` under: `.NAME.tmp-PID` in the same directory.
pub fn temporary_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}{MARK}{}", std::process::id()))
}

/// The file name and writer PID of a temporary's name (`.NAME.tmp-PID`), `None` for other names.
pub fn parse_temporary(name: &str) -> Option<(&str, u32)> {
    let rest = name.strip_prefix('.')?;
    let (target, pid) = rest.rsplit_once(MARK)?;
    if target.is_empty() || pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((target, pid.parse().ok()?))
}

/// Whether a file name is a temporary of this scheme (a write in progress or a leftover).
pub fn is_temporary(name: &str) -> bool {
    parse_temporary(name).is_some()
}

/// Writes `bytes` to `path` atomically, removing stale temporaries of `path` first.
///
/// ```
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("report.json");
/// sudav::atomic::write(&path, b"{}\n").unwrap();
/// assert_eq!(std::fs::read(&path).unwrap(), b"{}\n");
/// ```
pub fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    write_opts(path, bytes, Options::SAFE)
}

/// Writes `bytes` to `path` atomically as `options` say.
pub fn write_opts(path: &Path, bytes: &[u8], options: Options) -> Result<()> {
    replace(path, options, |file| file.write_all(bytes))
}

/// Writes `path` atomically with what `fill` writes to a buffered writer, as `options` say; when
/// `fill` fails, `path` keeps its old content and the temporary is removed.
pub fn write_with<F>(path: &Path, options: Options, fill: F) -> Result<()>
where
    F: FnOnce(&mut dyn Write) -> io::Result<()>,
{
    replace(path, options, |file| {
        let mut buf = BufWriter::with_capacity(1 << 20, file);
        fill(&mut buf)?;
        buf.flush()
    })
}

fn replace<F>(path: &Path, options: Options, fill: F) -> Result<()>
where
    F: FnOnce(&mut File) -> io::Result<()>,
{
    if options.sweep {
        sweep(path);
    }
    let tmp = temporary_path(path);
    let written = File::create(&tmp).and_then(|mut file| {
        fill(&mut file)?;
        if options.sync {
            file.sync_all()?;
        }
        Ok(())
    });
    if let Err(e) = written.and_then(|()| fs::rename(&tmp, path)) {
        let _ = fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    if options.sync {
        sync_dir(path)?;
    }
    Ok(())
}

/// Makes the rename itself durable: fsync of the directory holding `path` (unix only).
fn sync_dir(path: &Path) -> Result<()> {
    if cfg!(unix) {
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(|e| Error::io(dir, e))?;
    }
    Ok(())
}

/// Removes the temporaries of `path` that processes no longer running left behind; returns how
/// many. Best effort: a directory that cannot be listed, or a file that cannot be removed, is
/// left as it is (the write that follows reports real problems).
pub fn sweep(path: &Path) -> usize {
    let Some(name) = path.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return 0;
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let Ok(entries) = fs::read_dir(dir) else {
        return 0;
    };
    let own = std::process::id();
    let mut removed = 0;
    for entry in entries.flatten() {
        let entry_name = entry.file_name();
        let Some((target, pid)) = entry_name.to_str().and_then(parse_temporary) else {
            continue;
        };
        if target == name && pid != own && !process_alive(pid) {
            removed += usize::from(fs::remove_file(entry.path()).is_ok());
        }
    }
    removed
}

/// Whether a process with this PID runs (so its temporary may be a write in progress).
#[cfg(unix)]
fn process_alive(pid: u32) -> bool {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return false;
    };
    if pid <= 0 {
        return false;
    }
    // SAFETY: `kill` with signal 0 sends nothing and takes no pointers; it only asks whether
    // the process exists (EPERM: it does, but belongs to someone else).
    let rc = unsafe { libc::kill(pid, 0) };
    rc == 0 || io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Whether a process with this PID runs; without a way to ask, every writer counts as running.
#[cfg(not(unix))]
fn process_alive(_pid: u32) -> bool {
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_names_parse_back() {
        let t = temporary_path(Path::new("/x/model.json"));
        let name = t.file_name().unwrap().to_str().unwrap();
        assert_eq!(name, format!(".model.json.tmp-{}", std::process::id()));
        assert_eq!(
            parse_temporary(name),
            Some(("model.json", std::process::id()))
        );
        for other in [
            "model.json",
            ".model.json",
            ".model.json.tmp-",
            ".model.json.tmp-12x",
            "model.json.tmp-12",
            "000001.png.tmp",
            "..tmp-1",
        ] {
            assert!(!is_temporary(other), "{other}");
        }
        assert!(is_temporary(".a.tmp-b.tmp-7"));
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn the_file_holds_the_complete_new_content_and_no_temporary_stays() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.json");
        write(&path, b"first").unwrap();
        write_opts(&path, b"second, longer", Options::DURABLE).unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"second, longer");
        write_with(&path, Options::FRESH, |w| w.write_all(b"third")).unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"third");
        assert_eq!(names(dir.path()), vec!["a.json"]);
    }

    #[test]
    fn a_failed_write_keeps_the_old_content() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.json");
        write(&path, b"old").unwrap();
        let err = write_with(&path, Options::DURABLE, |w| {
            w.write_all(b"half of the new")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("model.json") && err.to_string().contains("disk full"));
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(names(dir.path()), vec!["model.json"]);
        // A directory that does not exist: an error naming the file, nothing written.
        let missing = dir.path().join("no/such/dir/x.npy");
        let err = write(&missing, b"x").unwrap_err();
        assert!(err.to_string().contains("no/such/dir/x.npy"), "{err}");
    }

    #[test]
    fn stale_temporaries_of_dead_writers_are_swept_on_the_next_write() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("report.json");
        // A PID that surely ran and ended: a child that has been waited for.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let stale = dir.path().join(format!(".report.json.tmp-{dead}"));
        let other = dir.path().join(format!(".other.json.tmp-{dead}"));
        // PID 1 always runs: its temporary may be a write in progress and stays.
        let live = dir.path().join(".report.json.tmp-1");
        for p in [&stale, &other, &live] {
            fs::write(p, b"half").unwrap();
        }
        write(&path, b"{}").unwrap();
        assert!(!stale.exists(), "the dead writer's temporary is removed");
        assert!(
            other.exists(),
            "another file's temporary is not this writer's"
        );
        assert!(live.exists(), "a running writer's temporary stays");
        fs::write(&stale, b"half").unwrap();
        write_opts(&path, b"{}", Options::FRESH).unwrap();
        assert!(stale.exists(), "FRESH does not sweep");
        assert_eq!(sweep(&path), 1);
    }
}
