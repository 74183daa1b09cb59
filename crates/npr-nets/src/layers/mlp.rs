//! Point-wise MLPs.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::{Dense, Norm, NormKind};

/// `Linear → ReLU → Linear`, applied to every row: `x  … by in` → `… by out`.
///
/// Checkpoint names: `fc1`, `fc2`.
#[derive(Clone, Debug)]
pub struct Mlp {
    fc1: Dense,
    fc2: Dense,
}

impl Mlp {
    /// An MLP `in → hidden → out`.
    pub fn new(in_dim: usize, hidden: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            fc1: Dense::new(in_dim, hidden, vb.pp("fc1"))?,
            fc2: Dense::new(hidden, out_dim, vb.pp("fc2"))?,
        })
    }
}

impl Module for Mlp {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.fc2.forward(&self.fc1.forward_relu(x)?)
    }
}

/// A residual point-wise MLP, `y = norm(x + Mlp(x))`: `x  … by C` → same shape.
///
/// Checkpoint names: `mlp`, `norm`.
#[derive(Clone, Debug)]
pub struct ResidualMlp {
    mlp: Mlp,
    norm: Norm,
}

impl ResidualMlp {
    /// A residual MLP of width `dim` with a hidden layer of `hidden` channels.
    pub fn new(dim: usize, hidden: usize, norm: NormKind, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            mlp: Mlp::new(dim, hidden, dim, vb.pp("mlp"))?,
            norm: Norm::new(norm, dim, vb.pp("norm"))?,
        })
    }
}

impl Module for ResidualMlp {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.norm.forward(&(x + self.mlp.forward(x)?)?)
    }
}
