//! The lock of a directory a process writes (a run directory, a study directory): a file
//! `.lock` holding the process's PID and host, locked with the operating system's advisory
//! lock (`flock`, exclusive, non-blocking). The operating system releases the lock when the
//! process ends, however it ends, so a killed process leaves no directory locked (its `.lock`
//! file may stay, with its PID: the next process takes the lock and rewrites it). A second
//! process that wants the directory is refused while the first holds it, with the holder's
//! PID in the message. The lock lives as long as the [`DirLock`]; dropping it removes the
//! file and releases the lock.

use ldem_case::Error;
use std::fs::File;
use std::path::{Path, PathBuf};

/// File name of the lock in a directory.
pub const FILE: &str = ".lock";

/// A held lock of a directory.
#[derive(Debug)]
pub struct DirLock {
    path: PathBuf,
    file: File,
}

fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown-host".into())
}

/// The holder recorded in a lock file: `pid PID host HOST`.
fn holder(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut pid = None;
    let mut host = None;
    for line in text.lines() {
        if let Some(v) = line.strip_prefix("pid ") {
            pid = Some(v.trim().to_string());
        }
        if let Some(v) = line.strip_prefix("host ") {
            host = Some(v.trim().to_string());
        }
    }
    match (pid, host) {
        (Some(p), Some(h)) => format!("process {p} on {h}"),
        (Some(p), None) => format!("process {p}"),
        _ => "another process".into(),
    }
}

/// The error of a directory in use.
fn in_use(dir: &Path, path: &Path) -> Error {
    Error::io(
        dir,
        format!(
            "in use by {} (its lock {}); wait for it to end or stop it: a directory is written by one process at a time, and --force does not take a directory from a live process",
            holder(path),
            path.display()
        ),
    )
}

impl DirLock {
    /// Takes the lock of `dir` (which must exist), or refuses with an I/O error (exit 74)
    /// that names the holder.
    pub fn acquire(dir: &Path) -> Result<DirLock, Error> {
        let path = dir.join(FILE);
        // Another process may remove the file between our open and our lock (it ends and
        // drops its lock): a lock on a file no longer at `path` protects nothing, so open
        // again until the locked file is the one at `path`.
        for _ in 0..100 {
            let file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| Error::io(&path, e))?;
            if !try_lock(&file).map_err(|e| Error::io(&path, e))? {
                return Err(in_use(dir, &path));
            }
            if same_file(&file, &path) {
                let mut lock = DirLock { path, file };
                lock.write_holder()?;
                return Ok(lock);
            }
        }
        Err(Error::io(
            &path,
            "the lock file keeps being replaced by another process",
        ))
    }

    /// Refuses, as [`DirLock::acquire`] would, a directory whose lock a live process holds,
    /// without taking the lock or changing anything (a lock file that no process holds, or
    /// none, passes).
    pub fn check_free(dir: &Path) -> Result<(), Error> {
        let path = dir.join(FILE);
        let Ok(file) = File::open(&path) else {
            return Ok(());
        };
        // A shared lock, taken for a moment: it fails only against a holder, not against
        // another process checking at the same moment (the ranks of one MPI job do).
        match try_flock(&file, true) {
            Ok(false) => Err(in_use(dir, &path)),
            // Released when `file` closes here.
            _ => Ok(()),
        }
    }

    fn write_holder(&mut self) -> Result<(), Error> {
        use std::io::{Seek, Write};
        let text = format!("pid {}\nhost {}\n", std::process::id(), host());
        let f = &mut self.file;
        f.set_len(0).map_err(|e| Error::io(&self.path, e))?;
        f.rewind().map_err(|e| Error::io(&self.path, e))?;
        f.write_all(text.as_bytes())
            .map_err(|e| Error::io(&self.path, e))?;
        f.sync_all().map_err(|e| Error::io(&self.path, e))
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        // Removed while still locked, so that no other process locks this file in between;
        // the lock goes with the descriptor, closed after this.
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(unix)]
fn try_lock(f: &File) -> std::io::Result<bool> {
    try_flock(f, false)
}

/// An exclusive (or `shared`) `flock` of `f` without waiting: whether it was taken.
#[cfg(unix)]
fn try_flock(f: &File, shared: bool) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd;
    let kind = if shared { libc::LOCK_SH } else { libc::LOCK_EX };
    // SAFETY: flock on a descriptor this File owns, open for the whole call.
    let r = unsafe { libc::flock(f.as_raw_fd(), kind | libc::LOCK_NB) };
    if r == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

#[cfg(not(unix))]
fn try_lock(_f: &File) -> std::io::Result<bool> {
    Ok(true)
}

#[cfg(not(unix))]
fn try_flock(_f: &File, _shared: bool) -> std::io::Result<bool> {
    Ok(true)
}

#[cfg(unix)]
fn same_file(f: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (f.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_f: &File, path: &Path) -> bool {
    path.exists()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_holder_at_a_time_and_drop_releases() {
        let d = tempfile::tempdir().unwrap();
        let a = DirLock::acquire(d.path()).unwrap();
        let text = std::fs::read_to_string(a.path()).unwrap();
        assert!(
            text.contains(&format!("pid {}\n", std::process::id())),
            "{text}"
        );
        // flock locks belong to open file descriptions: a second open in this process is
        // refused as another process would be.
        let e = DirLock::acquire(d.path()).unwrap_err().to_string();
        assert!(
            e.contains(&format!("process {}", std::process::id())),
            "{e}"
        );
        drop(a);
        assert!(!d.path().join(FILE).exists());
        let b = DirLock::acquire(d.path()).unwrap();
        drop(b);
        // A stale lock file (of a killed process) is taken over.
        std::fs::write(d.path().join(FILE), "pid 999999\nhost elsewhere\n").unwrap();
        let c = DirLock::acquire(d.path()).unwrap();
        let text = std::fs::read_to_string(c.path()).unwrap();
        assert!(!text.contains("999999"), "{text}");
    }

    #[cfg(unix)]
    #[test]
    fn checks_at_the_same_moment_do_not_refuse_each_other() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join(FILE), "pid 999999\nhost elsewhere\n").unwrap();
        // Another process's check, caught while it holds its momentary lock.
        let other = File::open(d.path().join(FILE)).unwrap();
        assert!(try_flock(&other, true).unwrap());
        DirLock::check_free(d.path()).expect("a check does not refuse another check");
        drop(other);
        // A holder is refused to a check.
        let a = DirLock::acquire(d.path()).unwrap();
        let e = DirLock::check_free(d.path()).unwrap_err().to_string();
        assert!(e.contains("in use by"), "{e}");
        drop(a);
    }
}
