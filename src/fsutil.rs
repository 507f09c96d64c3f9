//! File writing that never leaves a half-written or unsynced result behind: the one atomic
//! writer every result file goes through; and the exclusive lock files that keep two
//! processes out of one directory.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Distinguishes the temporary files of writers in one process (threads of a sweep); the pid
/// distinguishes processes.
static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

fn parent_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// A temporary name beside `path`, unique across processes and threads, that keeps the
/// extension (some writers pick their encoder from it).
fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let n = TMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut tmp = format!(".{name}.tmp-{}-{n}", std::process::id());
    if let Some(ext) = path.extension() {
        tmp.push('.');
        tmp.push_str(&ext.to_string_lossy());
    }
    parent_dir(path).join(tmp)
}

/// Makes a rename in `dir` durable (the directory entry itself is data).
fn sync_dir(dir: &Path) -> std::io::Result<()> {
    fs::File::open(dir)?.sync_all()
}

/// Lets `produce` write a temporary file beside `path`, then syncs it, renames it over `path`
/// and syncs the directory, so a crash or power cut leaves the old file or the new one, never
/// a torn or empty one. The temporary file is removed if anything fails.
pub fn replace_with(
    path: &Path,
    produce: impl FnOnce(&Path) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let tmp = temp_path(path);
    let result = produce(&tmp)
        .and_then(|()| fs::OpenOptions::new().write(true).open(&tmp)?.sync_all())
        .and_then(|()| fs::rename(&tmp, path));
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    sync_dir(parent_dir(path))
}

/// Opens `path` for appending, creating it and its directory: for logs, which grow rather than
/// being replaced.
pub fn open_append(path: &Path) -> std::io::Result<fs::File> {
    fs::create_dir_all(parent_dir(path))?;
    fs::OpenOptions::new().create(true).append(true).open(path)
}

/// Writes `bytes` to `path` atomically and durably (see [`replace_with`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    replace_with(path, |tmp| {
        let mut f = fs::File::create(tmp)?;
        f.write_all(bytes)
    })
}

/// Writes `rows` as CSV with a header from their field names, atomically.
pub fn write_csv<T: serde::Serialize>(
    path: &Path,
    rows: impl IntoIterator<Item = T>,
) -> std::io::Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(std::io::Error::other)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    write_atomic(path, &bytes)
}

/// The SHA-256 of `bytes` in lower-case hex: the content hashes that name what a run's
/// results depend on (a net's files, a prompt, a baseline's inputs).
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex(&sha2::Sha256::digest(bytes))
}

/// `bytes` in lower-case hex.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// An exclusive lock on a file (flock), released when dropped or when the process dies,
/// however it dies. The holder's pid is written into the file, for the error of whoever
/// waits.
#[derive(Debug)]
pub struct Lock {
    _file: fs::File,
}

/// Why a lock was not taken.
#[derive(Debug)]
pub enum LockError {
    /// Another process holds it: its pid, as it wrote it (`None` if unreadable).
    Held {
        pid: Option<u32>,
    },
    Io(std::io::Error),
}

/// Takes the lock on `path` (creating the file), waiting for it at most `wait`
/// (`Duration::ZERO`: not at all).
pub fn lock(path: &Path, wait: std::time::Duration) -> Result<Lock, LockError> {
    use std::os::unix::fs::OpenOptionsExt;
    if fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink()) {
        return Err(LockError::Io(std::io::Error::other(
            "is a symbolic link; a lock must be a plain file (remove the link)",
        )));
    }
    // O_NOFOLLOW: a link put there after the check is refused too, never truncated through.
    let mut file = fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
        .map_err(LockError::Io)?;
    // `None`: wait as long as it takes (a wait too long to represent).
    let deadline = std::time::Instant::now().checked_add(wait);
    loop {
        match file.try_lock() {
            Ok(()) => break,
            Err(fs::TryLockError::WouldBlock)
                if deadline.is_none_or(|d| std::time::Instant::now() < d) =>
            {
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
            Err(fs::TryLockError::WouldBlock) => {
                let pid = fs::read_to_string(path)
                    .ok()
                    .and_then(|t| t.trim().parse().ok());
                return Err(LockError::Held { pid });
            }
            Err(fs::TryLockError::Error(e)) => return Err(LockError::Io(e)),
        }
    }
    // Best effort: the lock holds whether or not the pid is written.
    let _ = file
        .set_len(0)
        .and_then(|()| write!(file, "{}", std::process::id()))
        .and_then(|()| file.flush());
    Ok(Lock { _file: file })
}

impl LockError {
    /// "process 123", or "another process" when its pid is unknown.
    pub fn holder(&self) -> String {
        match self {
            LockError::Held { pid: Some(p) } => format!("process {p}"),
            _ => "another process".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<std::ffi::OsString> {
        fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect()
    }

    #[test]
    fn a_held_lock_names_its_holder_and_is_free_once_dropped() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join(".lock");
        let held = lock(&p, std::time::Duration::ZERO).unwrap();
        // flock locks belong to the open file, so a second open in this process is refused.
        let e = lock(&p, std::time::Duration::from_millis(100)).unwrap_err();
        assert!(
            matches!(e, LockError::Held { pid: Some(p) } if p == std::process::id()),
            "{e:?}"
        );
        assert_eq!(e.holder(), format!("process {}", std::process::id()));
        drop(held);
        lock(&p, std::time::Duration::ZERO).unwrap();
    }

    #[test]
    fn replaces_content_and_leaves_no_temp_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        assert_eq!(names(d.path()).len(), 1, "{:?}", names(d.path()));
    }

    #[test]
    fn a_failed_producer_keeps_the_old_file_and_removes_its_temp_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.png");
        write_atomic(&p, b"old").unwrap();
        let r = replace_with(&p, |tmp| {
            assert_eq!(tmp.extension().unwrap(), "png");
            fs::write(tmp, b"half")?;
            Err(std::io::Error::other("encoder failed"))
        });
        assert!(r.is_err());
        assert_eq!(fs::read(&p).unwrap(), b"old");
        assert_eq!(names(d.path()).len(), 1, "{:?}", names(d.path()));
    }

    #[test]
    fn concurrent_writers_of_one_file_never_share_a_temp_file() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("state.json");
        std::thread::scope(|s| {
            for i in 0..8u8 {
                let p = &p;
                s.spawn(move || {
                    for _ in 0..50 {
                        write_atomic(p, &[i; 4096]).unwrap();
                    }
                });
            }
        });
        let bytes = fs::read(&p).unwrap();
        assert_eq!(bytes.len(), 4096);
        assert!(bytes.iter().all(|&b| b == bytes[0]), "a torn file");
        assert_eq!(names(d.path()).len(), 1, "{:?}", names(d.path()));
    }
}
