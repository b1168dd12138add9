//! Replacing a file atomically: the content goes to a temporary beside it, which is renamed over
//! the name, so a reader sees the old file or the complete new one, never half of it.
//!
//! There is one temporary-name scheme, `.NAME.tmp-PID` (hidden, beside `NAME`, tagged with the
//! writing process): concurrent processes never share a temporary, readers can tell leftovers from
//! content ([`is_temporary`]), and the next write of `NAME` removes the leftovers that dead
//! processes left ([`sweep`]).
//!
//! A directory written as one unit (a model, a policy) uses the same scheme: it is filled as
//! `.NAME.tmp-PID` beside `NAME` and swapped in by renames ([`replace_dir`]): the old `NAME` is
//! renamed aside to `.NAME.old-PID`, the new one renamed to `NAME`, and the old one removed. A
//! reader ([`read_dir_whole`]) sees the old or the new complete directory; if a writer was
//! killed between the two renames, the reader (or the next writer) renames the old copy back.
//! One writer at a time: `.NAME.lock` holds the writer's PID ([`DirLock`]).

use crate::{Error, Result};
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// What the marker between the file name and the writer's PID reads.
const MARK: &str = ".tmp-";
/// The marker of a directory's previous content set aside during a swap: `.NAME.old-PID`.
const OLD_MARK: &str = ".old-";
/// The suffix of a directory's writer lock: `.NAME.lock`.
const LOCK_SUFFIX: &str = ".lock";
/// The environment variable of the test-only abort points ([`failpoint`]).
pub const FAILPOINT_ENV: &str = "SUDAV_TEST_ABORT";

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

/// Where a directory's previous content waits during a swap: `.NAME.old-PID` beside it.
pub fn aside_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}{OLD_MARK}{}", std::process::id()))
}

/// The lock file of a directory written as one unit: `.NAME.lock` beside it.
pub fn lock_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}{LOCK_SUFFIX}"))
}

fn parse_marked<'a>(name: &'a str, mark: &str) -> Option<(&'a str, u32)> {
    let rest = name.strip_prefix('.')?;
    let (target, pid) = rest.rsplit_once(mark)?;
    if target.is_empty() || pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some((target, pid.parse().ok()?))
}

/// The file name and writer PID of a temporary's name (`.NAME.tmp-PID`), `None` for other names.
pub fn parse_temporary(name: &str) -> Option<(&str, u32)> {
    parse_marked(name, MARK)
}

/// The directory name and writer PID of a set-aside copy's name (`.NAME.old-PID`).
pub fn parse_aside(name: &str) -> Option<(&str, u32)> {
    parse_marked(name, OLD_MARK)
}

/// Whether a file name is one that writers of this scheme leave while they work: a temporary
/// (`.NAME.tmp-PID`), a directory's previous copy set aside (`.NAME.old-PID`), or a writer's
/// lock (`.NAME.lock`); a write in progress or a leftover, never content.
pub fn is_temporary(name: &str) -> bool {
    parse_temporary(name).is_some()
        || parse_aside(name).is_some()
        || name
            .strip_prefix('.')
            .and_then(|r| r.strip_suffix(LOCK_SUFFIX))
            .is_some_and(|t| !t.is_empty())
}

/// A test-only abort point: when the environment variable [`FAILPOINT_ENV`] equals `name`, the
/// process aborts here at once (as a kill would stop it), so tests can check what a killed
/// writer leaves. Points: `wrote:NAME` after a file `NAME` was renamed into place,
/// `dir-filled:NAME` after a directory's new content is complete, `dir-aside:NAME` between the
/// two renames of a directory swap.
pub fn failpoint(name: &str) {
    static POINT: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();
    let point = POINT.get_or_init(|| std::env::var(FAILPOINT_ENV).ok());
    if point.as_deref() == Some(name) {
        std::process::abort();
    }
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
    if let Some(name) = path.file_name() {
        failpoint(&format!("wrote:{}", name.to_string_lossy()));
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
            removed += usize::from(remove_any(&entry.path()).is_ok());
        }
    }
    removed
}

/// Removes a file, or a directory with everything in it.
fn remove_any(path: &Path) -> io::Result<()> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => fs::remove_dir_all(path),
        Ok(_) => fs::remove_file(path),
        Err(e) => Err(e),
    }
}

/// The directory holding `path` (`.` for a bare name).
fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// The set-aside copies (`.NAME.old-PID`) of `dir` that are there now, with their writers' PIDs.
fn asides(dir: &Path) -> Vec<(PathBuf, u32)> {
    let Some(name) = dir.file_name().map(|n| n.to_string_lossy().into_owned()) else {
        return Vec::new();
    };
    let Ok(entries) = fs::read_dir(parent_of(dir)) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| {
            let entry_name = e.file_name();
            let (target, pid) = entry_name.to_str().and_then(parse_aside)?;
            (target == name).then(|| (e.path(), pid))
        })
        .collect()
}

