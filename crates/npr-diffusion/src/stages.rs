//! The two stages of the cascade (Sec. 3.5, Eq. 7–8), each a [`SetDenoiser`] with what it is
//! conditioned on.
//!
//! Anchors: a pose extractor sampling at rest ([`npr_nets::SamplingFrame::Rest`]) gives every
//! pose of an identity the same anchors (keypoint `k` is the posed position of the rest point
//! `a_k`), so the keypoint set is not an unordered set independent of them: keypoint `k` must be
//! generated for anchor `k`. Such models condition every token on its own anchor (still jointly
//! equivariant over the `(anchor, token)` pairs). With the paper's extractor the keypoints are
//! their own anchors and stage 1 is unconditional.

use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

use crate::denoiser::conditioning;
use crate::{DenoiserConfig, SetDenoiser};

/// Stage 1, `ε_τ(Z_t, t)` (or `ε_τ(Z_t, A, t)` with anchors `A`): the noise of the keypoints.
///
/// Shapes (standardized): `Z_t  B by K by 3`, `A  K by 3` → `B by K by 3`.
#[derive(Clone, Debug)]
pub struct KeypointDiffusion {
    denoiser: SetDenoiser,
}

impl KeypointDiffusion {
    /// The stage-1 denoiser; `anchored`: conditioned on the model's anchors.
    pub fn new(config: DenoiserConfig, anchored: bool, vb: VarBuilder) -> Result<Self> {
        let cond = if anchored { 3 } else { 0 };
        Ok(Self {
            denoiser: SetDenoiser::new(config, 3, cond, vb)?,
        })
    }

    /// Whether it is conditioned on anchors.
    pub fn anchored(&self) -> bool {
        self.denoiser.cond_dim() == 3
    }

    /// `ε̂  B by K by 3` of the noisy keypoints `z_t  B by K by 3` at timesteps `t  B`; `anchors`
    /// (`K by 3`) must be given exactly when the stage is anchored.
    pub fn predict_noise(
        &self,
        z_t: &Tensor,
        anchors: Option<&Tensor>,
        t: &[usize],
    ) -> Result<Tensor> {
        let cond = conditioning(&[], anchors, z_t.dim(0)?)?;
        self.denoiser.forward(z_t, cond.as_ref(), t)
    }
}

/// Stage 2, `ε_μ(H_t, Z_0, t)`: the noise of the features, each token conditioned on its own
/// clean keypoint (and its anchor when the model has separate anchors).
///
/// Shapes (standardized): `H_t  B by K by D`, `Z_0  B by K by 3`, `A  K by 3` → `B by K by D`.
#[derive(Clone, Debug)]
pub struct FeatureDiffusion {
    denoiser: SetDenoiser,
}

impl FeatureDiffusion {
    /// The stage-2 denoiser of `dim` feature channels; `anchored`: conditioned on anchors too.
    pub fn new(config: DenoiserConfig, dim: usize, anchored: bool, vb: VarBuilder) -> Result<Self> {
        let cond = if anchored { 6 } else { 3 };
        Ok(Self {
            denoiser: SetDenoiser::new(config, dim, cond, vb)?,
        })
    }

    /// `ε̂  B by K by D` of the noisy features `h_t` given the clean keypoints `z_0` at timesteps
    /// `t  B`; `anchors` as for [`KeypointDiffusion::predict_noise`].
    pub fn predict_noise(
        &self,
        h_t: &Tensor,
        z_0: &Tensor,
        anchors: Option<&Tensor>,
        t: &[usize],
    ) -> Result<Tensor> {
        let cond = conditioning(&[z_0], anchors, h_t.dim(0)?)?;
        self.denoiser.forward(h_t, cond.as_ref(), t)
    }
}
