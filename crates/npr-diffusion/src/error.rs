//! The error type of npr-diffusion.
//!
//! Every variant says what was wrong (with the expected and the actual value) and how to fix it,
//! so a message can be shown to a user as it is.

use std::path::PathBuf;

/// Result with [`DiffusionError`] as the default error.
pub type Result<T, E = DiffusionError> = std::result::Result<T, E>;

/// What went wrong while building, training, sampling, saving or loading a diffusion model.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DiffusionError {
    /// The pose networks failed (completing a sampled latent with its global code).
    #[error(transparent)]
    Nets(#[from] npr_nets::NetsError),
    /// An atomic write or a folder lock failed (npr-fs).
    #[error(transparent)]
    Fs(#[from] npr_fs::FsError),
    /// A tensor operation failed.
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// A configuration or option is out of its valid range.
    #[error("invalid diffusion option {field}: {message}")]
    InvalidOption {
        /// The option, for example `keypoint_denoiser.heads`.
        field: &'static str,
        /// What is wrong and which values work.
        message: String,
    },
    /// Training without latents.
    #[error(
        "no latents to train on; pass the latents of the identity's training poses (extracted with g)"
    )]
    NoLatents,
    /// Training latents of different sizes.
    #[error(
        "latent {index} has {got_keypoints} keypoints with {got_dim} feature channels, latent 0 has {keypoints} with {dim}; train on latents of one pose extractor"
    )]
    LatentShape {
        /// The first latent that differs.
        index: usize,
        /// Keypoints of latent 0.
        keypoints: usize,
        /// Feature channels of latent 0.
        dim: usize,
        /// Keypoints of latent `index`.
        got_keypoints: usize,
        /// Feature channels of latent `index`.
        got_dim: usize,
    },
    /// Training latents whose anchors are not one set shared by all of them.
    #[error(
        "latent {index}'s anchors differ from latent 0's ({what}); an extractor sampling at rest gives every pose of one identity the same anchors: train on the latents of one model and one source template"
    )]
    AnchorMismatch {
        /// The first latent that differs.
        index: usize,
        /// How they differ (one has separate anchors and the other not, or the largest gap).
        what: String,
    },
    /// A latent to standardize or a sample request that does not fit the model.
    #[error("{what}: expected {expected:?}, got {got:?}")]
    Shape {
        /// Which tensor.
        what: &'static str,
        /// The shape the model was trained for.
        expected: Vec<usize>,
        /// The shape given.
        got: Vec<usize>,
    },
    /// The denoising loss became NaN or infinite.
    #[error("the diffusion loss became {loss} at step {step} (lr {lr:e}); lower the learning rate")]
    Diverged {
        /// The step (1-based, as in the loss log).
        step: u64,
        /// The loss value.
        loss: f64,
        /// The learning rate in use.
        lr: f64,
    },
    /// A file or folder could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A JSON file could not be read or written.
    #[error("{}: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// A stored model or checkpoint is incomplete or from another version.
    #[error("{}: {message}", path.display())]
    BadCheckpoint {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A checkpoint to resume from was written by a run with other options or data.
    #[error(
        "{}: the checkpoint was written by a run with {field} = {stored}, this run asks for {requested}; resume with the same options and latents, or start fresh",
        path.display()
    )]
    ResumeMismatch {
        /// The checkpoint's state file.
        path: PathBuf,
        /// What differs.
        field: &'static str,
        /// The stored value.
        stored: String,
        /// The requested value.
        requested: String,
    },
}

impl DiffusionError {
    /// `Io` for `path`, for `map_err`.
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { path, source }
    }

    /// `Json` for `path`, for `map_err`.
    pub(crate) fn json(path: impl Into<PathBuf>) -> impl FnOnce(serde_json::Error) -> Self {
        let path = path.into();
        move |source| Self::Json { path, source }
    }

    pub(crate) fn option(field: &'static str, message: impl Into<String>) -> Self {
        Self::InvalidOption {
            field,
            message: message.into(),
        }
    }
}
