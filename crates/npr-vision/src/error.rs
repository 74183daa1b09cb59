//! The error type of npr-vision.
//!
//! Every variant names what it is about (the file, the tensor or the argument) and, where there
//! is one, the fix, so a message can be shown to a user as it is.

use std::path::PathBuf;

/// Result with [`VisionError`] as the default error.
pub type Result<T, E = VisionError> = std::result::Result<T, E>;

/// What went wrong while loading, running or training an image network.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VisionError {
    /// A file could not be created, written or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A candle operation failed.
    #[error("{context}: {source}")]
    Candle {
        /// What was being done.
        context: String,
        /// candle's error.
        source: candle_core::Error,
    },
    /// An argument out of its domain (an empty batch, an image of the wrong size, …).
    #[error("invalid {name}: {message}")]
    InvalidArgument {
        /// The argument.
        name: &'static str,
        /// What is wrong and what is accepted.
        message: String,
    },
    /// The converted Inception-v3 weights are not where they were looked for.
    #[error(
        "{}: the FID Inception-v3 weights are missing; run `cargo xtask fetch-inception` (or pass the directory it wrote to)",
        path.display()
    )]
    WeightsMissing {
        /// The safetensors file looked for.
        path: PathBuf,
    },
    /// A downloaded file does not have the expected hash.
    #[error(
        "{}: SHA-256 is {found}, expected {expected}; delete the file and fetch it again (a partial or different download)",
        path.display()
    )]
    HashMismatch {
        /// The file.
        path: PathBuf,
        /// Expected hash (lowercase hex).
        expected: String,
        /// Hash found (lowercase hex).
        found: String,
    },
    /// An external command (pip) failed or could not be started.
    #[error("`{command}` failed: {message}")]
    Command {
        /// The command line.
        command: String,
        /// What happened and what to do.
        message: String,
    },
    /// The wheel, its TorchScript archive or a weights file does not have the expected content.
    #[error("{}: {element}: {message}", path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// The member, pickle entry or tensor concerned.
        element: String,
        /// What is wrong.
        message: String,
    },
}

impl VisionError {
    /// Wraps a candle error with what was being done.
    pub(crate) fn candle(context: impl Into<String>) -> impl FnOnce(candle_core::Error) -> Self {
        let context = context.into();
        move |source| Self::Candle { context, source }
    }

    /// Wraps an I/O error on `path`.
    pub(crate) fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
