//! A fully connected layer, `y = x Wᵀ + b`.

use candle_core::{Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};

use super::{broadcast_rows, on_rows};

/// A fully connected layer with bias: `x  … by in` → `… by out`.
///
/// Parameters: `weight  out by in`, `bias  out`, both uniform in `±1/√in` (PyTorch's default,
/// Kaiming-uniform with a = √5) or zero for [`Dense::zeroed`].
#[derive(Clone, Debug)]
pub struct Dense {
    weight: Tensor,
    bias: Tensor,
}

impl Dense {
    /// A layer with PyTorch's default initialization.
    pub fn new(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        let bound = 1.0 / (in_dim as f64).sqrt();
        let init = Init::Uniform {
            lo: -bound,
            up: bound,
        };
        Ok(Self {
            weight: vb.get_with_hints((out_dim, in_dim), "weight", init)?,
            bias: vb.get_with_hints(out_dim, "bias", init)?,
        })
    }

    /// A layer whose weight and bias start at zero (an output head that starts at its residual).
    pub fn zeroed(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            weight: vb.get_with_hints((out_dim, in_dim), "weight", Init::Const(0.0))?,
            bias: vb.get_with_hints(out_dim, "bias", Init::Const(0.0))?,
        })
    }
}

impl Module for Dense {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        on_rows(x, |x| {
            x.matmul(&self.weight.t()?)?
                .add(&broadcast_rows(&self.bias, x.dim(0)?)?)
        })
    }
}