/// When `dir` is missing because a writer was killed between the two renames of a swap, puts
/// its complete previous copy back (`.NAME.old-PID` of a process no longer running) and
/// returns whether it did. A copy whose writer still runs is left alone (its swap is under way).
pub fn recover_dir(dir: &Path) -> Result<bool> {
    if fs::symlink_metadata(dir).is_ok() {
        return Ok(false);
    }
    for (aside, pid) in asides(dir) {
        if pid != std::process::id() && !process_alive(pid) {
            match fs::rename(&aside, dir) {
                Ok(()) => return Ok(true),
                // Another reader put it back first.
                Err(_) if fs::symlink_metadata(dir).is_ok() => return Ok(false),
                Err(e) => return Err(Error::io(&aside, e)),
            }
        }
    }
    Ok(false)
}

/// The identity of a directory (device and inode on unix), `None` when it is missing.
fn identity(dir: &Path) -> Option<(u64, u64)> {
    let meta = fs::metadata(dir).ok()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        Some((meta.dev(), meta.ino()))
    }
    #[cfg(not(unix))]
    {
        meta.modified().ok().and_then(|t| {
            t.duration_since(std::time::UNIX_EPOCH)
                .ok()
                .map(|d| (0, d.as_nanos() as u64))
        })
    }
}

/// Reads the directory `dir` that [`replace_dir`] writes with `read`, so that every file read
/// comes from one complete version: the read is repeated when the directory was swapped while
/// it ran, waits for a swap in progress, and puts back the previous copy a killed writer left.
pub fn read_dir_whole<T>(dir: &Path, read: impl Fn(&Path) -> Result<T>) -> Result<T> {
    for _ in 0..50 {
        let before = identity(dir);
        if before.is_none() {
            if recover_dir(dir)? {
                continue;
            }
            if let Some((aside, pid)) = asides(dir).into_iter().next() {
                // A writer between its two renames: the new directory appears in a moment.
                if pid == std::process::id() || process_alive(pid) {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                    continue;
                }
                return Err(Error::io(
                    dir,
                    io::Error::other(format!("missing; its previous copy is {}", aside.display())),
                ));
            }
        }
        let result = read(dir);
        if identity(dir) == before {
            return result;
        }
    }
    if let Some((aside, pid)) = asides(dir).into_iter().next() {
        return Err(Error::io(
            dir,
            io::Error::other(format!(
                "being replaced by process {pid} (its previous copy is {}); try again",
                aside.display()
            )),
        ));
    }
    read(dir)
}

/// The one writer of a directory written as one unit: `.NAME.lock` beside it holds the
/// writer's PID while it lives; a lock of a process no longer running is taken over. Within
/// one process the lock is re-entrant (a command may lock its output before it saves it).
#[derive(Debug)]
pub struct DirLock {
    path: PathBuf,
    owned: bool,
}

impl DirLock {
    /// Takes the lock of `dir` (its parent is created if needed); an error naming the other
    /// writer's PID when a running process holds it.
    pub fn acquire(dir: &Path) -> Result<DirLock> {
        if dir.file_name().is_none() {
            return Err(Error::invalid(
                "output directory",
                format!("{}: give it a name of its own", dir.display()),
            ));
        }
        let parent = parent_of(dir);
        fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
        let path = lock_path(dir);
        let own = std::process::id();
        for _ in 0..3 {
            match fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(format!("{own}\n").as_bytes())
                        .map_err(|e| Error::io(&path, e))?;
                    return Ok(DirLock { path, owned: true });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {
                    let text = fs::read_to_string(&path).unwrap_or_default();
                    match text.trim().parse::<u32>() {
                        Ok(pid) if pid == own => return Ok(DirLock { path, owned: false }),
                        Ok(pid) if process_alive(pid) => {
                            return Err(Error::Busy {
                                path: dir.to_path_buf(),
                                pid,
                                lock: path,
                            })
                        }
                        // A dead writer's lock, or one torn before its PID was written.
                        _ => {
                            let _ = fs::remove_file(&path);
                        }
                    }
                }
                Err(e) => return Err(Error::io(&path, e)),
            }
        }
        Err(Error::io(
            &path,
            io::Error::other("cannot take the lock (it keeps reappearing)"),
        ))
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        if self.owned {
            let _ = fs::remove_file(&self.path);
        }
    }
}

