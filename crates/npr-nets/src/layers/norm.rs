//! Normalization over channels (LayerNorm) or over the points of one input (instance statistics).

use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Init, VarBuilder};
use serde::{Deserialize, Serialize};

use super::{broadcast_rows, on_rows};

/// Which statistics a [`Norm`] uses.
///
/// The authors use BatchNorm with batch size 1 and never switch to eval mode, so its statistics
/// are those of the current input over its points: [`NormKind::Instance`] reproduces that.
/// [`NormKind::Layer`] (the default) normalizes each point over its channels instead: it does not
/// couple points, so a point's output does not depend on which other points were sampled, and it
/// stays defined for the tiny sets of the last levels.
///
/// Measured on the Fox overfit (`tests/overfit.rs`, small configuration, Adam 1e-3, seed 42,
/// mean squared per-coordinate vertex error on the unit cube, starting at 9.9e-4 / 9.6e-4):
///
/// | variant, steps     | `Layer`          | `Instance`       |
/// |--------------------|------------------|------------------|
/// | vertex, 200        | 1.28e-5 (77×)    | 2.94e-6 (336×)   |
/// | Jacobian, 300      | 1.32e-5 (73×)    | 1.33e-5 (73×)    |
///
/// (Both columns with candle's composite softmax; with the fused [`super::neighbour_softmax`]
/// round-off moves the `Layer` results to 9.93e-6 (99×) and 1.29e-5 (75×).)
///
/// Instance statistics converge faster early on (Jacobian, 25 steps: 1.4e-4 against 7.0e-4) and
/// further on the vertex variant; one pose says nothing about generalization across poses, so
/// the default stays `Layer` until a multi-pose run decides.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum NormKind {
    /// LayerNorm: per point, over its channels.
    #[default]
    Layer,
    /// Per channel, over the points (BatchNorm with batch 1 in train mode).
    Instance,
}

/// Normalization with a learned affine map: `x  … by C` → same shape.
///
/// Parameters: `gamma  C` (ones), `beta  C` (zeros).
#[derive(Clone, Debug)]
pub struct Norm {
    kind: NormKind,
    gamma: Tensor,
    beta: Tensor,
}

const EPS: f64 = 1e-5;

impl Norm {
    /// A normalization of `dim` channels.
    pub fn new(kind: NormKind, dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            kind,
            gamma: vb.get_with_hints(dim, "gamma", Init::Const(1.0))?,
            beta: vb.get_with_hints(dim, "beta", Init::Const(0.0))?,
        })
    }
}

impl Module for Norm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        on_rows(x, |x| {
            let n = x.dim(0)?;
            let normalized = match self.kind {
                NormKind::Layer => {
                    let centred = x.broadcast_sub(&x.mean_keepdim(D::Minus1)?)?;
                    let var = centred.sqr()?.mean_keepdim(D::Minus1)?;
                    centred.broadcast_div(&(var + EPS)?.sqrt()?)?
                }
                NormKind::Instance => {
                    // Column means as a matmul with a ones row: see `broadcast_rows`.
                    let ones = Tensor::ones((1, n), x.dtype(), x.device())?;
                    let mean = (ones.matmul(x)? / n as f64)?;
                    let centred = x.sub(&broadcast_rows(&mean, n)?)?;
                    let var = (ones.matmul(&centred.sqr()?)? / n as f64)?;
                    centred.div(&broadcast_rows(&(var + EPS)?.sqrt()?, n)?)?
                }
            };
            normalized
                .mul(&broadcast_rows(&self.gamma, n)?)?
                .add(&broadcast_rows(&self.beta, n)?)
        })
    }
}
