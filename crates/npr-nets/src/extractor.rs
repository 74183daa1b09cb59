//! The pose extractor g: posed-mesh tokens → [`PoseLatent`].

use candle_core::{Device, Module, Tensor};
use candle_nn::VarBuilder;
use npr_geom::DVec3;
use npr_geom::sampling::{KnnIndex, Neighbours, farthest_point_sampling};

use crate::layers::{
    Dense, FullAttention, FullAttentionConfig, Mlp, Neighbourhood, ResidualMlp,
    TransitionAttention, TransitionDown, VectorAttention, mean_neighbour_distance,
};
use crate::memo::LastResult;
use crate::{
    ExtractorConfig, ExtractorScales, FinalBlockKind, NetsConfig, NetsError, PoseLatent, Result,
    SamplingFrame, Tokens, TransitionKind, Variant,
};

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
    /// The keypoints' rest positions `#K by 3` when sampled at rest ([`SamplingFrame::Rest`]).
    anchors: Option<Tensor>,
    /// Neighbours within levels 0, 1, 2.
    within: [Neighbourhood; 3],
    /// Neighbours of level-1 points among level 0, and of level-2 among level 1.
    down: [Neighbourhood; 2],
    /// `#M` u32: the level-0 row each level-1 point was sampled from, and the level-1 row of
    /// each keypoint (the centres' own features for [`TransitionAttention`]).
    centres: [Tensor; 2],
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

/// The FPS levels of one input and their raw k-nearest neighbours (before any scaling): what
/// [`PoseExtractor::plan`] wraps and [`NetsConfig::with_length_scales_of`] measures.
#[derive(Clone, Debug)]
struct Levels {
    /// Level-0 rows as indices into the tokens.
    input: Vec<u32>,
    /// Positions of levels 0, 1, 2.
    points: [Vec<DVec3>; 3],
    /// Level-1 points as rows of level 0, and level-2 points as rows of level 1.
    centres: [Vec<u32>; 2],
    /// Neighbours within levels 0, 1, 2.
    within: [Neighbours; 3],
    /// Neighbours of level-1 points among level 0, and of level-2 among level 1.
    down: [Neighbours; 2],
}

impl Levels {
    /// The same rows and neighbours at other positions of the same tokens, `positions  #N by
    /// 3` (the posed positions of tokens sampled at rest).
    fn move_to(&mut self, positions: &[DVec3]) {
        let gather = |from: &[DVec3], rows: &[u32]| -> Vec<DVec3> {
            rows.iter().map(|&i| from[i as usize]).collect()
        };
        let p0 = gather(positions, &self.input);
        let p1 = gather(&p0, &self.centres[0]);
        let p2 = gather(&p1, &self.centres[1]);
        self.points = [p0, p1, p2];
    }

    fn sample(cfg: &ExtractorConfig, positions: &[DVec3], start: usize) -> Result<Self> {
        if positions.len() < cfg.keypoints {
            return Err(NetsError::TooFewPoints {
                what: "input tokens",
                needed: cfg.keypoints,
                got: positions.len(),
            });
        }
        // FPS of `n` points: their rows in `from` and their positions.
        let pick = |from: &[DVec3], n: usize, start: usize| -> Result<(Vec<u32>, Vec<DVec3>)> {
            let rows = farthest_point_sampling(from, n, start)?.indices;
            let points = rows.iter().map(|&i| from[i as usize]).collect();
            Ok((rows, points))
        };
        let (input, p0, start0) = match cfg.max_input_tokens {
            Some(m) if positions.len() > m => {
                let (rows, points) = pick(positions, m, start)?;
                (rows, points, 0)
            }
            _ => (
                (0..positions.len() as u32).collect(),
                positions.to_vec(),
                start,
            ),
        };
        let (c1, p1) = pick(&p0, cfg.mid_points.min(p0.len()), start0)?;
        // FPS puts its start first, so index 0 of level 1 is still the caller's start token.
        let (c2, p2) = pick(&p1, cfg.keypoints, 0)?;
        let knn = |index: &KnnIndex, queries: &[DVec3], k: usize| -> Result<Neighbours> {
            Ok(index.query(queries, k.min(index.len()))?)
        };
        let (i0, i1, i2) = (
            KnnIndex::new(&p0)?,
            KnnIndex::new(&p1)?,
            KnnIndex::new(&p2)?,
        );
        Ok(Self {
            input,
            within: [
                knn(&i0, &p0, cfg.k_input)?,
                knn(&i1, &p1, cfg.k_block)?,
                knn(&i2, &p2, cfg.k_block)?,
            ],
            down: [knn(&i0, &p1, cfg.k_down)?, knn(&i1, &p2, cfg.k_down)?],
            points: [p0, p1, p2],
            centres: [c1, c2],
        })
    }
}

