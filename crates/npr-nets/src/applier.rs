//! The pose appliers h: ([`PoseLatent`], target template) → per-face Jacobians or vertices.

use candle_core::{Device, Module, Tensor, Var};
use candle_nn::VarBuilder;
use npr_geom::DVec3;
use npr_geom::sampling::KnnIndex;

use crate::extractor::positions_tensor;
use crate::layers::{
    CrossAttention, CrossAttentionInput, Dense, Neighbourhood, polar_jacobians, relu,
};
use crate::memo::LastResult;
use crate::{ApplierConfig, JacobianForm, NetsError, PoseLatent, Result, Variant};

/// Queries decoded together by [`PoseApplier::forward`]: at the small configuration's width a
/// block's largest tensors (`#Q·(k+1) by 64` f32) are about 4 MB. Measured on h of the small
/// configuration over 84,872 torus faces (`cargo bench -p npr-nets --bench nets --
/// applier_large`): 256 → 776 ms, 512 → 762, 1024 → 595, 2048 → 665, 4096 → 678, one block →
/// about 2 s.
pub const QUERY_BLOCK: usize = 1024;

/// The gradient of a scalar with respect to a [`PoseLatent`]'s parts, from
/// [`PoseApplier::latent_gradient`]: `features  #K by D`, `anchors  #K by 3`, `global  D`.
#[derive(Clone, Debug)]
pub struct LatentGradient {
    /// With respect to the features.
    pub features: Tensor,
    /// With respect to the anchors (the keypoints, unless the latent sets them apart).
    pub anchors: Tensor,
    /// With respect to the global code.
    pub global: Tensor,
}

/// One residual block of the head: `h ← h + fc2(ReLU(fc1(ReLU(h)) + proj(a)))`.
#[derive(Clone, Debug)]
struct HeadBlock {
    fc1: Dense,
    fc2: Dense,
    proj: Dense,
}

/// The pose applier h.
///
/// Queries are points of the TARGET template at rest (face centroids for
/// [`Variant::Jacobian`], vertices for [`Variant::Vertex`]); each attends to its
/// k nearest keypoints (by their anchors, [`PoseLatent::anchors`]: the posed keypoints
/// themselves unless the extractor samples at rest) plus the global token ([`CrossAttention`]), then a residual head
/// `Linear(width → head) · blocks · ReLU · Linear(head → out)` decodes it, its last layer
/// zero-initialized. The zero output is read as "no deformation": the Jacobian variant returns
/// `I + out` (the identity Jacobian solves to the template itself, since the solve discards the
/// normal component) or, with [`JacobianForm::Polar`], the rotation-times-stretch of
/// [`polar_jacobians`] (also `I` at zero), and the vertex variant `q + out`, so training starts
/// from the template.
///
/// Checkpoint names: `attn`, `input`, `block{i}.{fc1,fc2,proj}`, `out`.
#[derive(Clone, Debug)]
pub struct PoseApplier {
    variant: Variant,
    config: ApplierConfig,
    device: Device,
    attn: CrossAttention,
    input: Dense,
    blocks: Vec<HeadBlock>,
    out: Dense,
    /// The neighbourhood of the last (anchors, queries) decoded: with keypoints sampled at rest
    /// every pose of a source has the same anchors, and training decodes on one template.
    nearest: LastResult<(Vec<DVec3>, Vec<DVec3>), Neighbourhood>,
}

impl PoseApplier {
    /// Builds the layers of h writing `variant`'s outputs; `config` must be valid
    /// ([`crate::NetsConfig::validate`]).
    pub fn new(variant: Variant, config: ApplierConfig, vb: VarBuilder) -> Result<Self> {
        let (a, h) = (config.width, config.head_width);
        Ok(Self {
            variant,
            config,
            device: vb.device().clone(),
            attn: CrossAttention::new(config.latent_dim, a, vb.pp("attn"))?,
            input: Dense::new(a, h, vb.pp("input"))?,
            blocks: (0..config.head_blocks)
                .map(|i| {
                    let vb = vb.pp(format!("block{i}"));
                    Ok(HeadBlock {
                        fc1: Dense::new(h, h, vb.pp("fc1"))?,
                        fc2: Dense::new(h, h, vb.pp("fc2"))?,
                        proj: Dense::new(a, h, vb.pp("proj"))?,
                    })
                })
                .collect::<candle_core::Result<_>>()?,
            out: Dense::zeroed(h, variant.output_channels(), vb.pp("out"))?,
            nearest: LastResult::default(),
        })
    }

    /// The sizes.
    pub fn config(&self) -> &ApplierConfig {
        &self.config
    }

    /// The variant whose outputs h writes.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// Applies `latent` at `queries  #Q by 3` → `J  #Q by 3 by 3` (row-major, npr-geom's layout)
    /// or `V  #Q by 3`, differentiable in the latent and the parameters.
    ///
    /// Queries are decoded in blocks of [`QUERY_BLOCK`] (h is a local field, so a block's
    /// output does not depend on the others): the blocks' intermediate tensors stay
    /// cache-sized on large targets.
    pub fn forward(&self, latent: &PoseLatent, queries: &[DVec3]) -> Result<Tensor> {
        self.decode(latent, queries, false)
    }

    /// [`PoseApplier::forward`] for inference: the same values, detached from the graph block
    /// by block, so a block's intermediate tensors are freed as soon as it is decoded (peak
    /// memory of one block instead of the whole target).
    pub fn infer(&self, latent: &PoseLatent, queries: &[DVec3]) -> Result<Tensor> {
        self.decode(latent, queries, true)
    }

