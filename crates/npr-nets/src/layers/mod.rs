//! Point Transformer building blocks, candle-nn style: each layer is built from a `VarBuilder`
//! (its `vb.pp(…)` names are the checkpoint layout) and runs on explicit neighbour indices
//! computed outside autograd by npr-geom ([`Neighbourhood`]).
//!
//! CPU cost notes (measured, see the crate documentation): bias and affine parameters are
//! broadcast over rows with a ones-vector matmul ([`broadcast_rows`]) because the backward pass of
//! a broadcast add sums with `sum_keepdim(0)`, which is an order of magnitude slower than the
//! matmul; neighbour features are gathered once per block with `index_select`.

mod cross_attention;
mod dense;
mod full_attention;
mod mlp;
mod norm;
mod point_attention;
mod transition_down;

pub use cross_attention::{CrossAttention, CrossAttentionInput};
pub use dense::Dense;
pub use full_attention::{FullAttention, FullAttentionConfig};
pub use mlp::{Mlp, ResidualMlp};
pub use norm::{Norm, NormKind};
pub use point_attention::VectorAttention;
pub use transition_down::{Pooling, TransitionDown};

use candle_core::{Device, Result, Tensor};

/// `k` neighbours of each of `#Q` query points, as a flat `#Q·k` u32 index tensor for
/// `index_select`; row `q` lists its neighbours nearest first.
#[derive(Clone, Debug)]
pub struct Neighbourhood {
    indices: Tensor,
    host: Vec<u32>,
    queries: usize,
    k: usize,
}

impl Neighbourhood {
    /// Wraps `#Q·k` indices (row-major) computed outside autograd.
    pub fn new(indices: &[u32], k: usize, device: &Device) -> Result<Self> {
        if k == 0 || indices.len() % k != 0 {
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
        })
    }

    /// From npr-geom's k-nearest-neighbour result.
    pub fn from_knn(n: &npr_geom::sampling::Neighbours, device: &Device) -> Result<Self> {
        Self::new(&n.indices, n.k, device)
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

    /// The same neighbourhood with index `extra` appended to every row (k + 1 per query).
    pub fn with_extra_column(&self, extra: u32) -> Result<Self> {
        let rows: Vec<u32> = self
            .host
            .chunks(self.k)
            .flat_map(|row| row.iter().copied().chain([extra]))
            .collect();
        Self::new(&rows, self.k + 1, self.indices.device())
    }

    /// Gathers rows: `x  #P by C` → `#Q by k by C`.
    pub fn gather(&self, x: &Tensor) -> Result<Tensor> {
        let c = x.dim(1)?;
        x.index_select(&self.indices, 0)?
            .reshape((self.queries, self.k, c))
    }

    /// Offsets from each query to its neighbours: `P  #P by 3`, `Q  #Q by 3` → `#Q by k by 3`
    /// holding `p_j − q_i`.
    pub fn offsets(&self, points: &Tensor, queries: &Tensor) -> Result<Tensor> {
        self.gather(points)?.broadcast_sub(&queries.unsqueeze(1)?)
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
