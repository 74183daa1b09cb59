//! Transition down by vector cross-attention from each sampled centre to its k nearest input
//! points (the authors' attentive set abstraction).

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::point_attention::VectorCore;
use super::{Dense, Mlp, Neighbourhood, Norm, NormKind, ResidualMlp};

/// Transition down as two passes of vector cross-attention from each centre `c` (a subset of
/// the input chosen by FPS, outside autograd) to its k nearest input points `j`.
///
/// With `x_c` the centre's own input feature (the input point it was sampled from) and
/// `δ_cj = MLP((p_j − p_c) / s)` (the neighbourhood's fixed length scale `s`), each pass is a
/// vector attention `A(q) = Σ_j softmax_j(γ(φ(q) − ψ(x_j) + δ_cj)) ⊙ (α(x_j) + δ_cj)`:
///
/// - `r1 = norm0(a + MLP(a))` with `a = A₁(x_c)` (the first pass, queried by the centre),
/// - `r2 = A₂(r1)` (the second pass, queried by the first one's result; the same `δ`),
/// - `y = norm2(norm1(r1 + r2) + skip(x_c))`, `skip` the identity, or a Linear when the widths
///   differ.
///
/// This follows the authors' `TransformerSetAbstraction` (`src/networks/encoder/blocks.py`):
/// two passes with their own φ, ψ, α, γ and one shared positional MLP on `p_j − p_c`, a
/// residual MLP after the first pass, the sum of both passes normalized, then the centre's
/// input feature added and normalized again. It differs in: biased φ, ψ, α (the authors' have
/// no bias; as in [`super::VectorAttention`]); offsets divided by the fixed length scale (the
/// authors' are raw); the MLP after the first pass is [`ResidualMlp`] (no normalization
/// between its two layers, where the authors have a BatchNorm); every normalization is the
/// configured [`NormKind`] (the authors' BatchNorm in train mode is [`NormKind::Instance`]);
/// and the input and output widths may differ (the authors' are equal; the centre residual is
/// then projected).
///
/// Checkpoint names: `delta` (MLP 3 → out → out), `first.{phi,psi,alpha,gamma}` (φ, ψ, α from
/// in → out, γ MLP out → out → out), `mlp` ([`ResidualMlp`] out → out → out), `second.{phi,psi,
/// alpha,gamma}` (φ out → out, ψ and α in → out), `norm1`, `norm2`, and `skip` (in → out) only
/// when the widths differ.
#[derive(Clone, Debug)]
pub struct TransitionAttention {
    delta: Mlp,
    first: VectorCore,
    mlp: ResidualMlp,
    second: VectorCore,
    norm1: Norm,
    skip: Option<Dense>,
    norm2: Norm,
}

impl TransitionAttention {
    /// A transition from `in_dim` to `out_dim` channels.
    pub fn new(in_dim: usize, out_dim: usize, norm: NormKind, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            delta: Mlp::new(3, out_dim, out_dim, vb.pp("delta"))?,
            first: VectorCore::new(in_dim, in_dim, out_dim, &vb.pp("first"))?,
            mlp: ResidualMlp::new(out_dim, out_dim, norm, vb.pp("mlp"))?,
            second: VectorCore::new(out_dim, in_dim, out_dim, &vb.pp("second"))?,
            norm1: Norm::new(norm, out_dim, vb.pp("norm1"))?,
            skip: if in_dim == out_dim {
                None
            } else {
                Some(Dense::new(in_dim, out_dim, vb.pp("skip"))?)
            },
            norm2: Norm::new(norm, out_dim, vb.pp("norm2"))?,
        })
    }

    /// `x  #N by in` features at `p  #N by 3`, `sampled  #M by 3` the centres' positions,
    /// `centres  #M` (u32) the input row each centre was sampled from, `nbrs` the k nearest of
    /// the #N points for each of the #M → `#M by out`.
    pub fn forward(
        &self,
        x: &Tensor,
        p: &Tensor,
        sampled: &Tensor,
        centres: &Tensor,
        nbrs: &Neighbourhood,
    ) -> Result<Tensor> {
        let delta = self.delta.forward(&nbrs.offsets(p, sampled)?)?;
        let own = x.index_select(centres, 0)?;
        let r1 = self
            .mlp
            .forward(&self.first.forward(&own, x, nbrs, &delta)?)?;
        let r2 = self.second.forward(&r1, x, nbrs, &delta)?;
        let own = match &self.skip {
            Some(skip) => skip.forward(&own)?,
            None => own,
        };
        self.norm2
            .forward(&(self.norm1.forward(&(r1 + r2)?)? + own)?)
    }
}
