//! Sizes of a diffusion model and the options of its training.

use npr_nets::AdamConfig;
use serde::{Deserialize, Serialize};

use crate::{DenoiserConfig, DiffusionError, Prediction, Result, ScheduleConfig, Standardization};

/// The sizes of both stages and the noise schedule.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DiffusionConfig {
    /// Stage 1, the keypoints ([`crate::KeypointDiffusion`]).
    pub keypoint_denoiser: DenoiserConfig,
    /// Stage 2, the features ([`crate::FeatureDiffusion`]).
    pub feature_denoiser: DenoiserConfig,
    /// `T` and the β range.
    pub schedule: ScheduleConfig,
    /// What the latents are standardized by (absent from models stored before it existed:
    /// [`Standardization::PerChannel`]).
    #[serde(default)]
    pub standardization: Standardization,
    /// What both denoisers predict (absent from models stored before it existed:
    /// [`Prediction::Noise`]).
    #[serde(default)]
    pub prediction: Prediction,
}

impl DiffusionConfig {
    /// The paper's sizes: SALAD-sized denoisers ([`DenoiserConfig::paper`]) for both stages and
    /// its schedule (T = 1000, β 1e-4 → 5e-2); like [`DiffusionConfig::small`], velocity
    /// prediction instead of the paper's noise and per-channel standardization (the one valid
    /// for every latent set; [`Standardization::PerAnchor`] for an extractor sampling at rest).
    pub fn paper() -> Self {
        Self {
            keypoint_denoiser: DenoiserConfig::paper(),
            feature_denoiser: DenoiserConfig::paper(),
            schedule: ScheduleConfig::default(),
            standardization: Standardization::PerChannel,
            prediction: Prediction::Velocity,
        }
    }

    /// [`DenoiserConfig::small`] for both stages, the paper's schedule, velocity prediction
    /// ([`Prediction::Velocity`]: with the paper's noise prediction, DDPM samples of the
    /// embedded body fall apart; docs/results.md) and per-channel standardization.
    pub fn small() -> Self {
        Self {
            keypoint_denoiser: DenoiserConfig::small(),
            feature_denoiser: DenoiserConfig::small(),
            schedule: ScheduleConfig::default(),
            standardization: Standardization::PerChannel,
            prediction: Prediction::Velocity,
        }
    }

    /// Fails with the first size out of range.
    pub fn validate(&self) -> Result<()> {
        self.keypoint_denoiser.validate("keypoint_denoiser")?;
        self.feature_denoiser.validate("feature_denoiser")?;
        self.schedule.validate()
    }
}

/// How to train (everything that changes the result; resuming requires the same values).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// Sizes.
    pub config: DiffusionConfig,
    /// Optimizer steps.
    pub steps: u64,
    /// Latents per step (drawn with replacement), each with its own timestep and noise per stage.
    pub batch: usize,
    /// Learning rate at step 0 (the paper: 1e-3).
    pub lr: f64,
    /// Learning rate at the last step; in between it follows a half cosine.
    pub lr_final: f64,
    /// Adam's β and ε (the paper: standard parameters).
    pub adam: AdamConfig,
    /// Seed of the initialization, the batches, timesteps and noise.
    pub seed: u64,
}

impl TrainOptions {
    /// The CPU default: [`DiffusionConfig::small`], 3000 steps of 16 latents, Adam at the
    /// paper's 1e-3 decaying to 1e-5.
    pub fn small() -> Self {
        Self {
            config: DiffusionConfig::small(),
            steps: 3000,
            batch: 16,
            lr: 1e-3,
            lr_final: 1e-5,
            adam: AdamConfig::default(),
            seed: 0,
        }
    }

    /// The learning rate of `step` (0-based).
    pub fn lr_at(&self, step: u64) -> f64 {
        let t = step as f64 / self.steps.max(1) as f64;
        self.lr_final + 0.5 * (self.lr - self.lr_final) * (1.0 + (std::f64::consts::PI * t).cos())
    }

    /// Fails with the first option out of range.
    pub fn validate(&self) -> Result<()> {
        self.config.validate()?;
        if self.batch == 0 {
            return Err(DiffusionError::option(
                "batch",
                "0: use at least 1 (16 is the default)",
            ));
        }
        if !(self.lr > 0.0
            && self.lr.is_finite()
            && self.lr_final >= 0.0
            && self.lr_final <= self.lr)
        {
            return Err(DiffusionError::option(
                "lr",
                format!(
                    "{} → {}: need 0 < lr, 0 ≤ lr_final ≤ lr (1e-3 → 1e-5)",
                    self.lr, self.lr_final
                ),
            ));
        }
        Ok(())
    }
}
