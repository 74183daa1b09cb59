//! The pose extractor g: posed-mesh tokens → [`PoseLatent`].

use candle_core::{Device, Module, Tensor};
use candle_nn::VarBuilder;
use npr_geom::DVec3;
use npr_geom::sampling::{KnnIndex, farthest_point_sampling};

use crate::layers::{
    Dense, FullAttention, FullAttentionConfig, Mlp, Neighbourhood, ResidualMlp, TransitionDown,
    VectorAttention,
};
use crate::{ExtractorConfig, NetsError, PoseLatent, Result, Tokens};

/// The sampling and neighbourhoods of one input, computed outside autograd with npr-geom.
///
/// Levels: `0` the input tokens (all, or an FPS subsample of `max_input_tokens`), `1` the FPS
/// subset of `mid_points`, `2` the FPS subset of `K` keypoints. Every FPS starts at the same
/// physical token (the caller's `start`), so the plan of a permuted input picks the same points.
#[derive(Clone, Debug)]
pub struct ExtractorPlan {
    tokens: usize,
    /// Level-0 rows as indices into the tokens.
    input: Vec<u32>,
    positions: [Tensor; 3],
    keypoints: Vec<DVec3>,
    /// Neighbours within levels 0, 1, 2.
    within: [Neighbourhood; 3],
    /// Neighbours of level-1 points among level 0, and of level-2 among level 1.
    down: [Neighbourhood; 2],
}

impl ExtractorPlan {
    /// Level-0 token count (after subsampling).
    pub fn input_count(&self) -> usize {
        self.input.len()
    }

    /// The keypoint positions `#K by 3` the latent will carry.
    pub fn keypoints(&self) -> &[DVec3] {
        &self.keypoints
    }
}

/// The pose extractor g (see the crate documentation for the stack).
///
/// Checkpoint names (under the builder's prefix): `embed`, `block0`, `down1`, `mlp1`, `block1`,
/// `lift`, `down2`, `mlp2`, `block2`, `full{i}`, `global`.
#[derive(Clone, Debug)]
pub struct PoseExtractor {
    config: ExtractorConfig,
    device: Device,
    embed: Dense,
    block0: VectorAttention,
    down1: TransitionDown,
    mlp1: ResidualMlp,
    block1: VectorAttention,
    lift: Dense,
    down2: TransitionDown,
    mlp2: ResidualMlp,
    block2: VectorAttention,
    full: Vec<FullAttention>,
    global: Mlp,
}

impl PoseExtractor {
    /// Builds the layers; `config` must be valid ([`crate::NetsConfig::validate`]).
    pub fn new(config: ExtractorConfig, vb: VarBuilder) -> Result<Self> {
        let (w0, d, norm) = (config.token_width, config.latent_dim, config.norm);
        let full_cfg = FullAttentionConfig {
            dim: d,
            heads: config.heads,
            mlp_hidden: 2 * d,
            norm,
        };
        Ok(Self {
            config,
            device: vb.device().clone(),
            embed: Dense::new(config.tokens.channels(), w0, vb.pp("embed"))?,
            block0: VectorAttention::new(w0, norm, vb.pp("block0"))?,
            down1: TransitionDown::new(w0, w0, config.pooling, norm, vb.pp("down1"))?,
            mlp1: ResidualMlp::new(w0, 2 * w0, norm, vb.pp("mlp1"))?,
            block1: VectorAttention::new(w0, norm, vb.pp("block1"))?,
            lift: Dense::new(w0, d, vb.pp("lift"))?,
            down2: TransitionDown::new(d, d, config.pooling, norm, vb.pp("down2"))?,
            mlp2: ResidualMlp::new(d, 2 * d, norm, vb.pp("mlp2"))?,
            block2: VectorAttention::new(d, norm, vb.pp("block2"))?,
            full: (0..config.full_attention_blocks)
                .map(|i| FullAttention::new(full_cfg, vb.pp(format!("full{i}"))))
                .collect::<candle_core::Result<_>>()?,
            global: Mlp::new(d, d, d, vb.pp("global"))?,
        })
    }

    /// The sizes.
    pub fn config(&self) -> &ExtractorConfig {
        &self.config
    }

