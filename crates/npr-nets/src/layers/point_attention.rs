//! The Point Transformer block: vector self-attention over the k nearest neighbours.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::{Dense, Mlp, Neighbourhood, Norm, NormKind};

/// Vector self-attention over k nearest neighbours (Zhao et al. 2021) with a residual
/// connection and normalization.
///
/// For point `i` with neighbours `j`:
/// `w_ij = softmax_j(γ(φ(x_i) − ψ(x_j) + δ_ij))` per channel, `δ_ij = MLP(p_i − p_j)` (3 → d → d),
/// `y_i = norm(x_i + out(Σ_j w_ij ⊙ (α(x_j) + δ_ij)))`.
///
/// Checkpoint names: `phi`, `psi`, `alpha` (d → d), `delta` (MLP 3 → d → d), `gamma`
/// (MLP d → d → d), `out` (d → d), `norm`.
#[derive(Clone, Debug)]
pub struct VectorAttention {
    phi: Dense,
    psi: Dense,
    alpha: Dense,
    delta: Mlp,
    gamma: Mlp,
    out: Dense,
    norm: Norm,
}

impl VectorAttention {
    /// A block of width `dim`.
    pub fn new(dim: usize, norm: NormKind, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            phi: Dense::new(dim, dim, vb.pp("phi"))?,
            psi: Dense::new(dim, dim, vb.pp("psi"))?,
            alpha: Dense::new(dim, dim, vb.pp("alpha"))?,
            delta: Mlp::new(3, dim, dim, vb.pp("delta"))?,
            gamma: Mlp::new(dim, dim, dim, vb.pp("gamma"))?,
            out: Dense::new(dim, dim, vb.pp("out"))?,
            norm: Norm::new(norm, dim, vb.pp("norm"))?,
        })
    }

    /// `x  #N by d` features, `p  #N by 3` positions, `nbrs` the k nearest neighbours of every
    /// point among the same points (`#N` queries) → `#N by d`.
    pub fn forward(&self, x: &Tensor, p: &Tensor, nbrs: &Neighbourhood) -> Result<Tensor> {
        // The map φ(x_i) − ψ(x_j) is linear, so ψ and α run on the #N points and the results are
        // gathered, instead of gathering x and running them on #N·k rows.
        let q = self.phi.forward(x)?.unsqueeze(1)?;
        let k = nbrs.gather(&self.psi.forward(x)?)?;
        let v = nbrs.gather(&self.alpha.forward(x)?)?;
        // p_i − p_j, the negation of the neighbourhood offsets.
        let delta = self.delta.forward(&nbrs.offsets(p, p)?.neg()?)?;
        let logits = self
            .gamma
            .forward(&k.broadcast_sub(&q)?.neg()?.add(&delta)?)?;
        let w = super::neighbour_softmax(&logits)?;
        let agg = w.mul(&v.add(&delta)?)?.sum(1)?;
        self.norm.forward(&(x + self.out.forward(&agg)?)?)
    }
}
