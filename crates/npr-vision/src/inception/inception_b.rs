//! InceptionB (`mixed_3`): the reduction 35×35 → 17×17.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::conv::{ConvLayer, Padding, Tower};
use super::pool::Pool;

/// Three branches concatenated on channels: `conv` (3×3 stride 2 → 384), `tower` (1×1 → 64,
/// 3×3 → 96, 3×3 stride 2 → 96), 3×3 stride-2 max pool of the input; `480 + in` channels out.
///
/// Checkpoint names: `conv`, `tower.conv{,_1,_2}`.
#[derive(Clone, Debug)]
pub(crate) struct InceptionB {
    conv: ConvLayer,
    tower: Tower,
}

impl InceptionB {
    pub(crate) fn new(in_channels: usize, vb: VarBuilder) -> Result<Self> {
        let (same, valid) = (Padding::Same, Padding::Valid);
        Ok(Self {
            conv: ConvLayer::new(in_channels, 384, (3, 3), 2, valid, vb.pp("conv"))?,
            tower: Tower::new(
                in_channels,
                &[
                    (64, (1, 1), 1, same),
                    (96, (3, 3), 1, same),
                    (96, (3, 3), 2, valid),
                ],
                vb.pp("tower"),
            )?,
        })
    }
}

impl Module for InceptionB {
    /// `x  N by 288 by 35 by 35` → `N by 768 by 17 by 17`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Tensor::cat(
            &[
                self.conv.forward(x)?,
                self.tower.forward(x)?,
                Pool::MaxStride2.forward(x)?,
            ],
            1,
        )
    }
}