impl NetsConfig {
    /// The same sizes with every length scale measured on the source template at rest:
    /// `rest  #T by 3` the rest positions of its tokens (face centroids for face tokens,
    /// vertices for vertex tokens; the same points are the applier's queries on the source).
    ///
    /// Each extractor scale is the mean non-zero neighbour distance of its neighbourhood in the
    /// rest plan (FPS from token 0); the applier's is that of the rest queries to their `k`
    /// nearest rest keypoints, rounded to 6 significant digits (so a configuration survives a
    /// JSON round trip exactly). Deterministic: the same template gives the same scales.
    pub fn with_length_scales_of(mut self, rest: &[DVec3]) -> Result<Self> {
        let e = &self.extractor;
        let levels = Levels::sample(e, rest, 0)?;
        let [w0, w1, w2] = &levels.within;
        let [d1, d2] = &levels.down;
        let scale = |n: &Neighbours| six_digits(mean_neighbour_distance(n));
        self.extractor.length_scales = ExtractorScales {
            input: scale(w0),
            mid: scale(w1),
            keypoints: scale(w2),
            down_mid: scale(d1),
            down_keypoints: scale(d2),
        };
        let keypoints = KnnIndex::new(&levels.points[2])?;
        self.applier.length_scale =
            scale(&keypoints.query(rest, self.applier.k.min(keypoints.len()))?);
        self.validate()?;
        Ok(self)
    }
}

/// A transition down of the configured [`TransitionKind`].
#[derive(Clone, Debug)]
enum Transition {
    Pooled(TransitionDown),
    /// Boxed: several times the size of the pooled one.
    Attention(Box<TransitionAttention>),
}

impl Transition {
    /// A transition of width `dim` in and out.
    fn new(dim: usize, config: &ExtractorConfig, vb: VarBuilder) -> candle_core::Result<Self> {
        Ok(match config.transition {
            TransitionKind::Pooled => Self::Pooled(TransitionDown::new(
                dim,
                dim,
                config.pooling,
                config.norm,
                vb,
            )?),
            TransitionKind::Attention => Self::Attention(Box::new(TransitionAttention::new(
                dim,
                dim,
                config.norm,
                vb,
            )?)),
        })
    }

    /// `x  #N by dim` at `p  #N by 3` → `#M by dim` at the centres `sampled  #M by 3`, which
    /// are the rows `centres  #M` of the #N, with neighbourhoods `nbrs` (#M into #N).
    fn forward(
        &self,
        x: &Tensor,
        p: &Tensor,
        sampled: &Tensor,
        centres: &Tensor,
        nbrs: &Neighbourhood,
    ) -> candle_core::Result<Tensor> {
        match self {
            Self::Pooled(t) => t.forward(x, p, sampled, nbrs),
            Self::Attention(t) => t.forward(x, p, sampled, centres, nbrs),
        }
    }
}

/// One block over the keypoints, of the configured [`FinalBlockKind`].
#[derive(Clone, Debug)]
enum FinalBlock {
    DotProduct(FullAttention),
    /// Vector attention over all keypoints, then a residual MLP. `complete` (every keypoint to
    /// all K) depends only on K and the keypoint length scale, so it is built once with the
    /// block, not per input.
    Vector {
        attn: VectorAttention,
        mlp: ResidualMlp,
        complete: Neighbourhood,
    },
}

impl FinalBlock {
    /// `x  #K by D` at `p  #K by 3` → `#K by D`.
    fn forward(&self, x: &Tensor, p: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            Self::DotProduct(block) => block.forward(x, p),
            Self::Vector {
                attn,
                mlp,
                complete,
            } => mlp.forward(&attn.forward(x, p, complete)?),
        }
    }
}

/// `mlp(x)`, or `x` without one.
fn maybe(mlp: &Option<ResidualMlp>, x: Tensor) -> candle_core::Result<Tensor> {
    match mlp {
        Some(mlp) => mlp.forward(&x),
        None => Ok(x),
    }
}

/// `x` (positive) rounded to 6 significant digits: `m / 10^k` with integer `m` and exact
/// `10^k` is the double nearest that decimal, which JSON writes and reads back exactly (JSON
/// readers that are not correctly rounding, serde_json's default among them, can move a
/// 17-digit value by one ulp, and a resumed run must compare equal configurations).
fn six_digits(x: f64) -> f64 {
    let k = 5 - x.log10().floor() as i32;
    if k >= 0 {
        let e = 10f64.powi(k);
        (x * e).round() / e
    } else {
        let e = 10f64.powi(-k);
        (x / e).round() * e
    }
}

