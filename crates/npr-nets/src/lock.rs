//! One run per output folder: an advisory lock that the operating system releases when the
//! process holding it ends, however it ends.
//!
//! The trainer (npr-pipeline), the refinement fit (npr-refine) and the diffusion training
//! (npr-diffusion) each hold a [`FolderLock`] on their output folder for as long as they may
//! write there, so a second run started on the same folder is refused instead of interleaving
//! its checkpoints with the first's. The lock is `flock(2)` on the sibling file
//! `.<folder name>.lock` ([`std::fs::File::try_lock`]), not the file's existence: a run killed by
//! SIGKILL or a power cut leaves the file but not the lock, and the next run takes it over. The
//! file sits beside the folder, not in it, because the folder itself may be replaced by
//! [`crate::write_dir_atomically`] while the lock is held.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::NetsError;

/// An exclusive lock on a folder, held until dropped.
#[derive(Debug)]
pub struct FolderLock {
    /// Kept open: closing the file releases the lock.
    _file: std::fs::File,
    path: PathBuf,
}

impl FolderLock {
    /// Locks `dir` (which need not exist yet) for this process, creating its parent and the
    /// lock file [`FolderLock::lock_file`] if needed; fails with
    /// [`NetsError::FolderBusy`] (naming the holder recorded in the lock file) when another
    /// live process holds it. Never waits.
    pub fn acquire(dir: &Path) -> Result<Self, NetsError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| NetsError::Io { path, source }
        };
        let path = Self::lock_file(dir)?;
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(io(parent))?;
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io(&path))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                return Err(NetsError::FolderBusy {
                    dir: dir.to_path_buf(),
                    holder: holder.trim().to_owned(),
                });
            }
            Err(std::fs::TryLockError::Error(source)) => {
                return Err(NetsError::Io { path, source });
            }
        }
        // Who holds it, for the message a refused run prints; the lock itself is the flock.
        file.set_len(0).map_err(io(&path))?;
        writeln!(file, "pid {} since {}", std::process::id(), unix_time()).map_err(io(&path))?;
        Ok(Self { _file: file, path })
    }

    /// The lock file held.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The lock file of `dir`: `.<name>.lock` beside it.
    pub fn lock_file(dir: &Path) -> Result<PathBuf, NetsError> {
        let name = dir.file_name().ok_or_else(|| NetsError::Io {
            path: dir.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "a locked folder needs a final path component (a name, not `..` or `/`)",
            ),
        })?;
        let mut file = std::ffi::OsString::from(".");
        file.push(name);
        file.push(".lock");
        Ok(dir.with_file_name(file))
    }
}

/// Seconds since the Unix epoch (no calendar crate for one message field).
fn unix_time() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    format!("unix time {secs}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_a_held_folder_is_refused_and_a_released_one_is_taken() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("run");
        let first = FolderLock::acquire(&dir).unwrap();
        let err = FolderLock::acquire(&dir).unwrap_err();
        let message = err.to_string();
        assert!(matches!(err, NetsError::FolderBusy { .. }), "{message}");
        assert!(
            message.contains(&format!("pid {}", std::process::id())),
            "the message names the holder: {message}"
        );
        assert!(message.contains("another output folder"), "{message}");
        drop(first);
        // The file stays, the lock does not: as after a killed run.
        assert!(root.path().join(".run.lock").exists());
        FolderLock::acquire(&dir).unwrap();
    }
}
