//! One run per output folder: an advisory lock that the operating system releases when the
//! process holding it ends, however it ends.
//!
//! The trainer, the refinement fits and the diffusion trainings (all in npr-pipeline) each hold
//! a [`FolderLock`] on their output folder for as long as they may write there, so a second run
//! started on the same folder is refused instead of interleaving its checkpoints with the
//! first's; the data unpackers (npr-data) wait for one instead, so two processes never unpack
//! into one folder. The
//! lock is `flock(2)` on the sibling file `.<folder name>.lock` ([`std::fs::File::try_lock`]),
//! not the file's existence: a run killed by SIGKILL or a power cut leaves the file but not the
//! lock, and the next run takes it over. The file sits beside the folder, not in it, because
//! the folder itself may be replaced by [`crate::write_dir_atomically`] while the lock is held.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::{FsError, hidden_sibling};

/// An exclusive lock on a folder, held until dropped.
#[derive(Debug)]
pub struct FolderLock {
    /// Kept open: closing the file releases the lock.
    _file: std::fs::File,
    path: PathBuf,
}

impl FolderLock {
    /// Locks `dir` (which need not exist yet) for this process, creating its parent and the
    /// lock file [`FolderLock::lock_file`] if needed; fails with [`FsError::FolderBusy`]
    /// (naming the holder recorded in the lock file) when another live process holds it. Never
    /// waits.
    pub fn acquire(dir: &Path) -> Result<Self, FsError> {
        let (path, mut file) = Self::open(dir)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&path).unwrap_or_default();
                return Err(FsError::FolderBusy {
                    dir: dir.to_path_buf(),
                    holder: holder.trim().to_owned(),
                });
            }
            Err(std::fs::TryLockError::Error(source)) => return Err(FsError::Io { path, source }),
        }
        Self::record_holder(&path, &mut file)?;
        Ok(Self { _file: file, path })
    }

    /// Locks `dir` like [`FolderLock::acquire`], waiting for another holder to let go instead
    /// of failing (for short jobs that the next process would otherwise redo, such as
    /// unpacking an archive).
    pub fn wait(dir: &Path) -> Result<Self, FsError> {
        let (path, mut file) = Self::open(dir)?;
        file.lock().map_err(FsError::io(&path))?;
        Self::record_holder(&path, &mut file)?;
        Ok(Self { _file: file, path })
    }

    /// The lock file held.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The lock file of `dir`: `.<name>.lock` beside it.
    pub fn lock_file(dir: &Path) -> Result<PathBuf, FsError> {
        hidden_sibling(dir, ".lock")
    }

    fn open(dir: &Path) -> Result<(PathBuf, std::fs::File), FsError> {
        let path = Self::lock_file(dir)?;
        if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(FsError::io(parent))?;
        }
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(FsError::io(&path))?;
        Ok((path, file))
    }

    /// Who holds it, for the message a refused run prints; the lock itself is the flock.
    fn record_holder(path: &Path, file: &mut std::fs::File) -> Result<(), FsError> {
        file.set_len(0).map_err(FsError::io(path))?;
        writeln!(file, "pid {} since {}", std::process::id(), unix_time())
            .map_err(FsError::io(path))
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
        assert!(matches!(err, FsError::FolderBusy { .. }), "{message}");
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

    #[test]
    fn wait_takes_the_lock_once_the_holder_lets_go() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("unpacked");
        let first = FolderLock::acquire(&dir).unwrap();
        let (sent, received) = std::sync::mpsc::channel();
        let waiter = {
            let dir = dir.clone();
            std::thread::spawn(move || {
                let lock = FolderLock::wait(&dir).unwrap();
                sent.send(()).unwrap();
                drop(lock);
            })
        };
        // flock locks belong to the open file, so the waiter's own file descriptor blocks.
        assert!(
            received
                .recv_timeout(std::time::Duration::from_millis(200))
                .is_err(),
            "wait returned while the lock was held"
        );
        drop(first);
        received
            .recv_timeout(std::time::Duration::from_secs(10))
            .expect("wait took the released lock");
        waiter.join().unwrap();
    }
}
