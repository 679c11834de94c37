//! Files written whole or not at all. A regular file (or one that does not exist yet) is
//! written to a unique temporary sibling -- created with `O_EXCL` under a random name, so
//! two writers never share one, even from separate PID namespaces on shared storage --
//! locked while it is written, then renamed over the target: a reader sees the old file or
//! the new one, never a mix. A character device or a FIFO (`/dev/stdout`, a pipe) is written
//! directly; anything else that exists (a directory, a socket, a block device) is refused,
//! so that no output replaces a special file.
//!
//! A temporary file whose writer died keeps its name; [`stale_temporaries`] finds those by
//! their lock, which the kernel releases with the process, wherever it ran.

use std::fs::{File, TryLockError};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Suffix of temporary files (their names are `.<file name>.<random>.tmp`).
const SUFFIX: &str = ".tmp";

/// A temporary file this young is never taken for stale: between its creation and its lock
/// a writer holds no lock for a moment.
const YOUNGEST_STALE: Duration = Duration::from_secs(10);

/// Writes `path` through `write`, which fills the file at the path it is given (the
/// temporary sibling, or `path` itself for a device or FIFO). The parent directory is
/// created when missing. Errors say what failed; nothing partial is left at `path`.
pub fn write_file(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), String> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => {}
        Ok(m) if is_stream(&m) => return write(path),
        Ok(m) if m.is_dir() => return Err("is a directory, not a file".into()),
        Ok(_) => return Err("exists and is not a regular file, a device or a FIFO".into()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e.to_string()),
    }
    // A symbolic link is replaced by a file, as every atomic writer does; write through it
    // to keep it.
    let target = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    let dir = match target.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(d) => d.to_path_buf(),
        None => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir)
        .map_err(|e| format!("cannot create the directory {}: {e}", dir.display()))?;
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // Readable by others as a plain create would make it (the umask applies), not 0600.
    let mode = <std::fs::Permissions as std::os::unix::fs::PermissionsExt>::from_mode(0o666);
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{name}."))
        .suffix(SUFFIX)
        .permissions(mode)
        .tempfile_in(&dir)
        .map_err(|e| format!("cannot create a temporary file in {}: {e}", dir.display()))?;
    // Held until the rename is done (the file handle closes with `tmp`).
    tmp.as_file().lock().map_err(|e| e.to_string())?;
    write(tmp.path())?;
    tmp.persist(&target).map_err(|e| e.error.to_string())?;
    Ok(())
}

/// As [`write_file`], for writers that seek or read back what they wrote (EXR, OpenVDB):
/// `write` always gets a regular file. For a character device or a FIFO that file is a
/// temporary one in the system's temporary directory, copied to the target once it is
/// complete, then removed.
pub fn write_file_seekable(
    path: &Path,
    write: impl FnOnce(&Path) -> Result<(), String>,
) -> Result<(), String> {
    if !std::fs::metadata(path).is_ok_and(|m| is_stream(&m)) {
        return write_file(path, write);
    }
    let tmp = tempfile::Builder::new()
        .prefix(".volbatch-stream.")
        .suffix(SUFFIX)
        .tempfile()
        .map_err(|e| format!("cannot create a temporary file: {e}"))?;
    write(tmp.path())?;
    let mut from = File::open(tmp.path()).map_err(|e| e.to_string())?;
    let mut to = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(|e| e.to_string())?;
    std::io::copy(&mut from, &mut to).map_err(|e| e.to_string())?;
    Ok(())
}

/// Whether writing `m` in place is right: a character device or a FIFO.
fn is_stream(m: &std::fs::Metadata) -> bool {
    use std::os::unix::fs::FileTypeExt;
    let t = m.file_type();
    t.is_char_device() || t.is_fifo()
}

/// The temporary files of the targets `names` in `dir` whose writer is gone: their lock is
/// free, and they are older than a few seconds.
pub fn stale_temporaries(dir: &Path, names: &[String]) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let now = SystemTime::now();
    entries
        .flatten()
        .filter(|entry| {
            let file = entry.file_name().to_string_lossy().into_owned();
            temporary_of(&file).is_some_and(|target| names.iter().any(|n| n == target))
        })
        .map(|entry| entry.path())
        .filter(|path| {
            let old = std::fs::metadata(path)
                .and_then(|m| m.modified())
                .is_ok_and(|t| now.duration_since(t).unwrap_or_default() >= YOUNGEST_STALE);
            old && File::open(path).is_ok_and(|f| match f.try_lock() {
                Ok(()) => true,
                Err(TryLockError::WouldBlock) => false,
                Err(TryLockError::Error(_)) => false,
            })
        })
        .collect()
}

