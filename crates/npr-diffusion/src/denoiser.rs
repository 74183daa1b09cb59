//! The permutation-equivariant noise predictor over a set of `K` tokens.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;
use npr_nets::layers::{Dense, Norm, NormKind};
use serde::{Deserialize, Serialize};

use crate::{DiffusionError, SetBlock, TimestepEmbedding};

/// Sizes of a [`SetDenoiser`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct DenoiserConfig {
    /// Token width `w`.
    pub width: usize,
    /// Transformer blocks.
    pub depth: usize,
    /// Attention heads (divide `width`).
    pub heads: usize,
    /// Hidden width of each block's MLP.
    pub mlp_hidden: usize,
    /// Sinusoidal features of the timestep (even).
    pub time_features: usize,
}

impl DenoiserConfig {
    /// SALAD's set transformer as the method notes describe it: width 512, 6 blocks, 4 heads,
    /// MLP ratio 2.
    pub fn paper() -> Self {
        Self {
            width: 512,
            depth: 6,
            heads: 4,
            mlp_hidden: 1024,
            time_features: 128,
        }
    }

    /// A size that trains on a 2-core CPU in minutes: width 64, 3 blocks, 4 heads, MLP 128
    /// (width 128 with 4 blocks took over 2 s per step of 32 latents of K = 100 on the shared
    /// 2-core machine).
    pub fn small() -> Self {
        Self {
            width: 64,
            depth: 3,
            heads: 4,
            mlp_hidden: 128,
            time_features: 32,
        }
    }

    /// Fails unless every size is positive, the heads divide the width and the timestep
    /// features are even.
    pub fn validate(&self, field: &'static str) -> crate::Result<()> {
        let ok = self.width > 0
            && self.depth > 0
            && self.mlp_hidden > 0
            && self.heads > 0
            && self.width.is_multiple_of(self.heads)
            && self.time_features >= 2
            && self.time_features.is_multiple_of(2);
        if ok {
            Ok(())
        } else {
            Err(DiffusionError::option(
                field,
                format!(
                    "{self:?}: sizes must be positive, heads must divide width and \
                     time_features must be even (DenoiserConfig::small() works)"
                ),
            ))
        }
    }
}

/// `ε̂(x_t, c, t)`: a transformer over the `K` tokens of each set, each token the noisy data row
/// `x_k` concatenated with its own conditioning row `c_k` (its keypoint, its anchor; nothing for
/// an unconditional model), embedded by one linear layer, run through [`SetBlock`]s modulated by
/// the [`TimestepEmbedding`], normalized and projected back to the data width.
///
/// No positional index or token order enters anywhere, so the network is permutation
/// equivariant: permuting the `(x_k, c_k)` pairs of a set permutes the predicted noise the same
/// way.
///
/// Shapes: `x  B by K by C`, `c  B by K by C_c`, `t  B` → `B by K by C`.
///
/// Checkpoint names: `input`, `time`, `blocks.<i>`, `norm`, `output`.
#[derive(Clone, Debug)]
pub struct SetDenoiser {
    input: Dense,
    time: TimestepEmbedding,
    blocks: Vec<SetBlock>,
    norm: Norm,
    output: Dense,
    data_dim: usize,
    cond_dim: usize,
}

impl SetDenoiser {
    /// A denoiser of `data_dim` channels per token conditioned on `cond_dim` channels per token
    /// (0: unconditional).
    pub fn new(
        config: DenoiserConfig,
        data_dim: usize,
        cond_dim: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        let w = config.width;
        let blocks = (0..config.depth)
            .map(|i| SetBlock::new(w, config.heads, config.mlp_hidden, vb.pp("blocks").pp(i)))
            .collect::<Result<_>>()?;
        Ok(Self {
            input: Dense::new(data_dim + cond_dim, w, vb.pp("input"))?,
            time: TimestepEmbedding::new(config.time_features, w, vb.pp("time"))?,
            blocks,
            norm: Norm::new(NormKind::Layer, w, vb.pp("norm"))?,
            output: Dense::new(w, data_dim, vb.pp("output"))?,
            data_dim,
            cond_dim,
        })
    }

    /// Channels of the data `C`.
    pub fn data_dim(&self) -> usize {
        self.data_dim
    }

    /// Channels of the conditioning `C_c`.
    pub fn cond_dim(&self) -> usize {
        self.cond_dim
    }

