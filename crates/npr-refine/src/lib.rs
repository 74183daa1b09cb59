//! # npr-refine
//!
//! The per-identity refinement of Sec. 3.4: a shallow network α between the pose extractor g
//! and the pose applier h, `V_i^T = h(α(Z_i^S), M̄^T)` (Eq. 5), fitted per target template with
//! geometric losses only (Eq. 6, Appendix A.1) while g and h stay frozen.
//!
//! - [`Refiner`] (α): a permutation-equivariant transformer over the K latent tokens
//!   `[z_k, h_k]` (keypoint and feature), residual through a zero-initialized last layer, so it
//!   is exactly the identity before fitting; [`Refiner::refine`] recomputes the global code from
//!   the refined features with the frozen g. [`Refinement`] holds it with its own parameter map
//!   and stores it (safetensors + JSON naming the target it was fitted on).
//! - [`RefineTarget`]: the target template with h's queries and, for Jacobians, the
//!   prefactorized Poisson solver; [`FrozenNets`]: g and h with their parameters as plain
//!   tensors, decoding latents on a target.
//! - [`RefineLoss`]: `λ_lap L_lap + λ_edge L_edge + λ_reg Σ_k (‖z_k − z′_k‖² + ‖h_k − h′_k‖²)`
//!   with the cotangent Laplacian of the template as a differentiable sparse operation
//!   ([`LaplacianOp`]), and `λ_thick` times the [`ThicknessTerm`] (not in the paper; on in
//!   [`FitOptions::for_nets`] for networks sampling at rest): the share of their rest
//!   thickness the pose squeezes out of the template's thin parts, which Eq. 6's terms cannot
//!   see (an ear whose two sheets have passed through each other keeps its edge lengths).
//! - [`fit`] / [`Fitter`]: Adam on α's parameters only, seeded batches, checkpoints written
//!   atomically from which a killed fit resumes to the same α bit for bit.
//!
//! Choices the paper leaves open (see each item): α has 2 blocks of width D with 4 heads
//! ([`RefinerConfig::for_nets`]); the Laplacian term is the mean Euclidean norm per vertex and the
//! edge term the mean over edges ([`RefineLoss`]); λ_reg = 5e-4 for these averaged terms
//! ([`LossWeights`]); 200 steps of Adam at 1e-3, 2 latents a step ([`FitOptions::for_nets`]);
//! h redoes its keypoint nearest-neighbour query on the refined keypoints
//! ([`FrozenNets::decode`]). On large targets the fit carries h's gradient back block by block
//! ([`GradientPath`]), so its memory stays bounded whatever the target's size.
//!
//! Geometry (the operator, the template) is assembled in f64, the networks and the loss run in
//! f32.
//!
//! ```
//! use candle_core::{Device, Tensor};
//! use npr_geom::ops::FaceGradients;
//! use npr_geom::primitives::torus;
//! use npr_nets::{NetsConfig, PoseNets, Tokens};
//! use npr_refine::{LossWeights, RefineLoss, Refinement, RefinerConfig};
//!
//! let device = Device::Cpu;
//! let template = torus(24, 12, 1.0, 0.3, 0.05, 1)?;
//! let nets = PoseNets::new(NetsConfig::small(), 0, &device)?;
//! let tokens = Tokens::faces(&FaceGradients::new(&template)?, &template)?;
//! let latent = nets.extractor().extract(&tokens, 0)?;
//! // α before fitting is the identity, bit for bit (its last layer starts at zero).
//! let alpha = Refinement::new(RefinerConfig::for_nets(nets.config()), 7, &device)?;
//! let refined = alpha.refiner().refine(&latent, nets.extractor())?;
//! let values = |t: &Tensor| t.flatten_all()?.to_vec1::<f32>();
//! assert_eq!(values(refined.keypoints())?, values(latent.keypoints())?);
//! assert_eq!(values(refined.features())?, values(latent.features())?);
//! // The geometric terms of Eq. 6 are zero on the template and grow when it is stretched.
//! let loss = RefineLoss::new(&template, LossWeights::default(), &device)?;
//! let v = npr_nets::positions_tensor(template.positions(), &device)?;
//! assert_eq!(loss.laplacian(&v)?.to_scalar::<f32>()?, 0.0);
//! assert_eq!(loss.edge(&v)?.to_scalar::<f32>()?, 0.0);
//! let stretched = v.affine(1.1, 0.0)?;
//! assert!(loss.laplacian(&stretched)?.to_scalar::<f32>()? > 0.0);
//! assert!(loss.edge(&stretched)?.to_scalar::<f32>()? > 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod error;
mod fit;
mod laplacian;
mod loss;
mod refiner;
mod target;
mod thickness;

pub use config::{FitOptions, LossWeights, RefinerConfig};
pub use error::{RefineError, Result};
pub use fit::{
    Checkpoints, FIT_STATE_FORMAT, FitLogLine, FitProgress, Fitted, Fitter, GradientPath, fit,
};
pub use laplacian::LaplacianOp;
pub use loss::{LossTerms, RefineLoss};
pub use refiner::{FittedOn, REFINEMENT_FILE, REFINEMENT_FORMAT, Refinement, Refiner};
pub use target::{FrozenNets, RefineTarget, fingerprint};
pub use thickness::{KEPT_FRACTION, ThicknessTerm};
