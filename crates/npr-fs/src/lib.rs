//! Crash-safe writes for every crate of npr: a reader, a resumed run or a second process sees a
//! file or folder as it was before a write or as it is after it, never half-written.
//!
//! - [`write_file_atomically`]: one file, filled at a temporary sibling, synced and renamed
//!   over the destination (pose caches, a training log cut back on resume, the trainer's
//!   `latest` pointer);
//! - [`write_dir_atomically`] and [`recover_dir`]: a whole folder swapped in by two renames
//!   (checkpoints, model folders, refinements, unpacked archives);
//! - [`FolderLock`]: one writer per output folder, released by the operating system however the
//!   holder ends.
//!
//! The functions that take a `fill` closure are generic over the caller's error type (any
//! `E: From<FsError>`), so a fill can fail with the caller's own errors and the caller sees one
//! error type. No bench: these are not hot paths (one rename per checkpoint).
//!
//! ```
//! # fn main() -> Result<(), npr_fs::FsError> {
//! let root = tempfile::tempdir().unwrap();
//! let file = root.path().join("state.json");
//! npr_fs::write_bytes_atomically(&file, b"{\"step\": 100}")?;
//! npr_fs::write_bytes_atomically(&file, b"{\"step\": 200}")?;
//! assert_eq!(std::fs::read(&file).unwrap(), b"{\"step\": 200}");
//! // Nothing but the file is left beside it.
//! assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
//! # Ok(())
//! # }
//! ```

mod dir;
mod error;
mod file;
mod lock;

pub use dir::{recover_dir, write_dir_atomically};
pub use error::FsError;
pub use file::{write_bytes_atomically, write_file_atomically};
pub use lock::FolderLock;

use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// `.<name><suffix>` beside `path` (`path`'s final component is `name`); fails with
/// [`FsError::NoFileName`] for a path without one (`/`, `..`).
fn hidden_sibling(path: &Path, suffix: &str) -> Result<PathBuf, FsError> {
    let name = path.file_name().ok_or_else(|| FsError::NoFileName {
        path: path.to_path_buf(),
    })?;
    let mut sibling = OsString::from(".");
    sibling.push(name);
    sibling.push(suffix);
    Ok(path.with_file_name(sibling))
}
