//! # npr-diffusion
//!
//! The cascaded latent diffusion of Sec. 3.5: a generative model of one identity's pose latents
//! (`K` keypoints `Z  K by 3` with features `H  K by D`), trained on the latents the pose
//! extractor g gives its training poses, whose samples any pose applier h decodes on any
//! target.
//!
//! - [`NoiseSchedule`]: DDPM with `T = 1000` and β linear from 1e-4 to 5e-2 (Appendix A.1), the
//!   closed forms `ᾱ_t`, the posterior `q(x_{t−1} | x_t, x_0)`, the ancestral step (Eq. 9–10
//!   plus the posterior noise term the printed equations omit) and the DDIM step.
//! - [`SetDenoiser`]: a transformer over the `K` tokens with no positional index (permutation
//!   equivariant), time through adaptive LayerNorm ([`SetBlock`], [`TimestepEmbedding`]).
//! - [`KeypointDiffusion`] (stage 1, Eq. 7) and [`FeatureDiffusion`] (stage 2, Eq. 8, each token
//!   conditioned on its own keypoint); for an extractor sampling at rest both condition every
//!   token on its own anchor too (see [`KeypointDiffusion`]'s module).
//! - [`LatentSet`] (the training latents, checked to share one set of anchors), [`LatentStats`]
//!   (the standardization, stored with the model), [`LatentDiffusion`] (both stages, the
//!   schedule, the statistics and anchors; a folder on disk).
//! - [`Trainer`] / [`train`]: Adam on `L_Z + L_H`, seeded batches, atomic checkpoints from
//!   which a killed run resumes bit for bit; [`LatentDiffusion::sample`]: seeded DDPM or DDIM
//!   sampling of complete [`npr_nets::PoseLatent`]s (the global code recomputed by g).
//!
//! Choices the paper leaves open, decided here: standardization per anchor (each token's mean
//! pose subtracted) for an extractor sampling at rest, per channel otherwise
//! ([`Standardization`]); denoisers of width 64, 3 blocks, 4 heads on the CPU
//! ([`DiffusionConfig::small`]) and SALAD's 512 / 6 / 4 ([`DiffusionConfig::paper`]);
//! sinusoidal timestep features through an MLP, injected by adaptive LayerNorm instead of
//! SALAD's gated linear layers; both stages trained together, stage 2 on the clean keypoints;
//! batch 16 with a cosine learning-rate decay from the paper's 1e-3 ([`TrainOptions::small`]).
//! One departs from the paper, measured: the denoisers predict the velocity
//! `v = √ᾱ ε − √(1 − ᾱ) x_0` rather than the noise of Eq. 7–8 ([`Prediction`]); with noise
//! prediction the paper's schedule (`√ᾱ_T ≈ 3e-6`) made DDPM samples of the embedded body
//! fall apart.
//!
//! Networks run in f32; the schedule's coefficients are computed in f64.
//!
//! ```
//! use npr_diffusion::{NoiseSchedule, ScheduleConfig};
//!
//! // The paper's schedule: T = 1000, β linear from 1e-4 to 5e-2.
//! let schedule = NoiseSchedule::new(ScheduleConfig::default())?;
//! let t = 500;
//! // ᾱ_t is the product of (1 − β_s) up to t, and the forward process keeps unit variance.
//! let product: f64 = (0..=t).map(|s| 1.0 - schedule.beta(s)).product();
//! assert!((schedule.alpha_bar(t) - product).abs() < 1e-12 * product.max(1e-300));
//! let (a, b) = schedule.forward_coefficients(t);
//! assert!((a * a + b * b - 1.0).abs() < 1e-12);
//! // Recovering x_0 from x_t = a x_0 + b ε and the true ε is exact.
//! let (x0, eps) = (0.7, -1.3);
//! let (cx, ce) = schedule.clean_estimate(t);
//! assert!((cx * (a * x0 + b * eps) + ce * eps - x0).abs() < 1e-9);
//! # Ok::<(), npr_diffusion::DiffusionError>(())
//! ```

mod block;
mod config;
mod data;
mod denoiser;
mod error;
mod model;
mod prediction;
mod sample;
mod schedule;
mod stages;
mod stats;
mod time_embedding;
mod train;

pub use block::SetBlock;
pub use config::{DiffusionConfig, TrainOptions};
pub use data::{FEW_LATENTS, LatentSet};
pub use denoiser::{DenoiserConfig, SetDenoiser};
pub use error::{DiffusionError, Result};
pub use model::{DIFFUSION_FORMAT, LatentDiffusion, LatentShape};
pub use prediction::Prediction;
pub use sample::{CLEAN_CLIP, SampleOptions, SampleProgress, Sampler, Stage};
pub use schedule::{DdimStep, NoiseSchedule, ScheduleConfig};
pub use stages::{FeatureDiffusion, KeypointDiffusion};
pub use stats::{LatentStats, MIN_STD, Standardization};
pub use time_embedding::TimestepEmbedding;
pub use train::{
    CheckpointPolicy, StepDraw, StepLosses, TRAIN_STATE_FORMAT, Trained, Trainer, train,
};