    /// The gradient of `⟨h(latent, queries), upstream⟩` with respect to the latent's features,
    /// anchors and global code (`upstream` shaped like [`PoseApplier::forward`]'s output), by
    /// recomputing each block of [`QUERY_BLOCK`] queries with its graph and backpropagating it
    /// alone: the peak memory is one block's graph instead of the whole target's, which on large
    /// targets is what makes gradients through h affordable (an 84,638-face decode holds
    /// gigabytes of intermediate tensors until its backward pass). The parameters of h get no
    /// gradient. With `forward`'s output `O` and a loss `L(O)`, passing `upstream = ∂L/∂O`
    /// (from `L` of a leaf holding [`PoseApplier::infer`]'s values) gives the latent's part of
    /// `∂L/∂latent`: the chain rule split at `O`.
    pub fn latent_gradient(
        &self,
        latent: &PoseLatent,
        queries: &[DVec3],
        upstream: &Tensor,
    ) -> Result<LatentGradient> {
        let expected = match self.variant {
            Variant::Jacobian => vec![queries.len(), 3, 3],
            Variant::Vertex => vec![queries.len(), 3],
        };
        if upstream.dims() != expected.as_slice() {
            return Err(NetsError::UpstreamShape {
                got: upstream.dims().to_vec(),
                expected,
            });
        }
        let (features, anchors, global) = (
            Var::from_tensor(&latent.features().detach())?,
            Var::from_tensor(&latent.anchors().detach())?,
            Var::from_tensor(&latent.global().detach())?,
        );
        let leaf = PoseLatent::new(
            anchors.as_tensor().clone(),
            features.as_tensor().clone(),
            global.as_tensor().clone(),
            self.config.latent_dim,
        )?;
        let mut sum = LatentGradient {
            features: features.zeros_like()?,
            anchors: anchors.zeros_like()?,
            global: global.zeros_like()?,
        };
        self.for_each_block(&leaf, queries, |rows, out| {
            let grads = (out * upstream.narrow(0, rows.start, rows.len())?)?
                .sum_all()?
                .backward()?;
            for (total, var) in [
                (&mut sum.features, &features),
                (&mut sum.anchors, &anchors),
                (&mut sum.global, &global),
            ] {
                if let Some(g) = grads.get(var.as_tensor()) {
                    *total = (&*total + g)?;
                }
            }
            Ok(())
        })?;
        Ok(sum)
    }

    fn decode(&self, latent: &PoseLatent, queries: &[DVec3], detach: bool) -> Result<Tensor> {
        let mut parts = Vec::with_capacity(queries.len().div_ceil(QUERY_BLOCK));
        self.for_each_block(latent, queries, |_, out| {
            parts.push(if detach { out.detach() } else { out });
            Ok(())
        })?;
        // `cat` of one block is that block.
        Ok(Tensor::cat(&parts, 0)?)
    }

    /// Decodes `queries` block by block, handing each block's rows and output to `each`.
    fn for_each_block(
        &self,
        latent: &PoseLatent,
        queries: &[DVec3],
        mut each: impl FnMut(std::ops::Range<usize>, Tensor) -> Result<()>,
    ) -> Result<()> {
        if latent.features().dim(1)? != self.config.latent_dim {
            return Err(NetsError::LatentShape {
                keypoints: latent.keypoints().dims().to_vec(),
                features: latent.features().dims().to_vec(),
                global: latent.global().dims().to_vec(),
                dim: self.config.latent_dim,
            });
        }
        if queries.is_empty() {
            return Err(NetsError::TooFewPoints {
                what: "applier queries",
                needed: 1,
                got: 0,
            });
        }
        let nearest = self.nearest.get_or_try(
            (latent.anchor_positions()?, queries.to_vec()),
            |(anchors, queries)| -> Result<Neighbourhood> {
                let index = KnnIndex::new(anchors)?;
                Ok(Neighbourhood::from_knn(
                    &index.query(queries, self.config.k.min(index.len()))?,
                    self.config.length_scale,
                    &self.device,
                )?)
            },
        )?;
        for i in 0..queries.len().div_ceil(QUERY_BLOCK) {
            let rows = i * QUERY_BLOCK..((i + 1) * QUERY_BLOCK).min(queries.len());
            let block_nearest = nearest.rows(rows.clone())?;
            let out = self.decode_block(latent, &queries[rows.clone()], &block_nearest)?;
            each(rows, out)?;
        }
        Ok(())
    }

    /// One block of queries and their keypoint neighbourhood.
    fn decode_block(
        &self,
        latent: &PoseLatent,
        queries: &[DVec3],
        nearest: &Neighbourhood,
    ) -> Result<Tensor> {
        let q = positions_tensor(queries, &self.device)?;
        let a = self.attn.forward(CrossAttentionInput {
            features: latent.features(),
            keypoints: latent.anchors(),
            global: latent.global(),
            queries: &q,
            nearest,
        })?;
        let mut h = self.input.forward(&a)?;
        for b in &self.blocks {
            let inner = b.fc1.forward(&relu(&h)?)?.add(&b.proj.forward(&a)?)?;
            h = (h + b.fc2.forward(&relu(&inner)?)?)?;
        }
        let out = self.out.forward(&relu(&h)?)?;
        Ok(match self.variant {
            Variant::Jacobian => match self.config.jacobian {
                JacobianForm::Free => {
                    let eye = Tensor::eye(3, out.dtype(), &self.device)?.reshape((1, 9))?;
                    out.broadcast_add(&eye)?.reshape((queries.len(), 3, 3))?
                }
                JacobianForm::Polar => polar_jacobians(&out)?,
            },
            Variant::Vertex => (out + q)?,
        })
    }
}
