//! Vector cross-attention from query points to the nearest keypoints of a pose latent.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::{Dense, Mlp, Neighbourhood};

/// What a [`CrossAttention`] attends to.
#[derive(Clone, Copy, Debug)]
pub struct CrossAttentionInput<'a> {
    /// `h  #K by D` keypoint features.
    pub features: &'a Tensor,
    /// `z  #K by 3` keypoint positions.
    pub keypoints: &'a Tensor,
    /// `g  D` the global code.
    pub global: &'a Tensor,
    /// `q  #Q by 3` query positions.
    pub queries: &'a Tensor,
    /// The k nearest keypoints of every query (`#Q` queries into the `#K` keypoints).
    pub nearest: &'a Neighbourhood,
}

/// Vector cross-attention of the pose applier: every query attends to its k nearest keypoints
/// plus one global token made from `g` whose positional term is zero.
///
/// `w_qj = softmax_j(γ(φ(g) − ψ(h_j) + δ_qj))` per channel with `δ_qj = MLP(q − z_j)` (and `δ = 0`
/// for the global token), output `Σ_j w_qj ⊙ (α(h_j) + δ_qj)`. The query vector comes from `g`
/// (as the authors'): a query's identity enters through `δ` and through which keypoints are near.
///
/// Checkpoint names: `phi`, `psi`, `alpha` (D → width), `delta` (MLP 3 → width → width), `gamma`
/// (MLP width → width → width).
#[derive(Clone, Debug)]
pub struct CrossAttention {
    phi: Dense,
    psi: Dense,
    alpha: Dense,
    delta: Mlp,
    gamma: Mlp,
}

impl CrossAttention {
    /// A cross-attention from `latent_dim`-wide keypoint features to `width` channels.
    pub fn new(latent_dim: usize, width: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            phi: Dense::new(latent_dim, width, vb.pp("phi"))?,
            psi: Dense::new(latent_dim, width, vb.pp("psi"))?,
            alpha: Dense::new(latent_dim, width, vb.pp("alpha"))?,
            delta: Mlp::new(3, width, width, vb.pp("delta"))?,
            gamma: Mlp::new(width, width, width, vb.pp("gamma"))?,
        })
    }

    /// → `#Q by width`.
    pub fn forward(&self, input: CrossAttentionInput) -> Result<Tensor> {
        let nbrs = input.nearest;
        let q = nbrs.queries();
        let global = input.global.unsqueeze(0)?;
        // The global token is the keypoint table's extra last row, so one gather serves both.
        let tokens = Tensor::cat(&[input.features, &global], 0)?;
        let with_global = nbrs.with_extra_column(input.features.dim(0)? as u32)?;
        let keys = with_global.gather(&self.psi.forward(&tokens)?)?;
        let values = with_global.gather(&self.alpha.forward(&tokens)?)?;
        let width = keys.dim(2)?;
        let delta = Tensor::cat(
            &[
                &self
                    .delta
                    .forward(&nbrs.offsets(input.keypoints, input.queries)?.neg()?)?,
                &Tensor::zeros((q, 1, width), keys.dtype(), keys.device())?,
            ],
            1,
        )?;
        let query = self.phi.forward(&global)?;
        let logits = self
            .gamma
            .forward(&super::neighbour_relation(&delta, &keys, &query)?)?;
        super::neighbour_attention(&logits, &values.add(&delta)?)
    }
}
