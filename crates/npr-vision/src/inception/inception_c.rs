//! InceptionC (`mixed_4` … `mixed_7`): the 17×17 blocks with factorized 7×7 convolutions.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::conv::{ConvLayer, Padding, Tower};
use super::inception_a::InceptionA;

/// Four branches of 192 channels each, concatenated (768 out, size kept): `conv` (1×1),
/// `tower` (1×1 → c7, 1×7 → c7, 7×1 → 192), `tower_1` (1×1 → c7, 7×1, 1×7, 7×1 → c7, 1×7 →
/// 192), `tower_2` (3×3 average pool, `conv` 1×1).
///
/// Checkpoint names: `conv`, `tower.conv{,_1,_2}`, `tower_1.conv{,_1,…,_4}`, `tower_2.conv`.
///
/// The branches are those of [`InceptionA`] with other towers, so it runs as one.
#[derive(Clone, Debug)]
pub(crate) struct InceptionC(InceptionA);

impl InceptionC {
    /// Channels in and out.
    pub(crate) const CHANNELS: usize = 768;

    /// `c7`: width of the factorized 7×7 towers (128, 160, 160, 192 in the four blocks).
    pub(crate) fn new(c7: usize, vb: VarBuilder) -> Result<Self> {
        let same = Padding::Same;
        let cin = Self::CHANNELS;
        let (row, col) = ((1, 7), (7, 1));
        Ok(Self(InceptionA::from_branches(
            ConvLayer::new(cin, 192, (1, 1), 1, same, vb.pp("conv"))?,
            Tower::new(
                cin,
                &[
                    (c7, (1, 1), 1, same),
                    (c7, row, 1, same),
                    (192, col, 1, same),
                ],
                vb.pp("tower"),
            )?,
            Tower::new(
                cin,
                &[
                    (c7, (1, 1), 1, same),
                    (c7, col, 1, same),
                    (c7, row, 1, same),
                    (c7, col, 1, same),
                    (192, row, 1, same),
                ],
                vb.pp("tower_1"),
            )?,
            ConvLayer::new(cin, 192, (1, 1), 1, same, vb.pp("tower_2").pp("conv"))?,
        )))
    }
}

impl Module for InceptionC {
    /// `x  N by 768 by 17 by 17` → `N by 768 by 17 by 17`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.0.forward(x)
    }
}
