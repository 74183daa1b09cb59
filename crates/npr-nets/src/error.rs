//! The error type of npr-nets.
//!
//! Every variant names what was wrong (with expected and actual sizes or names) so the message
//! can be shown to a user as it is.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use candle_core::Tensor;

/// Result with [`NetsError`] as the default error.
pub type Result<T, E = NetsError> = std::result::Result<T, E>;

/// What went wrong while building, running, saving or loading a network.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NetsError {
    /// A tensor operation failed (shape or device errors inside a layer).
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// Sampling or nearest-neighbour search on the input points failed.
    #[error("geometry query failed: {0}")]
    Geom(#[from] npr_geom::GeomError),
    /// A configuration is inconsistent.
    #[error("invalid network configuration: {0}")]
    InvalidConfig(String),
    /// The input has fewer points than the network needs.
    #[error("{what}: {got} points given but the configuration needs at least {needed}")]
    TooFewPoints {
        /// Which input (tokens, keypoints, queries).
        what: &'static str,
        /// The minimum count.
        needed: usize,
        /// The count given.
        got: usize,
    },
    /// The tokens are of the wrong kind or their arrays disagree in length.
    #[error("bad tokens: {0}")]
    Tokens(String),
    /// A latent's anchors do not match its keypoints.
    #[error(
        "bad pose latent anchors: shape {anchors:?}, but the keypoints are {keypoints:?}; give one anchor per keypoint"
    )]
    AnchorShape {
        /// Shape of the anchors.
        anchors: Vec<usize>,
        /// Shape of the keypoints.
        keypoints: Vec<usize>,
    },
    /// An extractor that samples at rest got tokens without rest positions.
    #[error(
        "the extractor samples its levels at rest (SamplingFrame::Rest) but the tokens carry no rest positions; build them with Tokens::with_rest(the template's token positions)"
    )]
    MissingRest,
    /// A device name that is none of `cpu`, `cuda`, `cuda:N`.
    #[error(
        "unknown device `{0}`: expected `cpu`, `cuda` or `cuda:N` (N the GPU's ordinal, 0 first)"
    )]
    UnknownDevice(String),
    /// A CUDA device was asked of a build without CUDA support.
    #[error(
        "device cuda:{ordinal} asked for, but this build has no CUDA support; use --device cpu, or build with `--features cuda` on a machine with the CUDA toolkit (docs/cuda.md)"
    )]
    NoCuda {
        /// The GPU ordinal asked for.
        ordinal: usize,
    },
    /// A `cuda` build could not load the CUDA libraries when the GPU was opened.
    #[error(
        "device cuda:{ordinal} could not be opened: {reason}. This binary loads the NVIDIA driver's libcuda.so.1 and CUDA's libcublas, libcublasLt, libcurand and libnvrtc when a GPU is first used: install the driver, put those libraries on LD_LIBRARY_PATH (docs/cuda.md), or use --device cpu"
    )]
    CudaUnavailable {
        /// The GPU ordinal asked for.
        ordinal: usize,
        /// What the CUDA loader said.
        reason: String,
    },
    /// The upstream gradient handed to [`crate::PoseApplier::latent_gradient`] is not shaped
    /// like the applier's output.
    #[error(
        "the upstream gradient has shape {got:?} but the applier's output for these queries is {expected:?}; pass ∂L/∂output of the same queries"
    )]
    UpstreamShape {
        /// Shape of the upstream gradient.
        got: Vec<usize>,
        /// Shape of the applier's output.
        expected: Vec<usize>,
    },
    /// A pose latent has inconsistent shapes.
    #[error(
        "bad pose latent: keypoints {keypoints:?}, features {features:?}, global {global:?}; expected [K, 3], [K, {dim}] and [{dim}]"
    )]
    LatentShape {
        /// Shape of the keypoints.
        keypoints: Vec<usize>,
        /// Shape of the features.
        features: Vec<usize>,
        /// Shape of the global code.
        global: Vec<usize>,
        /// Feature dimension the network expects.
        dim: usize,
    },
    /// Reading or writing a checkpoint file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Writing a tensor file failed (a full disk, a read-only folder).
    #[error(
        "{}: writing failed: {message}; free some space or choose a writable output folder",
        path.display()
    )]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        message: String,
    },
    /// A tensor file is truncated or damaged ([`crate::verify_tensors`]).
    #[error(
        "{}: {message}; restore the file from a copy, or delete it and train again",
        path.display()
    )]
    CorruptFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A checkpoint's configuration file is not valid JSON for this version.
    #[error("{}: not a valid npr-nets checkpoint configuration: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
    /// A configuration asks for more parameters than the weight file beside it can hold: it
    /// is damaged or belongs to other weights (found before anything was allocated).
    #[error(
        "{}: the network it configures needs more parameters than the {holds} f32 values {} \
         can hold; the configuration is damaged or belongs to other weights",
        config.display(),
        path.display()
    )]
    ConfigExceedsWeights {
        /// The configuration file.
        config: PathBuf,
        /// The weight file.
        path: PathBuf,
        /// The f32 values the file can hold at most.
        holds: usize,
    },
    /// A weight file's tensors do not match the networks of the configuration beside it (the
    /// `.json` file of the same stem).
    #[error(
        "{}: the tensors do not match the configuration in {}: missing {}, unexpected {}, wrong \
         shape or dtype {}; the two files come from different runs or one of them is damaged",
        path.display(),
        path.with_extension("json").display(),
        brief(&tensors.missing),
        brief(&tensors.unexpected),
        brief(&tensors.mismatched)
    )]
    CheckpointMismatch {
        /// The safetensors file.
        path: PathBuf,
        /// What differs (boxed: the error stays small on the happy path).
        tensors: Box<TensorMismatch>,
    },
    /// A stored parameter average does not match the parameters of the networks being trained.
    #[error(
        "{}: the parameter average does not match the networks being trained: missing {}, \
         unexpected {}, wrong shape or dtype {}; the checkpoint holds another run's state, pass \
         --fresh to start over",
        path.display(),
        brief(&tensors.missing),
        brief(&tensors.unexpected),
        brief(&tensors.mismatched)
    )]
    AverageMismatch {
        /// The safetensors file.
        path: PathBuf,
        /// What differs, by parameter name.
        tensors: Box<TensorMismatch>,
    },
    /// Parameter values handed to [`crate::PoseNets::with_parameters`] are not those of the
    /// networks.
    #[error(
        "the parameter values are not those of these networks: missing {}, unexpected {}, wrong \
         shape or dtype {}; pass the values of networks of the same configuration",
        brief(&tensors.missing),
        brief(&tensors.unexpected),
        brief(&tensors.mismatched)
    )]
    ParametersMismatch {
        /// What differs, by parameter name.
        tensors: Box<TensorMismatch>,
    },
    /// Stored optimizer moments do not match the parameters of the networks being trained.
    #[error(
        "{}: the optimizer moments do not match the networks being trained: missing {}, \
         unexpected {}, wrong shape or dtype {}; the checkpoint holds another run's state",
        path.display(),
        brief(&tensors.missing),
        brief(&tensors.unexpected),
        brief(&tensors.mismatched)
    )]
    MomentsMismatch {
        /// The safetensors file.
        path: PathBuf,
        /// What differs, by moment name (`m.<parameter>`, `v.<parameter>`).
        tensors: Box<TensorMismatch>,
    },
}

