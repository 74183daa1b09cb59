//! InceptionD (`mixed_8`): the reduction 17×17 → 8×8.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

use super::conv::{Padding, Tower};
use super::inception_c::InceptionC;
use super::pool::Pool;

/// Three branches concatenated on channels (1280 out): `tower` (1×1 → 192, 3×3 stride 2 →
/// 320), `tower_1` (1×1 → 192, 1×7, 7×1, 3×3 stride 2 → 192), 3×3 stride-2 max pool.
///
/// Checkpoint names: `tower.conv{,_1}`, `tower_1.conv{,_1,_2,_3}`.
#[derive(Clone, Debug)]
pub(crate) struct InceptionD {
    tower: Tower,
    tower_1: Tower,
}

impl InceptionD {
    /// Channels out.
    pub(crate) const OUT: usize = 1280;

    pub(crate) fn new(vb: VarBuilder) -> Result<Self> {
        let (same, valid) = (Padding::Same, Padding::Valid);
        let cin = InceptionC::CHANNELS;
        Ok(Self {
            tower: Tower::new(
                cin,
                &[(192, (1, 1), 1, same), (320, (3, 3), 2, valid)],
                vb.pp("tower"),
            )?,
            tower_1: Tower::new(
                cin,
                &[
                    (192, (1, 1), 1, same),
                    (192, (1, 7), 1, same),
                    (192, (7, 1), 1, same),
                    (192, (3, 3), 2, valid),
                ],
                vb.pp("tower_1"),
            )?,
        })
    }
}

impl Module for InceptionD {
    /// `x  N by 768 by 17 by 17` → `N by 1280 by 8 by 8`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Tensor::cat(
            &[
                self.tower.forward(x)?,
                self.tower_1.forward(x)?,
                Pool::MaxStride2.forward(x)?,
            ],
            1,
        )
    }
}
