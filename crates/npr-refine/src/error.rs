//! The error type of npr-refine.
//!
//! Every variant says what was wrong (with the expected and the actual value) and how to fix it,
//! so a message can be shown to a user as it is.

use std::path::PathBuf;

/// Result with [`RefineError`] as the default error.
pub type Result<T, E = RefineError> = std::result::Result<T, E>;

/// What went wrong while building, fitting, saving or loading a refinement.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RefineError {
    /// The frozen networks failed (a latent of the wrong shape, too few keypoints).
    #[error(transparent)]
    Nets(#[from] npr_nets::NetsError),
    /// An atomic write or a folder lock failed (npr-fs).
    #[error(transparent)]
    Fs(#[from] npr_fs::FsError),
    /// The Poisson solve of the target failed.
    #[error(transparent)]
    Poisson(#[from] npr_poisson::PoissonError),
    /// A geometry operator rejected the target template.
    #[error(transparent)]
    Geom(#[from] npr_geom::GeomError),
    /// A tensor operation failed.
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// A configuration or option is out of its valid range.
    #[error("invalid refinement option {field}: {message}")]
    InvalidOption {
        /// The option, for example `refiner.heads`.
        field: &'static str,
        /// What is wrong and which values work.
        message: String,
    },
    /// A latent's feature width differs from the one the refiner was built for.
    #[error(
        "latent {index} has {got} feature channels but the refiner was built for {expected}; build it with RefinerConfig::for_nets of the networks that made the latents"
    )]
    LatentWidth {
        /// Which latent (0 for a single one).
        index: usize,
        /// The refiner's feature width `D`.
        expected: usize,
        /// The latent's.
        got: usize,
    },
    /// A fit without latents to fit on.
    #[error(
        "no latents to fit on; pass the latents of the source's training poses (extracted with g)"
    )]
    NoLatents,
    /// A target whose parts do not fit together or do not fit the networks.
    #[error("target {target}: {message}")]
    Target {
        /// The target template's name.
        target: String,
        /// What does not match and how to build the target instead.
        message: String,
    },
    /// The loss became NaN or infinite.
    #[error(
        "the refinement loss became {loss} at step {step} (lr {lr:e}); lower the learning rate"
    )]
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
    /// A stored refinement or checkpoint is incomplete or from another version.
    #[error("{}: {message}", path.display())]
    BadCheckpoint {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A checkpoint to resume from was written by a fit with other options or data.
    #[error(
        "{}: the checkpoint was written by a fit with {field} = {stored}, this fit asks for {requested}; resume with the same options and data, or start fresh",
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
    /// A refinement fitted on one target template applied to another.
    #[error(
        "the refinement was fitted on target {fitted_name} (fingerprint {fitted}) but is applied to {target} (fingerprint {actual}); a refinement belongs to one template: fit one for this target"
    )]
    WrongTarget {
        /// The template it was fitted on.
        fitted_name: String,
        /// Its fingerprint.
        fitted: String,
        /// The template it is applied to.
        target: String,
        /// That template's fingerprint.
        actual: String,
    },
}

impl RefineError {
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