/// The pose extractor g (see the crate documentation for the stack).
///
/// Checkpoint names (under the builder's prefix): `embed`, `block0`, `down1`, `mlp1`, `block1`,
/// `lift`, `post1` (with `mlp_after_blocks`), `down2`, `mlp2`, `block2`, `post2` (with
/// `mlp_after_blocks`), `full{i}`, `global`. The transitions `down1`, `down2` hold a
/// [`TransitionDown`] or a [`TransitionAttention`] ([`TransitionKind`]); `full{i}` a
/// [`FullAttention`], or for [`FinalBlockKind::Vector`] `full{i}.attn` (a [`VectorAttention`])
/// and `full{i}.mlp` (a [`ResidualMlp`] D → 2D → D).
#[derive(Clone, Debug)]
pub struct PoseExtractor {
    variant: Variant,
    config: ExtractorConfig,
    device: Device,
    embed: Dense,
    block0: VectorAttention,
    down1: Transition,
    mlp1: ResidualMlp,
    block1: VectorAttention,
    lift: Dense,
    post1: Option<ResidualMlp>,
    down2: Transition,
    mlp2: ResidualMlp,
    block2: VectorAttention,
    post2: Option<ResidualMlp>,
    full: Vec<FinalBlock>,
    global: Mlp,
    /// The levels of the last rest positions sampled (every pose of a source shares them).
    rest_levels: LastResult<(Vec<DVec3>, usize), Levels>,
}

impl PoseExtractor {
    /// Builds the layers of g reading `variant`'s tokens; `config` must be valid
    /// ([`crate::NetsConfig::validate`]).
    pub fn new(variant: Variant, config: ExtractorConfig, vb: VarBuilder) -> Result<Self> {
        let (w0, d, norm) = (config.token_width, config.latent_dim, config.norm);
        let full_cfg = FullAttentionConfig {
            dim: d,
            heads: config.heads,
            mlp_hidden: 2 * d,
            norm,
        };
        let final_block = |vb: VarBuilder| -> candle_core::Result<FinalBlock> {
            Ok(match config.final_blocks {
                FinalBlockKind::DotProduct => {
                    FinalBlock::DotProduct(FullAttention::new(full_cfg, vb)?)
                }
                FinalBlockKind::Vector => FinalBlock::Vector {
                    attn: VectorAttention::new(d, norm, vb.pp("attn"))?,
                    mlp: ResidualMlp::new(d, 2 * d, norm, vb.pp("mlp"))?,
                    // Every plan has exactly K keypoints (`Levels::sample`).
                    complete: Neighbourhood::complete(
                        config.keypoints,
                        config.length_scales.keypoints,
                        vb.device(),
                    )?,
                },
            })
        };
        let post = |name: &str| -> candle_core::Result<Option<ResidualMlp>> {
            config
                .mlp_after_blocks
                .then(|| ResidualMlp::new(d, 2 * d, norm, vb.pp(name)))
                .transpose()
        };
        Ok(Self {
            variant,
            config,
            device: vb.device().clone(),
            embed: Dense::new(variant.token_channels(), w0, vb.pp("embed"))?,
            block0: VectorAttention::new(w0, norm, vb.pp("block0"))?,
            down1: Transition::new(w0, &config, vb.pp("down1"))?,
            mlp1: ResidualMlp::new(w0, 2 * w0, norm, vb.pp("mlp1"))?,
            block1: VectorAttention::new(w0, norm, vb.pp("block1"))?,
            lift: Dense::new(w0, d, vb.pp("lift"))?,
            post1: post("post1")?,
            down2: Transition::new(d, &config, vb.pp("down2"))?,
            mlp2: ResidualMlp::new(d, 2 * d, norm, vb.pp("mlp2"))?,
            block2: VectorAttention::new(d, norm, vb.pp("block2"))?,
            post2: post("post2")?,
            full: (0..config.full_attention_blocks)
                .map(|i| final_block(vb.pp(format!("full{i}"))))
                .collect::<candle_core::Result<_>>()?,
            global: Mlp::new(d, d, d, vb.pp("global"))?,
            rest_levels: LastResult::default(),
        })
    }

    /// The sizes.
    pub fn config(&self) -> &ExtractorConfig {
        &self.config
    }

