//! The errors of npr-fs.

use std::path::PathBuf;

/// What went wrong writing or locking a path.
#[derive(Debug, thiserror::Error)]
pub enum FsError {
    /// The operating system refused an operation on `path`.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A path written atomically or locked has no final component to name its siblings after.
    #[error(
        "{}: a file or folder written atomically or locked needs a name as its last component \
         (not `/` or `..`); give the output a name such as `run/model`",
        path.display()
    )]
    NoFileName {
        /// The path given.
        path: PathBuf,
    },
    /// Another live process holds the lock on an output folder ([`crate::FolderLock`]).
    #[error(
        "{}: another run is writing to this folder ({holder}); wait for it to finish or choose \
         another output folder (a run that was killed releases its lock by itself)",
        dir.display()
    )]
    FolderBusy {
        /// The folder.
        dir: PathBuf,
        /// What the lock file says about its holder (process id and start time).
        holder: String,
    },
}

impl FsError {
    /// An [`FsError::Io`] for `path`, for `map_err`.
    pub fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
