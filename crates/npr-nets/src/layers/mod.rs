//! Point Transformer building blocks, candle-nn style: each layer is built from a `VarBuilder`
//! (its `vb.pp(…)` names are the checkpoint layout) and runs on explicit neighbour indices
//! computed outside autograd by npr-geom ([`Neighbourhood`]).
//!
//! CPU cost notes (measured, docs/benchmarks.md "Fused layers"): on f32 CPU tensors the hot
//! layers are single candle custom ops with hand-written backward passes ([`Dense`] with its
//! bias and an optional ReLU, LayerNorm in [`Norm`], [`relu`], the vector attention's relation
//! [`neighbour_relation`] and its softmax-weighted sum [`neighbour_attention`]), sharing the
//! kernels of `host.rs`; each skips the gradients of arguments that depend on no variable and
//! gives results that do not depend on the thread count. Other devices and dtypes run candle's
//! composite ops, where biases broadcast over rows through a ones-vector matmul
//! ([`broadcast_rows`]) because a broadcast add's backward (`sum_keepdim(0)`) is an order of
//! magnitude slower. Neighbour features are gathered once per block with `index_select`.

mod cross_attention;
mod dense;
mod exp;
mod full_attention;
mod host;
mod mlp;
mod neighbour_attention;
mod norm;
mod point_attention;
mod polar_jacobian;
mod relation;
mod relu;
mod transition_attention;
mod transition_down;

pub use cross_attention::{CrossAttention, CrossAttentionInput};
pub use dense::Dense;
pub use full_attention::{FullAttention, FullAttentionConfig};
pub use mlp::{Mlp, ResidualMlp};
pub use neighbour_attention::neighbour_attention;
pub use norm::{Norm, NormKind};
pub use point_attention::VectorAttention;
pub use polar_jacobian::polar_jacobians;
pub use relation::neighbour_relation;
pub use relu::relu;
pub use transition_attention::TransitionAttention;
pub use transition_down::{Pooling, TransitionDown};

use candle_core::{Device, Result, Tensor};

/// `k` neighbours of each of `#Q` query points, as a flat `#Q·k` u32 index tensor for
/// `index_select`; row `q` lists its neighbours (nearest first when they come from a kNN query;
/// the layers do not depend on the order).
///
/// It also carries the length scale of its offsets: [`Neighbourhood::offsets`] are divided by
/// it so positional MLPs see O(1) inputs at every level. Unscaled, offsets in a unit cube are a
/// few hundredths, the positional MLPs' biases drown them and training barely moves (measured:
/// the Fox overfit stalled at a 1.5× error reduction after 200 steps). The scale is a fixed
/// number of the model ([`crate::ExtractorScales`], [`crate::ApplierConfig::length_scale`],
/// measured once with [`mean_neighbour_distance`] on the source template at rest), never a
/// statistic of the current input: a point's output must not depend on the other points.
#[derive(Clone, Debug)]
pub struct Neighbourhood {
    indices: Tensor,
    host: Vec<u32>,
    queries: usize,
    k: usize,
    scale: f64,
}

/// The mean non-zero neighbour distance of a kNN result (1 when every distance is zero): the
/// length scale [`crate::NetsConfig::with_length_scales_of`] measures.
pub fn mean_neighbour_distance(n: &npr_geom::sampling::Neighbours) -> f64 {
    let (sum, count) = n
        .distances
        .iter()
        .filter(|&&d| d > 0.0)
        .fold((0.0, 0usize), |(s, c), &d| (s + d, c + 1));
    if count == 0 { 1.0 } else { sum / count as f64 }
}

impl Neighbourhood {
    /// Wraps `#Q·k` indices (row-major) computed outside autograd, with offsets divided by
    /// `scale` (positive).
    pub fn new(indices: &[u32], k: usize, scale: f64, device: &Device) -> Result<Self> {
        if !(scale.is_finite() && scale > 0.0) {
            candle_core::bail!("a neighbourhood's length scale must be positive, got {scale}");
        }
        if k == 0 || !indices.len().is_multiple_of(k) {
            candle_core::bail!(
                "a neighbourhood needs k ≥ 1 and a multiple of k indices, got k = {k} and {} indices",
                indices.len()
            );
        }
        Ok(Self {
            indices: Tensor::from_slice(indices, indices.len(), device)?,
            host: indices.to_vec(),
            queries: indices.len() / k,
            k,
            scale,
        })
    }

