//! Where the shared data lives and where unpacked copies go.
//!
//! The shared data folder (`/work/shared/data` on the project machines, `../shared/data` beside
//! the workspace) is read-only and never copied into the repository; archives are unpacked into
//! a git-ignored cache under `target/`.

use std::path::{Path, PathBuf};

use crate::{DataError, Result};

/// The shared data folder and the cache folder for unpacked archives and pose caches.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DataPaths {
    /// The read-only shared data folder (holds `sumner/`, `lbs/`, `gltf/`).
    pub shared: PathBuf,
    /// A writable, git-ignored folder for unpacked archives (`target/shared-data/`).
    pub cache: PathBuf,
}

impl DataPaths {
    /// For a workspace at `workspace`: `../shared/data` beside it and `target/shared-data/` inside
    /// it; the variables `NPR_SHARED_DATA` and `NPR_DATA_CACHE` override them at run time. The
    /// caller (xtask, a test) says where its workspace is: nothing is resolved from where this
    /// crate was compiled.
    pub fn beside(workspace: &Path) -> Self {
        let shared = std::env::var_os("NPR_SHARED_DATA")
            .map(PathBuf::from)
            .unwrap_or_else(|| workspace.join("../shared/data"));
        let cache = std::env::var_os("NPR_DATA_CACHE")
            .map(PathBuf::from)
            .unwrap_or_else(|| workspace.join("target/shared-data"));
        Self { shared, cache }
    }

    /// Whether the shared folder exists (tests skip when it does not).
    pub fn shared_available(&self) -> bool {
        self.shared.is_dir()
    }

    /// `shared/<relative>`, or [`DataError::Missing`] with a hint when it does not exist.
    pub fn shared_file(&self, relative: impl AsRef<Path>) -> Result<PathBuf> {
        let path = self.shared.join(relative);
        if path.exists() {
            Ok(path)
        } else {
            Err(DataError::Missing {
                path,
                hint: "the shared data folder is not on this machine; set NPR_SHARED_DATA to \
                       the folder that holds sumner/, lbs/ and gltf/ (see shared/data/README.md)"
                    .into(),
            })
        }
    }
}