/// Writes the directory `dir` as one unit: `fill` writes the new content into a fresh
/// temporary directory beside it (`.NAME.tmp-PID`), which then replaces `dir` by renames, so a
/// reader ([`read_dir_whole`]) sees the old or the new complete directory, never a mix. Holds
/// the [`DirLock`] of `dir` throughout. An existing `dir` is replaced only when it is empty or
/// holds one of the `markers` (the files that say it is what is written here), so a mistyped
/// output never replaces an unrelated directory. When `fill` fails, `dir` is left as it was.
pub fn replace_dir<F>(dir: &Path, markers: &[&str], fill: F) -> Result<()>
where
    F: FnOnce(&Path) -> Result<()>,
{
    let _lock = DirLock::acquire(dir)?;
    recover_dir(dir)?;
    let exists = match fs::symlink_metadata(dir) {
        Ok(m) if m.is_dir() => {
            let empty = fs::read_dir(dir)
                .map_err(|e| Error::io(dir, e))?
                .next()
                .is_none();
            if !empty && !markers.iter().any(|m| dir.join(m).exists()) {
                return Err(Error::invalid(
                    "output directory",
                    format!(
                        "{} exists and holds no {}: refusing to replace it",
                        dir.display(),
                        markers.join(" or ")
                    ),
                ));
            }
            true
        }
        Ok(_) => {
            return Err(Error::invalid(
                "output directory",
                format!("{} exists and is not a directory", dir.display()),
            ))
        }
        Err(_) => false,
    };
    // Leftovers of killed writers: their temporaries, and copies they set aside after the swap.
    sweep(dir);
    if exists {
        for (aside, pid) in asides(dir) {
            if pid != std::process::id() && !process_alive(pid) {
                let _ = remove_any(&aside);
            }
        }
    }
    let tmp = temporary_path(dir);
    let _ = remove_any(&tmp);
    fs::create_dir(&tmp).map_err(|e| Error::io(&tmp, e))?;
    if let Err(e) = fill(&tmp).and_then(|()| {
        File::open(&tmp)
            .and_then(|d| d.sync_all())
            .map_err(|e| Error::io(&tmp, e))
    }) {
        let _ = fs::remove_dir_all(&tmp);
        return Err(e);
    }
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    failpoint(&format!("dir-filled:{name}"));
    if exists {
        let aside = aside_path(dir);
        let _ = remove_any(&aside);
        if let Err(e) = fs::rename(dir, &aside) {
            let _ = fs::remove_dir_all(&tmp);
            return Err(Error::io(dir, e));
        }
        failpoint(&format!("dir-aside:{name}"));
        if let Err(e) = fs::rename(&tmp, dir) {
            let _ = fs::rename(&aside, dir);
            let _ = fs::remove_dir_all(&tmp);
            return Err(Error::io(dir, e));
        }
        let _ = fs::remove_dir_all(&aside);
    } else if let Err(e) = fs::rename(&tmp, dir) {
        let _ = fs::remove_dir_all(&tmp);
        return Err(Error::io(dir, e));
    }
    sync_dir(dir)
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
        // A directory's set-aside copy and its writer's lock are leftovers too, never content.
        let aside = aside_path(Path::new("/x/model"));
        let aside = aside.file_name().unwrap().to_str().unwrap();
        assert_eq!(aside, format!(".model.old-{}", std::process::id()));
        assert_eq!(parse_aside(aside), Some(("model", std::process::id())));
        assert!(is_temporary(aside));
        assert!(is_temporary(".model.lock"));
        for other in [
            ".lock",
            "..lock",
            "model.lock",
            ".model.old-",
            ".model.old-x",
        ] {
            assert!(!is_temporary(other), "{other}");
        }
    }

    #[test]
    fn a_directory_is_replaced_whole_and_stale_leftovers_are_swept() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("m");
        replace_dir(&dir, &["model.json"], |d| {
            fs::write(d.join("model.json"), b"1").map_err(|e| Error::io(d, e))
        })
        .unwrap();
        // Leftovers of a dead writer: a half-filled temporary directory and a stale lock.
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let dead = child.id();
        child.wait().unwrap();
        let stale = root.path().join(format!(".m.tmp-{dead}"));
        fs::create_dir(&stale).unwrap();
        fs::write(stale.join("model.json"), b"half").unwrap();
        fs::write(root.path().join(".m.lock"), format!("{dead}\n")).unwrap();
        // A failed fill leaves the old directory as it was.
        let err = replace_dir(&dir, &["model.json"], |d| {
            fs::write(d.join("model.json"), b"2").map_err(|e| Error::io(d, e))?;
            Err(Error::invalid("fill", "disk full"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("disk full"), "{err}");
        assert_eq!(fs::read(dir.join("model.json")).unwrap(), b"1");
        assert_eq!(
            names(root.path()),
            vec!["m"],
            "stale temporary and lock removed"
        );
        replace_dir(&dir, &["model.json"], |d| {
            fs::write(d.join("other.npy"), b"3").map_err(|e| Error::io(d, e))?;
            fs::write(d.join("model.json"), b"3").map_err(|e| Error::io(d, e))
        })
        .unwrap();
        assert_eq!(names(&dir), vec!["model.json", "other.npy"]);
        assert_eq!(names(root.path()), vec!["m"]);
        // Reading under a live writer's lock is fine; writing under it is refused.
        fs::write(root.path().join(".m.lock"), b"1\n").unwrap();
        let err = DirLock::acquire(&dir).unwrap_err().to_string();
        assert!(err.contains("pid 1"), "{err}");
        assert!(read_dir_whole(&dir, |d| Ok(d.join("model.json").exists())).unwrap());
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