    /// From npr-geom's k-nearest-neighbour result, offsets divided by `scale`.
    pub fn from_knn(
        n: &npr_geom::sampling::Neighbours,
        scale: f64,
        device: &Device,
    ) -> Result<Self> {
        Self::new(&n.indices, n.k, scale, device)
    }

    /// Every one of `n` points has all `n` points as its neighbours, in index order (`k = n`;
    /// full attention, the authors' `group_all`), offsets divided by `scale`.
    pub fn complete(n: usize, scale: f64, device: &Device) -> Result<Self> {
        let indices: Vec<u32> = (0..n).flat_map(|_| 0..n as u32).collect();
        Self::new(&indices, n, scale, device)
    }

    /// Number of query points `#Q`.
    pub fn queries(&self) -> usize {
        self.queries
    }

    /// Neighbours per query.
    pub fn k(&self) -> usize {
        self.k
    }

    /// `I  #Q·k` u32.
    pub fn indices(&self) -> &Tensor {
        &self.indices
    }

    /// The neighbourhoods of queries `rows` only (same k and scale); all of them is this one.
    pub fn rows(&self, rows: std::ops::Range<usize>) -> Result<Self> {
        if rows.start > rows.end || rows.end > self.queries {
            candle_core::bail!(
                "rows {rows:?} of a neighbourhood of {} queries",
                self.queries
            );
        }
        if rows == (0..self.queries) {
            return Ok(self.clone());
        }
        Self::new(
            &self.host[rows.start * self.k..rows.end * self.k],
            self.k,
            self.scale,
            self.indices.device(),
        )
    }

    /// The same neighbourhood with index `extra` appended to every row (k + 1 per query).
    pub fn with_extra_column(&self, extra: u32) -> Result<Self> {
        let rows: Vec<u32> = self
            .host
            .chunks(self.k)
            .flat_map(|row| row.iter().copied().chain([extra]))
            .collect();
        Self::new(&rows, self.k + 1, self.scale, self.indices.device())
    }

    /// Gathers rows: `x  #P by C` → `#Q by k by C`.
    pub fn gather(&self, x: &Tensor) -> Result<Tensor> {
        let c = x.dim(1)?;
        x.index_select(&self.indices, 0)?
            .reshape((self.queries, self.k, c))
    }

    /// Scaled offsets from each query to its neighbours: `P  #P by 3`, `Q  #Q by 3` →
    /// `#Q by k by 3` holding `(p_j − q_i) / scale`.
    pub fn offsets(&self, points: &Tensor, queries: &Tensor) -> Result<Tensor> {
        self.gather(points)?
            .broadcast_sub(&queries.unsqueeze(1)?)?
            .affine(1.0 / self.scale, 0.0)
    }

    /// The length scale offsets are divided by.
    pub fn scale(&self) -> f64 {
        self.scale
    }
}

/// `t  1 by C` (or `C`) → `n by C`, every row a copy of `t`, through a ones-vector matmul so the
/// backward pass is a matmul too.
pub fn broadcast_rows(t: &Tensor, n: usize) -> Result<Tensor> {
    let t = if t.rank() == 1 {
        t.unsqueeze(0)?
    } else {
        t.clone()
    };
    Tensor::ones((n, 1), t.dtype(), t.device())?.matmul(&t)
}

/// Applies `f` to the rows of `x  … by C` flattened to 2D, and restores the leading dimensions.
fn on_rows(x: &Tensor, f: impl FnOnce(&Tensor) -> Result<Tensor>) -> Result<Tensor> {
    let dims = x.dims();
    if dims.len() == 2 {
        return f(x);
    }
    let c = *dims
        .last()
        .ok_or_else(|| candle_core::Error::Msg("scalar input to a layer".into()))?;
    let y = f(&x.reshape(((), c))?)?;
    let mut out = dims[..dims.len() - 1].to_vec();
    out.push(y.dim(1)?);
    y.reshape(out)
}