/// How stored tensors differ from the ones expected, by name.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct TensorMismatch {
    /// Expected and absent from the file.
    pub missing: Vec<String>,
    /// In the file and not expected.
    pub unexpected: Vec<String>,
    /// `name: expected … found …` for every tensor of the wrong shape or dtype.
    pub mismatched: Vec<String>,
}

impl TensorMismatch {
    /// How `stored` differs from `expected` (each name with a tensor of the shape and dtype it
    /// must have), every list sorted by name; `None` when both hold the same names with the same
    /// shapes and dtypes.
    pub(crate) fn between<'a>(
        expected: impl IntoIterator<Item = (String, &'a Tensor)>,
        stored: &BTreeMap<String, Tensor>,
    ) -> Option<Self> {
        let mut mismatch = Self::default();
        let mut seen = BTreeSet::new();
        for (name, want) in expected {
            match stored.get(&name) {
                None => mismatch.missing.push(name.clone()),
                Some(t) if t.shape() != want.shape() || t.dtype() != want.dtype() => {
                    mismatch.mismatched.push(format!(
                        "{name}: expected {:?} {:?}, found {:?} {:?}",
                        want.dtype(),
                        want.dims(),
                        t.dtype(),
                        t.dims()
                    ))
                }
                Some(_) => {}
            }
            seen.insert(name);
        }
        mismatch.unexpected = stored
            .keys()
            .filter(|name| !seen.contains(*name))
            .cloned()
            .collect();
        // `expected` may come from a hash map: sorted, an error names the same tensors first
        // on every run.
        mismatch.missing.sort();
        mismatch.mismatched.sort();
        let same = mismatch.missing.is_empty()
            && mismatch.unexpected.is_empty()
            && mismatch.mismatched.is_empty();
        (!same).then_some(mismatch)
    }
}

/// The error of a parameter map whose lock a panicking thread left poisoned.
pub(crate) fn poisoned_lock() -> NetsError {
    NetsError::InvalidConfig(
        "the parameter map's lock is poisoned (a thread panicked while holding it)".into(),
    )
}

/// The first three entries of a list and how many more, so an error stays readable when a
/// whole network mismatches.
fn brief(items: &[String]) -> String {
    match items.len() {
        0 => "none".into(),
        n if n <= 3 => items.join(", "),
        n => format!("{} and {} more", items[..3].join(", "), n - 3),
    }
}