/// The target file name of a temporary file's name `.<target>.<random>.tmp`.
fn temporary_of(file: &str) -> Option<&str> {
    let inner = file.strip_prefix('.')?.strip_suffix(SUFFIX)?;
    let (target, random) = inner.rsplit_once('.')?;
    (!target.is_empty() && !random.is_empty()).then_some(target)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("volbatch-atomic-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_file_is_replaced_whole_and_no_temporary_is_left() {
        let d = scratch("whole");
        let f = d.join("out").join("f.exr");
        write_file(&f, |tmp| {
            std::fs::write(tmp, b"one").map_err(|e| e.to_string())
        })
        .unwrap();
        write_file(&f, |tmp| {
            std::fs::write(tmp, b"two").map_err(|e| e.to_string())
        })
        .unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"two");
        // As readable as a file made by `File::create` (not the 0600 of temporary files).
        use std::os::unix::fs::PermissionsExt;
        let plain = d.join("plain");
        File::create(&plain).unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&f), mode(&plain));
        std::fs::remove_file(&plain).unwrap();
        // A failed write leaves the old file and no temporary.
        let e = write_file(&f, |tmp| {
            std::fs::write(tmp, b"par").unwrap();
            Err("disk full".into())
        });
        assert_eq!(e, Err("disk full".into()));
        assert_eq!(std::fs::read(&f).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(d.join("out"))
            .unwrap()
            .flatten()
            .collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn special_files_are_written_in_place_or_refused() {
        let d = scratch("special");
        // A directory is refused and left alone.
        let e = write_file(&d, |_| Ok(())).unwrap_err();
        assert!(e.contains("directory"), "{e}");
        assert!(d.is_dir());
        // /dev/null is written, not replaced.
        let mut seen = None;
        write_file(Path::new("/dev/null"), |p| {
            seen = Some(p.to_path_buf());
            std::fs::write(p, b"x").map_err(|e| e.to_string())
        })
        .unwrap();
        assert_eq!(seen.as_deref(), Some(Path::new("/dev/null")));
        use std::os::unix::fs::FileTypeExt;
        let m = std::fs::metadata("/dev/null").unwrap();
        assert!(m.file_type().is_char_device());
        // A writer that seeks gets a regular file, copied to the device.
        write_file_seekable(Path::new("/dev/null"), |p| {
            assert!(std::fs::metadata(p).unwrap().is_file());
            std::fs::write(p, b"x").map_err(|e| e.to_string())
        })
        .unwrap();
        assert!(std::fs::metadata("/dev/null")
            .unwrap()
            .file_type()
            .is_char_device());
    }

    #[test]
    fn two_writers_never_share_a_temporary() {
        let d = scratch("two");
        let f = d.join("f.exr");
        let (a, b) = (f.clone(), f.clone());
        let mut names = Vec::new();
        write_file(&a, |t1| {
            names.push(t1.to_path_buf());
            write_file(&b, |t2| {
                names.push(t2.to_path_buf());
                std::fs::write(t2, b"inner").map_err(|e| e.to_string())
            })
            .unwrap();
            std::fs::write(t1, b"outer").map_err(|e| e.to_string())
        })
        .unwrap();
        assert_ne!(names[0], names[1]);
        assert_eq!(std::fs::read(&f).unwrap(), b"outer");
    }

    #[test]
    fn only_unlocked_old_temporaries_are_stale() {
        let d = scratch("stale");
        let names = vec!["f.0001.exr".to_string(), "f.0002.exr".to_string()];
        let old = SystemTime::now() - Duration::from_secs(3600);
        let make = |name: &str| {
            let p = d.join(name);
            let f = File::create(&p).unwrap();
            f.set_modified(old).unwrap();
            (p, f)
        };
        let (dead, _) = make(".f.0001.exr.a1b2c3.tmp");
        let (live, live_file) = make(".f.0002.exr.d4e5f6.tmp");
        live_file.lock().unwrap();
        let (other, _) = make(".g.0001.exr.a1b2c3.tmp");
        let young = d.join(".f.0001.exr.zz9.tmp");
        File::create(&young).unwrap();
        assert_eq!(stale_temporaries(&d, &names), vec![dead]);
        drop(live_file);
        let mut now_stale = stale_temporaries(&d, &names);
        now_stale.sort();
        assert_eq!(now_stale.len(), 2, "{now_stale:?}");
        assert!(now_stale.contains(&live) && !now_stale.contains(&other));
        assert_eq!(temporary_of(".f.0001.exr.abc.tmp"), Some("f.0001.exr"));
        assert_eq!(temporary_of("f.0001.exr"), None);
    }
}