    /// The variant whose tokens g reads.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// Samples and finds neighbours for `tokens`, every FPS starting at token `start`, on their
    /// posed positions or, for [`SamplingFrame::Rest`], on their rest positions
    /// ([`Tokens::with_rest`]); offsets are divided by the configured
    /// [`crate::ExtractorScales`].
    pub fn plan(&self, tokens: &Tokens, start: usize) -> Result<ExtractorPlan> {
        let cfg = &self.config;
        let positions = tokens.positions();
        let (levels, anchors) = match cfg.sampling {
            SamplingFrame::Posed => (Levels::sample(cfg, positions, start)?, None),
            SamplingFrame::Rest => {
                let rest = tokens.rest().ok_or(NetsError::MissingRest)?;
                let mut levels = self
                    .rest_levels
                    .get_or_try((rest.to_vec(), start), |(rest, start)| {
                        Levels::sample(cfg, rest, *start)
                    })?;
                let anchors = positions_tensor(&levels.points[2], &self.device)?;
                levels.move_to(positions);
                (levels, Some(anchors))
            }
        };
        let s = &cfg.length_scales;
        let dev = &self.device;
        let wrap = |n: &Neighbours, scale: f64| -> Result<Neighbourhood> {
            Ok(Neighbourhood::from_knn(n, scale, dev)?)
        };
        let [w0, w1, w2] = &levels.within;
        let [d1, d2] = &levels.down;
        let [p0, p1, p2] = &levels.points;
        let rows = |r: &[u32]| Tensor::from_slice(r, r.len(), dev);
        let [c1, c2] = &levels.centres;
        Ok(ExtractorPlan {
            tokens: positions.len(),
            positions: [
                positions_tensor(p0, dev)?,
                positions_tensor(p1, dev)?,
                positions_tensor(p2, dev)?,
            ],
            within: [wrap(w0, s.input)?, wrap(w1, s.mid)?, wrap(w2, s.keypoints)?],
            down: [wrap(d1, s.down_mid)?, wrap(d2, s.down_keypoints)?],
            centres: [rows(c1)?, rows(c2)?],
            keypoints: levels.points[2].clone(),
            anchors,
            input: levels.input,
        })
    }

    /// Encodes `tokens` sampled by `plan` (made from the same tokens' positions).
    pub fn forward(&self, tokens: &Tokens, plan: &ExtractorPlan) -> Result<PoseLatent> {
        if tokens.variant() != self.variant {
            return Err(NetsError::Tokens(format!(
                "the extractor reads {} tokens, got {} tokens",
                self.variant,
                tokens.variant()
            )));
        }
        if tokens.len() != plan.tokens {
            return Err(NetsError::Tokens(format!(
                "the plan was made for {} tokens, got {}",
                plan.tokens,
                tokens.len()
            )));
        }
        let c = self.variant.token_channels();
        let rows: Vec<f32> = plan
            .input
            .iter()
            .flat_map(|&i| &tokens.features()[i as usize * c..(i as usize + 1) * c])
            .copied()
            .collect();
        let x = Tensor::from_vec(rows, (plan.input.len(), c), &self.device)?;
        let [p0, p1, p2] = &plan.positions;
        let [n0, n1, n2] = &plan.within;
        let [c1, c2] = &plan.centres;
        let x = self.embed.forward(&x)?;
        let x = self.block0.forward(&x, p0, n0)?;
        let x = self.down1.forward(&x, p0, p1, c1, &plan.down[0])?;
        let x = self.block1.forward(&self.mlp1.forward(&x)?, p1, n1)?;
        let x = maybe(&self.post1, self.lift.forward(&x)?)?;
        let x = self.down2.forward(&x, p1, p2, c2, &plan.down[1])?;
        let x = self.block2.forward(&self.mlp2.forward(&x)?, p2, n2)?;
        let mut x = maybe(&self.post2, x)?;
        for block in &self.full {
            x = block.forward(&x, p2)?;
        }
        let global = self.global_code(&x)?;
        PoseLatent::new(p2.clone(), x, global, self.config.latent_dim)?
            .with_anchors_of(plan.anchors.as_ref())
    }

    /// [`PoseExtractor::plan`] then [`PoseExtractor::forward`].
    pub fn extract(&self, tokens: &Tokens, start: usize) -> Result<PoseLatent> {
        self.forward(tokens, &self.plan(tokens, start)?)
    }

    /// The global code `z = MLP(max over keypoints of features)`: `#K by D` → `D`.
    pub fn global_code(&self, features: &Tensor) -> Result<Tensor> {
        Ok(self.global.forward(&features.max_keepdim(0)?)?.squeeze(0)?)
    }
}

/// `P  #N by 3` as an f32 tensor (the networks' precision; positions are f64 everywhere else).
pub fn positions_tensor(p: &[DVec3], device: &Device) -> candle_core::Result<Tensor> {
    let flat: Vec<f32> = p
        .iter()
        .flat_map(|v| v.to_array().map(|c| c as f32))
        .collect();
    Tensor::from_vec(flat, (p.len(), 3), device)
}
