//! The error type of npr-pipeline.
//!
//! Errors of the lower crates pass through with their own messages (they name the mesh, file and
//! element); the variants here say what the pipeline itself found wrong and how to fix it.

use std::path::PathBuf;

/// Result with [`PipelineError`] as the default error.
pub type Result<T, E = PipelineError> = std::result::Result<T, E>;

/// What went wrong while training, transferring or evaluating.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// A mesh problem (malformed file, defect, mismatched connectivity).
    #[error(transparent)]
    Geom(#[from] npr_geom::GeomError),
    /// A data-set problem.
    #[error(transparent)]
    Data(#[from] npr_data::DataError),
    /// A network problem (configuration, checkpoint, shapes).
    #[error(transparent)]
    Nets(#[from] npr_nets::NetsError),
    /// An atomic write or a folder lock failed (npr-fs).
    #[error(transparent)]
    Fs(#[from] npr_fs::FsError),
    /// A Poisson-solve problem (a template whose Laplacian cannot be factorized, bad Jacobians).
    #[error(transparent)]
    Poisson(#[from] npr_poisson::PoissonError),
    /// A refinement problem (options, a stored α fitted on another target, its checkpoint).
    #[error(transparent)]
    Refine(#[from] npr_refine::RefineError),
    /// A diffusion-model problem (training latents, options, a stored model or checkpoint).
    #[error(transparent)]
    Diffusion(#[from] npr_diffusion::DiffusionError),
    /// Two meshes could not be compared.
    #[error(transparent)]
    Eval(#[from] npr_eval::EvalError),
    /// A render failed (the image protocol).
    #[error(transparent)]
    Render(#[from] npr_render::RenderError),
    /// An image network failed (the image protocol's classifier and features); boxed, as the
    /// vision errors are large.
    #[error(transparent)]
    Vision(Box<npr_vision::VisionError>),
    /// A tensor operation failed.
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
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
    /// A model or checkpoint folder is incomplete or from another version.
    #[error("{}: {message}", path.display())]
    BadCheckpoint {
        /// The folder or file.
        path: PathBuf,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A checkpoint to resume from was written with other training options.
    #[error(
        "{}: the checkpoint was written by a run with {field} = {stored}, this run asks for \
         {requested}; resume with the same options, pass --fresh to start over, or choose \
         another --out folder",
        path.display()
    )]
    ResumeMismatch {
        /// The checkpoint's state file.
        path: PathBuf,
        /// The option that differs.
        field: &'static str,
        /// Its value in the checkpoint.
        stored: String,
        /// Its value in this run.
        requested: String,
    },
    /// Training produced a non-finite loss (before updating any weight: the checkpoints written
    /// so far are intact).
    #[error(
        "training diverged at step {step}: the loss is {loss}; the checkpoints written before it \
         are intact; start again (--fresh) with a lower learning rate (now {lr:e}) or check the \
         pose set for degenerate meshes"
    )]
    Diverged {
        /// The step (1-based, as in the log).
        step: u64,
        /// The loss value.
        loss: f32,
        /// The learning rate at that step.
        lr: f64,
    },
    /// An argument outside its valid range.
    #[error("invalid {name}: {message}")]
    InvalidArgument {
        /// The argument.
        name: &'static str,
        /// What is wrong and how to fix it.
        message: String,
    },
}

impl PipelineError {
    /// A closure mapping an I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| Self::Io { path, source }
    }

    /// A closure mapping a JSON error on `path`.
    pub fn json(path: impl Into<PathBuf>) -> impl FnOnce(serde_json::Error) -> Self {
        let path = path.into();
        move |source| Self::Json { path, source }
    }
}

impl From<npr_vision::VisionError> for PipelineError {
    fn from(e: npr_vision::VisionError) -> Self {
        Self::Vision(Box::new(e))
    }
}
