//! InceptionE (`mixed_9`, `mixed_10`): the 8×8 blocks with split 1×3 / 3×1 branches.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::conv::{ConvLayer, Padding};
use super::pool::Pool;

/// Six outputs concatenated on channels (2048 out, size kept), in the port's order: `conv`
/// (1×1 → 320); `tower_conv` (1×1 → 384) then `tower_mixed_conv` (1×3) and
/// `tower_mixed_conv_1` (3×1), 384 each; `tower_1_conv` (1×1 → 448), `tower_1_conv_1` (3×3 →
/// 384) then `tower_1_mixed_conv` (1×3) and `tower_1_mixed_conv_1` (3×1); `tower_2_pool` then
/// `tower_2_conv` (1×1 → 192).
///
/// Checkpoint names: the ten layer names above, flat under the block.
#[derive(Clone, Debug)]
pub(crate) struct InceptionE {
    conv: ConvLayer,
    tower_conv: ConvLayer,
    tower_mixed: [ConvLayer; 2],
    tower_1_conv: [ConvLayer; 2],
    tower_1_mixed: [ConvLayer; 2],
    pool: Pool,
    pool_conv: ConvLayer,
}

impl InceptionE {
    /// Channels out.
    pub(crate) const OUT: usize = 2048;

    /// `pool`: [`Pool::AvgSame`] in `mixed_9`, [`Pool::MaxSame`] in `mixed_10`.
    pub(crate) fn new(in_channels: usize, pool: Pool, vb: VarBuilder) -> Result<Self> {
        let same = Padding::Same;
        let conv =
            |cin, cout, kernel, name: &str| ConvLayer::new(cin, cout, kernel, 1, same, vb.pp(name));
        let split = |prefix: &str| -> Result<[ConvLayer; 2]> {
            Ok([
                conv(384, 384, (1, 3), &format!("{prefix}mixed_conv"))?,
                conv(384, 384, (3, 1), &format!("{prefix}mixed_conv_1"))?,
            ])
        };
        Ok(Self {
            conv: conv(in_channels, 320, (1, 1), "conv")?,
            tower_conv: conv(in_channels, 384, (1, 1), "tower_conv")?,
            tower_mixed: split("tower_")?,
            tower_1_conv: [
                conv(in_channels, 448, (1, 1), "tower_1_conv")?,
                conv(448, 384, (3, 3), "tower_1_conv_1")?,
            ],
            tower_1_mixed: split("tower_1_")?,
            pool,
            pool_conv: conv(in_channels, 192, (1, 1), "tower_2_conv")?,
        })
    }
}

impl Module for InceptionE {
    /// `x  N by in by 8 by 8` → `N by 2048 by 8 by 8`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let a = self.tower_conv.forward(x)?;
        let [b0, b1] = &self.tower_1_conv;
        let b = b1.forward(&b0.forward(x)?)?;
        let [a0, a1] = &self.tower_mixed;
        let [c0, c1] = &self.tower_1_mixed;
        Tensor::cat(
            &[
                self.conv.forward(x)?,
                a0.forward(&a)?,
                a1.forward(&a)?,
                c0.forward(&b)?,
                c1.forward(&b)?,
                self.pool_conv.forward(&self.pool.forward(x)?)?,
            ],
            1,
        )
    }
}
