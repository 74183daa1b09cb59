//! One transformer block of the set denoisers, modulated by the timestep.

use candle_core::{D, Module, Result, Tensor};
use candle_nn::VarBuilder;
use npr_nets::layers::{Dense, Mlp, Norm, NormKind};

/// Pre-norm multi-head self-attention among the `K` tokens of each set, then an MLP, both with
/// their input normalization scaled and shifted by the timestep embedding (adaptive LayerNorm,
/// as in DiT):
/// `a = LN(x)(1 + s₁) + b₁`, `x' = x + out(MHA(a))`, `y = x' + MLP(LN(x')(1 + s₂) + b₂)`, with
/// `[s₁, b₁, s₂, b₂] = W relu(e_t)`. No positional index enters, so permuting the tokens of a set
/// permutes the output the same way.
///
/// Shapes: `x  B by K by w`, `e_t  B by w` → `B by K by w`.
///
/// Checkpoint names: `norm1`, `qkv` (w → 3w), `out`, `norm2`, `mlp` (w → hidden → w),
/// `modulation` (w → 4w).
#[derive(Clone, Debug)]
pub struct SetBlock {
    norm1: Norm,
    qkv: Dense,
    out: Dense,
    norm2: Norm,
    mlp: Mlp,
    modulation: Dense,
    heads: usize,
}

impl SetBlock {
    /// A block of width `width` with `heads` heads (dividing `width`) and an MLP of `hidden`.
    pub fn new(width: usize, heads: usize, hidden: usize, vb: VarBuilder) -> Result<Self> {
        if heads == 0 || !width.is_multiple_of(heads) {
            candle_core::bail!("{heads} heads do not divide a width of {width}");
        }
        Ok(Self {
            norm1: Norm::new(NormKind::Layer, width, vb.pp("norm1"))?,
            qkv: Dense::new(width, 3 * width, vb.pp("qkv"))?,
            out: Dense::new(width, width, vb.pp("out"))?,
            norm2: Norm::new(NormKind::Layer, width, vb.pp("norm2"))?,
            mlp: Mlp::new(width, hidden, width, vb.pp("mlp"))?,
            modulation: Dense::new(width, 4 * width, vb.pp("modulation"))?,
            heads,
        })
    }

    /// `x  B by K by w`, `time  B by w` → `B by K by w`.
    pub fn forward(&self, x: &Tensor, time: &Tensor) -> Result<Tensor> {
        let (b, k, w) = x.dims3()?;
        let dh = w / self.heads;
        let m = self.modulation.forward(&time.relu()?)?.unsqueeze(1)?;
        let part = |i: usize| m.narrow(2, i * w, w);
        let modulate = |h: Tensor, scale: Tensor, shift: Tensor| -> Result<Tensor> {
            h.broadcast_mul(&(scale + 1.0)?)?.broadcast_add(&shift)
        };
        let a = modulate(self.norm1.forward(x)?, part(0)?, part(1)?)?;
        let qkv = self
            .qkv
            .forward(&a)?
            .reshape((b, k, 3, self.heads, dh))?
            .permute((2, 0, 3, 1, 4))?;
        let (q, kk, v) = (
            qkv.get(0)?.contiguous()?,
            qkv.get(1)?.contiguous()?,
            qkv.get(2)?.contiguous()?,
        );
        let scores = (q.matmul(&kk.t()?.contiguous()?)? / (dh as f64).sqrt())?;
        let attn = candle_nn::ops::softmax(&scores, D::Minus1)?.matmul(&v)?;
        let attn = attn.transpose(1, 2)?.reshape((b, k, w))?;
        let x = (x + self.out.forward(&attn)?)?;
        let h = modulate(self.norm2.forward(&x)?, part(2)?, part(3)?)?;
        x + self.mlp.forward(&h)?
    }
}