    /// `x  B by K by C`, `cond  B by K by C_c` (`None` when `C_c = 0`), `t  B` → `B by K by C`.
    pub fn forward(&self, x: &Tensor, cond: Option<&Tensor>, t: &[usize]) -> Result<Tensor> {
        let (b, _, c) = x.dims3()?;
        if c != self.data_dim || b != t.len() {
            candle_core::bail!(
                "denoiser input {:?} with {} timesteps; expected B by K by {} and B timesteps",
                x.dims(),
                t.len(),
                self.data_dim
            );
        }
        let tokens = match (cond, self.cond_dim) {
            (None, 0) => x.clone(),
            (Some(c), d) if c.dims3()?.2 == d && d > 0 => Tensor::cat(&[x, c], 2)?,
            (c, d) => candle_core::bail!(
                "denoiser conditioning {:?}; expected B by K by {d} ({})",
                c.map(|c| c.dims().to_vec()),
                if d == 0 { "none" } else { "one row per token" }
            ),
        };
        let time = self.time.forward(t, x.device())?;
        let mut h = self.input.forward(&tokens)?;
        for block in &self.blocks {
            h = block.forward(&h, &time)?;
        }
        self.output.forward(&self.norm.forward(&h)?)
    }
}

/// The conditioning rows of a batch: `parts` (each `B by K by 3`) then `anchors  K by 3`
/// repeated over the batch, concatenated along channels; `None` when there is nothing.
pub(crate) fn conditioning(
    parts: &[&Tensor],
    anchors: Option<&Tensor>,
    batch: usize,
) -> Result<Option<Tensor>> {
    let mut all: Vec<Tensor> = parts.iter().map(|t| (*t).clone()).collect();
    if let Some(a) = anchors {
        let (k, c) = a.dims2()?;
        all.push(a.unsqueeze(0)?.broadcast_as((batch, k, c))?.contiguous()?);
    }
    Ok(match all.len() {
        0 => None,
        1 => all.pop(),
        _ => Some(Tensor::cat(&all, 2)?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;
    use candle_nn::VarMap;
    use npr_nets::SeededInit;
    use proptest::prelude::*;

    const K: usize = 7;
    const C: usize = 4;

    fn tiny() -> DenoiserConfig {
        DenoiserConfig {
            width: 16,
            depth: 2,
            heads: 2,
            mlp_hidden: 24,
            time_features: 8,
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]

        /// Permuting the tokens (data and conditioning rows together) of each set permutes the
        /// predicted noise the same way, and the prediction depends on the token values.
        #[test]
        fn denoiser_is_permutation_equivariant(
            values in prop::collection::vec(-2.0f32..2.0, 2 * K * (C + 3)),
            perm in Just((0..K).collect::<Vec<usize>>()).prop_shuffle(),
            t in 0usize..1000,
        ) {
            let dev = Device::Cpu;
            let net = SetDenoiser::new(
                tiny(), C, 3, SeededInit::var_builder(&VarMap::new(), 3, &dev)
            ).unwrap();
            let rows: Vec<&[f32]> = values.chunks(C + 3).collect();
            let build = |order: &[usize]| {
                let mut x = Vec::new();
                let mut c = Vec::new();
                for set in 0..2 {
                    for &k in order {
                        let (a, b) = rows[set * K + k].split_at(C);
                        x.extend_from_slice(a);
                        c.extend_from_slice(b);
                    }
                }
                (
                    Tensor::from_vec(x, (2, K, C), &dev).unwrap(),
                    Tensor::from_vec(c, (2, K, 3), &dev).unwrap(),
                )
            };
            let identity: Vec<usize> = (0..K).collect();
            let (x, c) = build(&identity);
            let (xp, cp) = build(&perm);
            let y: Vec<Vec<Vec<f32>>> = net.forward(&x, Some(&c), &[t, 5]).unwrap().to_vec3().unwrap();
            let yp: Vec<Vec<Vec<f32>>> = net.forward(&xp, Some(&cp), &[t, 5]).unwrap().to_vec3().unwrap();
            prop_assert!(y[0][0] != y[0][1], "the output depends on the tokens");
            for set in 0..2 {
                for (j, &i) in perm.iter().enumerate() {
                    for (a, b) in y[set][i].iter().zip(&yp[set][j]) {
                        prop_assert!((a - b).abs() < 1e-4, "set {set} token {i}: {a} vs {b}");
                    }
                }
            }
        }
    }

    #[test]
    fn rejects_mismatched_inputs() {
        let dev = Device::Cpu;
        let net = SetDenoiser::new(
            tiny(),
            C,
            0,
            SeededInit::var_builder(&VarMap::new(), 0, &dev),
        )
        .unwrap();
        let x = Tensor::zeros((1, K, C), candle_core::DType::F32, &dev).unwrap();
        let c = Tensor::zeros((1, K, 3), candle_core::DType::F32, &dev).unwrap();
        assert_eq!(net.forward(&x, None, &[3]).unwrap().dims(), [1, K, C]);
        assert!(net.forward(&x, Some(&c), &[3]).is_err());
        assert!(net.forward(&x, None, &[3, 4]).is_err());
        assert!(DenoiserConfig { heads: 3, ..tiny() }.validate("d").is_err());
    }
}
