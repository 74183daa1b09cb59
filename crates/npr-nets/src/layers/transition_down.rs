//! Transition down: pool the features of a point set onto a farthest-point subset.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use super::{Dense, Neighbourhood, Norm, NormKind};

/// How a [`TransitionDown`] pools the k neighbours of each sampled point.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Pooling {
    /// Per-channel softmax weights from a learned score (the authors' choice).
    #[default]
    Attentive,
    /// Per-channel maximum (the original Point Transformer).
    Max,
}

/// Transition down: for every sampled point `i` (a subset chosen by FPS, outside autograd), its
/// k nearest input points `j` give `f_ij = ReLU(norm(Linear([p_j − p_i, x_j])))`, pooled over j.
///
/// Checkpoint names: `proj` ((in + 3) → out), `norm`, and `score` (out → out) for attentive
/// pooling.
#[derive(Clone, Debug)]
pub struct TransitionDown {
    proj: Dense,
    norm: Norm,
    score: Option<Dense>,
}

impl TransitionDown {
    /// A transition from `in_dim` to `out_dim` channels.
    pub fn new(
        in_dim: usize,
        out_dim: usize,
        pooling: Pooling,
        norm: NormKind,
        vb: VarBuilder,
    ) -> Result<Self> {
        Ok(Self {
            proj: Dense::new(in_dim + 3, out_dim, vb.pp("proj"))?,
            norm: Norm::new(norm, out_dim, vb.pp("norm"))?,
            score: match pooling {
                Pooling::Attentive => Some(Dense::new(out_dim, out_dim, vb.pp("score"))?),
                Pooling::Max => None,
            },
        })
    }

    /// `x  #N by in` features at `p  #N by 3`, `sampled  #M by 3` the positions of the chosen
    /// subset, `nbrs` the k nearest of the #N points for each of the #M → `#M by out`.
    pub fn forward(
        &self,
        x: &Tensor,
        p: &Tensor,
        sampled: &Tensor,
        nbrs: &Neighbourhood,
    ) -> Result<Tensor> {
        let rel = nbrs.offsets(p, sampled)?;
        let grouped = Tensor::cat(&[&rel, &nbrs.gather(x)?], 2)?;
        let f = super::relu(&self.norm.forward(&self.proj.forward(&grouped)?)?)?;
        match &self.score {
            Some(score) => super::neighbour_attention(&score.forward(&f)?, &f),
            None => f.max(1),
        }
    }
}
