//! The error type of npr-data.
//!
//! Every variant names the file or data set concerned, says what was wrong and how to fix it, so
//! a message can be shown to a user as it is.

use std::path::PathBuf;

use npr_geom::GeomError;

/// Result with [`DataError`] as the default error.
pub type Result<T, E = DataError> = std::result::Result<T, E>;

/// What was wrong with a data set, a file, a cache or a download.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DataError {
    /// A mesh-level problem reported by npr-geom (malformed OBJ/glTF, a pose whose connectivity
    /// differs from its template, …); its message names the files.
    #[error(transparent)]
    Geom(#[from] GeomError),

    /// An atomic write or a folder lock failed (npr-fs).
    #[error(transparent)]
    Fs(#[from] npr_fs::FsError),

    /// A file or folder could not be read, written or listed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },

    /// A data folder or file that a set needs is not there.
    #[error("{}: not found; {hint}", path.display())]
    Missing {
        /// What was looked for.
        path: PathBuf,
        /// How to obtain it.
        hint: String,
    },

    /// A set without any pose.
    #[error("pose set {set}: no pose files were found beside the template; {hint}")]
    NoPoses {
        /// Set name.
        set: String,
        /// Where the poses were looked for.
        hint: String,
    },

    /// A malformed text file (DMAT, Tmat, TGF, morph target, JSON, …).
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when the problem is the file as a whole).
        line: usize,
        /// What is wrong and how to fix it.
        message: String,
    },

    /// Two pieces of data that must agree do not (weights and bones, a pose and its transforms).
    #[error("{set}: {message}")]
    Inconsistent {
        /// Data set or file.
        set: String,
        /// What disagrees.
        message: String,
    },

    /// A file that does not start with the pose-cache magic bytes.
    #[error(
        "{}: not an npr pose cache (magic bytes {found:02x?}); delete it, or pass the right file",
        path.display()
    )]
    CacheBadMagic {
        /// The cache file.
        path: PathBuf,
        /// The first bytes found.
        found: Vec<u8>,
    },

    /// A cache written by another version of the format.
    #[error(
        "{}: pose cache format version {found}, this build reads version {expected}; delete the cache so it is rebuilt",
        path.display()
    )]
    CacheVersion {
        /// The cache file.
        path: PathBuf,
        /// Version in the file.
        found: u32,
        /// Version this build writes.
        expected: u32,
    },

    /// A cache shorter or longer than its header says (an interrupted copy, a truncated file).
    #[error(
        "{}: pose cache is {actual} bytes but its header describes {expected}; the file is truncated or damaged, delete it so it is rebuilt",
        path.display()
    )]
    CacheTruncated {
        /// The cache file.
        path: PathBuf,
        /// Length the header implies.
        expected: u64,
        /// Actual length.
        actual: u64,
    },

    /// A cache whose content does not match its stored checksum.
    #[error(
        "{}: pose cache checksum mismatch (stored {stored:08x}, computed {computed:08x}); the file is corrupted, delete it so it is rebuilt",
        path.display()
    )]
    CacheChecksum {
        /// The cache file.
        path: PathBuf,
        /// CRC-32 stored in the file.
        stored: u32,
        /// CRC-32 of the content.
        computed: u32,
    },

    /// A cache that passes its checksum but describes an impossible set.
    #[error("{}: malformed pose cache: {message}; delete it so it is rebuilt", path.display())]
    CacheMalformed {
        /// The cache file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },

    /// A downloaded file whose SHA-256 is not the recorded one.
    #[error(
        "{}: SHA-256 is {found}, expected {expected}; the download is damaged or not the pinned release: delete it and fetch again",
        path.display()
    )]
    HashMismatch {
        /// The file.
        path: PathBuf,
        /// Recorded hash.
        expected: String,
        /// Hash of the file.
        found: String,
    },

    /// An argument outside its valid range.
    #[error("invalid argument {name}: {message}")]
    InvalidArgument {
        /// Argument name.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
}

impl DataError {
    /// An [`DataError::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { path, source }
    }

    /// A [`DataError::Parse`] for `path` at `line`.
    pub fn parse(path: impl Into<PathBuf>, line: usize, message: impl Into<String>) -> Self {
        Self::Parse {
            path: path.into(),
            line,
            message: message.into(),
        }
    }
}
