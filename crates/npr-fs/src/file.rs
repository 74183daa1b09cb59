//! One file replaced atomically: filled at a temporary sibling, synced, renamed over the
//! destination.

use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::{FsError, hidden_sibling};

/// Writes the file `path` by letting `fill` create and fill the temporary sibling
/// `.<name>.tmp-<pid>-<n>` (the path it is given), syncing it to disk and renaming it over
/// `path`. Creates `path`'s parent folders. Readers see the old file or the new one, never part
/// of one; a failing `fill` (or a failed sync or rename) leaves `path` as it was and removes the
/// temporary file. The process id and a per-process counter in the temporary name keep two
/// processes or threads writing the same file from filling one temporary file; the last rename
/// wins. (A write killed midway leaves its temporary file; nothing reads it.)
pub fn write_file_atomically<E: From<FsError>>(
    path: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    static WRITES: AtomicU64 = AtomicU64::new(0);
    let n = WRITES.fetch_add(1, Ordering::Relaxed);
    let tmp = hidden_sibling(path, &format!(".tmp-{}-{n}", std::process::id()))?;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(FsError::io(parent))?;
    }
    let result = fill(&tmp).and_then(|()| {
        sync_file(&tmp)?;
        std::fs::rename(&tmp, path).map_err(FsError::io(path))?;
        Ok(())
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    } else {
        sync_parent(path);
    }
    result
}

/// [`write_file_atomically`] with `bytes` as the whole content.
pub fn write_bytes_atomically(path: &Path, bytes: &[u8]) -> Result<(), FsError> {
    write_file_atomically(path, |tmp| {
        std::fs::write(tmp, bytes).map_err(FsError::io(tmp))
    })
}

/// Syncs the file `path` to disk, through a handle opened for writing where the file allows it
/// (Windows flushes only those; an unpacked read-only file is synced through a read handle).
pub(crate) fn sync_file(path: &Path) -> Result<(), FsError> {
    let file = match std::fs::OpenOptions::new().write(true).open(path) {
        Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => std::fs::File::open(path),
        other => other,
    };
    file.and_then(|f| f.sync_all()).map_err(FsError::io(path))
}

/// Syncs the folder holding `path`, so the rename itself survives a power cut. Best effort:
/// where a folder cannot be opened as a file (Windows) the rename is durable anyway.
pub(crate) fn sync_parent(path: &Path) {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if let Ok(dir) = std::fs::File::open(parent) {
        let _ = dir.sync_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failing_fill_keeps_the_old_file_and_leaves_no_temporary_file() {
        let root = tempfile::tempdir().unwrap();
        let path = root.path().join("nested/log.jsonl");
        write_bytes_atomically(&path, b"old").unwrap();
        let err = write_file_atomically(&path, |tmp| {
            std::fs::write(tmp, b"half").unwrap();
            Err(FsError::NoFileName {
                path: tmp.to_path_buf(),
            })
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["log.jsonl"]);
    }

    #[test]
    fn a_path_without_a_name_is_refused_with_advice() {
        let err = write_bytes_atomically(Path::new("/"), b"x").unwrap_err();
        assert!(matches!(err, FsError::NoFileName { .. }));
        assert!(err.to_string().contains("needs a name"), "{err}");
    }
}
