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
}
