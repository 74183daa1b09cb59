//! InceptionA (`mixed`, `mixed_1`, `mixed_2`): the 35×35 blocks.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::conv::{ConvLayer, Padding, Tower};
use super::pool::Pool;

/// Four branches concatenated on channels: `conv` (1×1 → 64), `tower` (1×1 → 48, 5×5 → 64),
/// `tower_1` (1×1 → 64, 3×3 → 96, 3×3 → 96), `tower_2` (3×3 average pool, `conv` 1×1 →
/// `pool_features`); `224 + pool_features` channels out, size kept.
///
/// Checkpoint names: `conv`, `tower.conv{,_1}`, `tower_1.conv{,_1,_2}`, `tower_2.conv`.
///
/// [`super::inception_c::InceptionC`] has the same four branches with other towers.
#[derive(Clone, Debug)]
pub(crate) struct InceptionA {
    conv: ConvLayer,
    tower: Tower,
    tower_1: Tower,
    pool_conv: ConvLayer,
}

impl InceptionA {
    /// The four branches given: `conv`, `tower`, `tower_1`, and the 1×1 conv after the pool.
    pub(crate) fn from_branches(
        conv: ConvLayer,
        tower: Tower,
        tower_1: Tower,
        pool_conv: ConvLayer,
    ) -> Self {
        Self {
            conv,
            tower,
            tower_1,
            pool_conv,
        }
    }

    pub(crate) fn new(in_channels: usize, pool_features: usize, vb: VarBuilder) -> Result<Self> {
        let same = Padding::Same;
        Ok(Self::from_branches(
            ConvLayer::new(in_channels, 64, (1, 1), 1, same, vb.pp("conv"))?,
            Tower::new(
                in_channels,
                &[(48, (1, 1), 1, same), (64, (5, 5), 1, same)],
                vb.pp("tower"),
            )?,
            Tower::new(
                in_channels,
                &[
                    (64, (1, 1), 1, same),
                    (96, (3, 3), 1, same),
                    (96, (3, 3), 1, same),
                ],
                vb.pp("tower_1"),
            )?,
            ConvLayer::new(
                in_channels,
                pool_features,
                (1, 1),
                1,
                same,
                vb.pp("tower_2").pp("conv"),
            )?,
        ))
    }
}

impl Module for InceptionA {
    /// `x  N by in by 35 by 35` → `N by (224 + pool_features) by 35 by 35`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Tensor::cat(
            &[
                self.conv.forward(x)?,
                self.tower.forward(x)?,
                self.tower_1.forward(x)?,
                self.pool_conv.forward(&Pool::AvgSame.forward(x)?)?,
            ],
            1,
        )
    }
}
