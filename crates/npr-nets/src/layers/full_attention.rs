//! Full multi-head self-attention over a small point set, followed by an MLP.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

use super::{Dense, Mlp, Norm, NormKind, ResidualMlp};

/// Sizes of a [`FullAttention`] block.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FullAttentionConfig {
    /// Channels `d`.
    pub dim: usize,
    /// Attention heads; must divide `dim`.
    pub heads: usize,
    /// Hidden width of the MLP after the attention.
    pub mlp_hidden: usize,
    /// Normalization after each residual.
    pub norm: NormKind,
}

impl Default for FullAttentionConfig {
    fn default() -> Self {
        Self {
            dim: 256,
            heads: 4,
            mlp_hidden: 512,
            norm: NormKind::Layer,
        }
    }
}

/// Self-attention among all `#M` points (every pair; meant for the ~100 keypoints) with a learned
/// positional encoding `MLP(p)` added to the input, then a residual MLP:
/// `h = norm1(x + out(MHA(x + pe(p))))`, `y = norm2(h + MLP(h))`. Permutation-equivariant.
///
/// Checkpoint names: `pe` (MLP 3 → d → d), `qkv` (d → 3d), `out`, `norm`, `mlp`.
#[derive(Clone, Debug)]
pub struct FullAttention {
    pe: Mlp,
    qkv: Dense,
    out: Dense,
    norm: Norm,
    mlp: ResidualMlp,
    heads: usize,
}

impl FullAttention {
    /// A block with the given sizes.
    pub fn new(cfg: FullAttentionConfig, vb: VarBuilder) -> Result<Self> {
        if cfg.heads == 0 || !cfg.dim.is_multiple_of(cfg.heads) {
            candle_core::bail!("{} heads do not divide {} channels", cfg.heads, cfg.dim);
        }
        Ok(Self {
            pe: Mlp::new(3, cfg.dim, cfg.dim, vb.pp("pe"))?,
            qkv: Dense::new(cfg.dim, 3 * cfg.dim, vb.pp("qkv"))?,
            out: Dense::new(cfg.dim, cfg.dim, vb.pp("out"))?,
            norm: Norm::new(cfg.norm, cfg.dim, vb.pp("norm"))?,
            mlp: ResidualMlp::new(cfg.dim, cfg.mlp_hidden, cfg.norm, vb.pp("mlp"))?,
            heads: cfg.heads,
        })
    }

    /// `x  #M by d` at `p  #M by 3` → `#M by d`.
    pub fn forward(&self, x: &Tensor, p: &Tensor) -> Result<Tensor> {
        let (m, d) = x.dims2()?;
        let dh = d / self.heads;
        let qkv = self
            .qkv
            .forward(&(x + self.pe.forward(p)?)?)?
            .reshape((m, 3, self.heads, dh))?
            .permute((1, 2, 0, 3))?;
        let (q, k, v) = (
            qkv.get(0)?.contiguous()?,
            qkv.get(1)?.contiguous()?,
            qkv.get(2)?.contiguous()?,
        );
        let scores = (q.matmul(&k.t()?)? / (dh as f64).sqrt())?;
        let attn = candle_nn::ops::softmax(&scores, 2)?.matmul(&v)?;
        let attn = attn.transpose(0, 1)?.reshape((m, d))?;
        let h = self.norm.forward(&(x + self.out.forward(&attn)?)?)?;
        self.mlp.forward(&h)
    }
}
