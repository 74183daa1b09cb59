//! # npr-nets
//!
//! The networks of npr (Sec. 3.2–3.3 of the paper), in candle:
//!
//! - [`layers`]: Point Transformer building blocks — vector self-attention over k nearest
//!   neighbours ([`layers::VectorAttention`]), transition down by FPS + kNN pooling
//!   ([`layers::TransitionDown`]) or by vector cross-attention ([`layers::TransitionAttention`]),
//!   full self-attention over a small set ([`layers::FullAttention`]), the applier's
//!   cross-attention ([`layers::CrossAttention`]), point-wise MLPs, normalization. Neighbour and FPS indices are computed outside autograd by
//!   npr-geom (k-d tree kNN, bucket FPS) and used with `index_select`.
//! - [`PoseExtractor`] (g): [`Tokens`] of a posed mesh (faces: centroid + 3×3 Jacobian relative
//!   to the template; or vertices) → [`PoseLatent`] (K keypoints `#K by 3`, features `#K by D`,
//!   global code `D`). Stack: `embed` (C → w0), block (k_input) over all (or FPS-subsampled)
//!   tokens, transition down to `mid_points`, MLP + block, `lift` (w0 → D), transition down to K,
//!   MLP + block, full self-attention blocks, `global = MLP(max-pool)`. Options of
//!   [`ExtractorConfig`] switch to the authors' blocks ([`NetsConfig::with_authors_blocks`]):
//!   attentive transitions ([`TransitionKind`]), vector attention over all keypoints
//!   ([`FinalBlockKind`]), MLPs after the blocks as well (`mlp_after_blocks`).
//! - [`PoseApplier`] (h): (latent, target template points) → per-face Jacobians `#F by 3 by 3`
//!   (solve with npr-poisson) or vertex positions `#V by 3`.
//! - [`PoseNets`]: both with one parameter map, seeded initialization and safetensors
//!   checkpoints with the [`NetsConfig`] beside them as JSON.
//! - For the code that trains them: [`Adam`] with saveable moments (exact resume), and
//!   [`ParameterAverage`], an exponential moving average of the parameters, saveable likewise;
//!   checkpoint folders are written with npr-fs.
//!
//! ```
//! use candle_core::Device;
//! use npr_geom::ops::{FaceGradients, face_centroids};
//! use npr_geom::primitives::torus;
//! use npr_nets::{NetsConfig, PoseNets, Tokens};
//!
//! // A template and a pose of it (here the template itself), as face tokens.
//! let template = torus(24, 12, 1.0, 0.3, 0.05, 1)?;
//! let tokens = Tokens::faces(&FaceGradients::new(&template)?, &template)?;
//! let nets = PoseNets::new(NetsConfig::small(), 0, &Device::Cpu)?;
//! // g: K = 48 keypoints of D = 64 features.
//! let latent = nets.extractor().extract(&tokens, 0)?;
//! assert_eq!(latent.keypoints().dims(), &[48, 3]);
//! assert_eq!(latent.features().dims(), &[48, 64]);
//! // h at initialization: the identity Jacobian on every face of any target.
//! let target = torus(20, 10, 1.0, 0.4, 0.0, 2)?;
//! let jacobians = nets.applier().infer(&latent, &face_centroids(&target))?;
//! assert_eq!(jacobians.dims(), &[target.face_count(), 3, 3]);
//! let eye = candle_core::Tensor::eye(3, candle_core::DType::F32, &Device::Cpu)?;
//! let off = jacobians.broadcast_sub(&eye)?.abs()?.max_all()?.to_scalar::<f32>()?;
//! assert!(off < 1e-6, "{off}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Positional inputs (`p_i − p_j`, `q − z_j`) are divided by fixed length scales of the model
//! ([`ExtractorScales`], [`ApplierConfig::length_scale`]), measured once on the source template
//! at rest ([`NetsConfig::with_length_scales_of`]) so the positional MLPs see O(1) offsets at
//! every level; without scaling the Fox overfit barely moved (see `layers::Neighbourhood`).
//! Being fixed, they keep h a local field: a target face's Jacobian depends on its centroid and
//! the latent only, not on the rest of the target mesh or its tessellation.
//!
//! Everything runs in f32 on the device of the `VarBuilder`; the `cuda` feature builds candle
//! with CUDA (index computation stays on the host, only index tensors cross).
//!
//! Normalization defaults to LayerNorm ([`layers::NormKind`]): the authors' BatchNorm with
//! batch 1 in train mode is per-input instance statistics over points, available as
//! [`layers::NormKind::Instance`]; LayerNorm is the closest stable equivalent, since it does not
//! couple points and stays defined for the small sets of the last levels.

mod applier;
mod average;
mod budget;
mod config;
mod device;
mod error;
mod extractor;
mod init;
mod latent;
mod memo;
mod model;
mod optim;
mod tensor_file;
mod tokens;
mod variant;

pub mod layers;

pub use applier::{LatentGradient, PoseApplier, QUERY_BLOCK};
pub use average::ParameterAverage;
pub use budget::check_fits;
pub use config::{
    ApplierConfig, ExtractorConfig, ExtractorScales, FinalBlockKind, JacobianForm, NetsConfig,
    SamplingFrame, TransitionKind,
};
pub use device::DeviceChoice;
pub use error::{NetsError, Result, TensorMismatch};
pub use extractor::{ExtractorPlan, PoseExtractor, positions_tensor};
pub use init::SeededInit;
pub use latent::PoseLatent;
pub use model::{CHECKPOINT_FORMAT, PoseNets};
pub use optim::{Adam, AdamConfig};
pub use tensor_file::{CHECKSUM_KEY, save_tensors, save_varmap, verify_tensors};
pub use tokens::Tokens;
pub use variant::Variant;