    /// Samples and finds neighbours for tokens at `positions`, every FPS starting at token
    /// `start`.
    pub fn plan(&self, positions: &[DVec3], start: usize) -> Result<ExtractorPlan> {
        let cfg = &self.config;
        if positions.len() < cfg.keypoints {
            return Err(NetsError::TooFewPoints {
                what: "input tokens",
                needed: cfg.keypoints,
                got: positions.len(),
            });
        }
        let (input, p0, start0) = match cfg.max_input_tokens {
            Some(m) if positions.len() > m => {
                let s = farthest_point_sampling(positions, m, start)?.indices;
                let p = s.iter().map(|&i| positions[i as usize]).collect();
                (s, p, 0)
            }
            _ => (
                (0..positions.len() as u32).collect(),
                positions.to_vec(),
                start,
            ),
        };
        let pick = |from: &[DVec3], n: usize, start: usize| -> Result<Vec<DVec3>> {
            Ok(farthest_point_sampling(from, n, start)?
                .indices
                .iter()
                .map(|&i| from[i as usize])
                .collect())
        };
        let p1 = pick(&p0, cfg.mid_points.min(p0.len()), start0)?;
        // FPS puts its start first, so index 0 of level 1 is still the caller's start token.
        let p2 = pick(&p1, cfg.keypoints, 0)?;
        let dev = &self.device;
        let knn = |index: &KnnIndex, queries: &[DVec3], k: usize| -> Result<Neighbourhood> {
            let n = index.query(queries, k.min(index.len()))?;
            Ok(Neighbourhood::from_knn(&n, dev)?)
        };
        let (i0, i1, i2) = (
            KnnIndex::new(&p0)?,
            KnnIndex::new(&p1)?,
            KnnIndex::new(&p2)?,
        );
        Ok(ExtractorPlan {
            tokens: positions.len(),
            input,
            positions: [
                positions_tensor(&p0, dev)?,
                positions_tensor(&p1, dev)?,
                positions_tensor(&p2, dev)?,
            ],
            within: [
                knn(&i0, &p0, cfg.k_input)?,
                knn(&i1, &p1, cfg.k_block)?,
                knn(&i2, &p2, cfg.k_block)?,
            ],
            down: [knn(&i0, &p1, cfg.k_down)?, knn(&i1, &p2, cfg.k_down)?],
            keypoints: p2,
        })
    }

    /// Encodes `tokens` sampled by `plan` (made from the same tokens' positions).
    pub fn forward(&self, tokens: &Tokens, plan: &ExtractorPlan) -> Result<PoseLatent> {
        if tokens.kind() != self.config.tokens {
            return Err(NetsError::Tokens(format!(
                "the extractor reads {:?} tokens, got {:?} tokens",
                self.config.tokens,
                tokens.kind()
            )));
        }
        if tokens.len() != plan.tokens {
            return Err(NetsError::Tokens(format!(
                "the plan was made for {} tokens, got {}",
                plan.tokens,
                tokens.len()
            )));
        }
        let c = tokens.kind().channels();
        let rows: Vec<f32> = plan
            .input
            .iter()
            .flat_map(|&i| &tokens.features()[i as usize * c..(i as usize + 1) * c])
            .copied()
            .collect();
        let x = Tensor::from_vec(rows, (plan.input.len(), c), &self.device)?;
        let [p0, p1, p2] = &plan.positions;
        let [n0, n1, n2] = &plan.within;
        let x = self.embed.forward(&x)?;
        let x = self.block0.forward(&x, p0, n0)?;
        let x = self.down1.forward(&x, p0, p1, &plan.down[0])?;
        let x = self.block1.forward(&self.mlp1.forward(&x)?, p1, n1)?;
        let x = self
            .down2
            .forward(&self.lift.forward(&x)?, p1, p2, &plan.down[1])?;
        let mut x = self.block2.forward(&self.mlp2.forward(&x)?, p2, n2)?;
        for block in &self.full {
            x = block.forward(&x, p2)?;
        }
        let global = self.global_code(&x)?;
        PoseLatent::new(p2.clone(), x, global, self.config.latent_dim)
    }

    /// [`PoseExtractor::plan`] then [`PoseExtractor::forward`].
    pub fn extract(&self, tokens: &Tokens, start: usize) -> Result<PoseLatent> {
        self.forward(tokens, &self.plan(tokens.positions(), start)?)
    }

    /// The global code `z = MLP(max over keypoints of features)`: `#K by D` → `D`.
    pub fn global_code(&self, features: &Tensor) -> Result<Tensor> {
        Ok(self.global.forward(&features.max_keepdim(0)?)?.squeeze(0)?)
    }
}

/// `P  #N by 3` as an f32 tensor.
pub(crate) fn positions_tensor(p: &[DVec3], device: &Device) -> candle_core::Result<Tensor> {
    let flat: Vec<f32> = p
        .iter()
        .flat_map(|v| v.to_array().map(|c| c as f32))
        .collect();
    Tensor::from_vec(flat, (p.len(), 3), device)
}
