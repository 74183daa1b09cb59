//! The stem of the FID Inception-v3: five convolutions and two max pools, 299² → 35².

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::conv::{ConvLayer, Padding, layer_name};
use super::pool::Pool;

/// Layers before the first Inception block, in order: `conv` (3 → 32, 3×3, stride 2), `conv_1`
/// (32 → 32, 3×3), `conv_2` (32 → 64, 3×3, same), max pool, `conv_3` (64 → 80, 1×1), `conv_4`
/// (80 → 192, 3×3), max pool.
///
/// Checkpoint names: `conv` … `conv_4`, directly under the network's root (the port's
/// `Sequential` lists the stem and the blocks side by side).
#[derive(Clone, Debug)]
pub(crate) struct Stem {
    convs: [ConvLayer; 5],
}

impl Stem {
    /// Channels out of the stem.
    pub(crate) const OUT: usize = 192;

    pub(crate) fn new(vb: &VarBuilder) -> Result<Self> {
        let conv = |i: usize, cin, cout, k, stride, padding| {
            ConvLayer::new(cin, cout, (k, k), stride, padding, vb.pp(layer_name(i)))
        };
        Ok(Self {
            convs: [
                conv(0, 3, 32, 3, 2, Padding::Valid)?,
                conv(1, 32, 32, 3, 1, Padding::Valid)?,
                conv(2, 32, 64, 3, 1, Padding::Same)?,
                conv(3, 64, 80, 1, 1, Padding::Valid)?,
                conv(4, 80, Self::OUT, 3, 1, Padding::Valid)?,
            ],
        })
    }
}

impl Module for Stem {
    /// `x  N by 3 by 299 by 299` → `N by 192 by 35 by 35` (149, 147, 147, 73, 73, 71, 35).
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let [c0, c1, c2, c3, c4] = &self.convs;
        let x = Pool::MaxStride2.forward(&c2.forward(&c1.forward(&c0.forward(x)?)?)?)?;
        Pool::MaxStride2.forward(&c4.forward(&c3.forward(&x)?)?)
    }
}
