//! The Point Transformer block: vector self-attention over the k nearest neighbours.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::{Dense, Mlp, Neighbourhood, Norm, NormKind};

/// The vector attention of one query set over its neighbours, with the positional term given:
/// `Σ_j softmax_j(γ(φ(q_i) − ψ(x_j) + δ_ij)) ⊙ (α(x_j) + δ_ij)`, softmax per channel.
///
/// Shared by [`VectorAttention`] (queries = the points themselves) and
/// [`super::TransitionAttention`] (queries = the sampled centres). Checkpoint names, directly
/// under its builder: `phi` (query width → d), `psi`, `alpha` (key width → d), `gamma`
/// (MLP d → d → d).
#[derive(Clone, Debug)]
pub(crate) struct VectorCore {
    phi: Dense,
    psi: Dense,
    alpha: Dense,
    gamma: Mlp,
}

impl VectorCore {
    /// Queries of `query_dim` channels attending to points of `key_dim` channels, `dim` out.
    pub(crate) fn new(
        query_dim: usize,
        key_dim: usize,
        dim: usize,
        vb: &VarBuilder,
    ) -> Result<Self> {
        Ok(Self {
            phi: Dense::new(query_dim, dim, vb.pp("phi"))?,
            psi: Dense::new(key_dim, dim, vb.pp("psi"))?,
            alpha: Dense::new(key_dim, dim, vb.pp("alpha"))?,
            gamma: Mlp::new(dim, dim, dim, vb.pp("gamma"))?,
        })
    }

    /// `queries  #Q by query_dim`, `x  #N by key_dim`, `nbrs` the k neighbours among the #N of
    /// each of the #Q, `delta  #Q by k by d` → `#Q by d`.
    pub(crate) fn forward(
        &self,
        queries: &Tensor,
        x: &Tensor,
        nbrs: &Neighbourhood,
        delta: &Tensor,
    ) -> Result<Tensor> {
        // The map φ(q_i) − ψ(x_j) is linear, so ψ and α run on the #N points and the results are
        // gathered, instead of gathering x and running them on #Q·k rows.
        let q = self.phi.forward(queries)?;
        let k = nbrs.gather(&self.psi.forward(x)?)?;
        let v = nbrs.gather(&self.alpha.forward(x)?)?;
        let logits = self
            .gamma
            .forward(&super::neighbour_relation(delta, &k, &q)?)?;
        super::neighbour_attention(&logits, &v.add(delta)?)
    }
}

/// Vector self-attention over k nearest neighbours (Zhao et al. 2021) with a residual
/// connection and normalization.
///
/// For point `i` with neighbours `j`:
/// `w_ij = softmax_j(γ(φ(x_i) − ψ(x_j) + δ_ij))` per channel, `δ_ij = MLP(p_i − p_j)` (3 → d → d),
/// `y_i = norm(x_i + out(Σ_j w_ij ⊙ (α(x_j) + δ_ij)))`.
///
/// With [`Neighbourhood::complete`] every point attends to all points: the authors' final
/// blocks over the keypoints (`group_all`).
///
/// Checkpoint names: `phi`, `psi`, `alpha` (d → d), `delta` (MLP 3 → d → d), `gamma`
/// (MLP d → d → d), `out` (d → d), `norm`.
#[derive(Clone, Debug)]
pub struct VectorAttention {
    core: VectorCore,
    delta: Mlp,
    out: Dense,
    norm: Norm,
}

impl VectorAttention {
    /// A block of width `dim`.
    pub fn new(dim: usize, norm: NormKind, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            core: VectorCore::new(dim, dim, dim, &vb)?,
            delta: Mlp::new(3, dim, dim, vb.pp("delta"))?,
            out: Dense::new(dim, dim, vb.pp("out"))?,
            norm: Norm::new(norm, dim, vb.pp("norm"))?,
        })
    }

    /// `x  #N by d` features, `p  #N by 3` positions, `nbrs` the k nearest neighbours of every
    /// point among the same points (`#N` queries) → `#N by d`.
    pub fn forward(&self, x: &Tensor, p: &Tensor, nbrs: &Neighbourhood) -> Result<Tensor> {
        // p_i − p_j, the negation of the neighbourhood offsets.
        let delta = self.delta.forward(&nbrs.offsets(p, p)?.neg()?)?;
        let agg = self.core.forward(x, x, nbrs, &delta)?;
        self.norm.forward(&(x + self.out.forward(&agg)?)?)
    }
}
