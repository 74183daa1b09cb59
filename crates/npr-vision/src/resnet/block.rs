//! The basic residual block of ResNet-18 (He et al. 2016, Fig. 2 left).

use candle_core::{Module, ModuleT, Result, Tensor};
use candle_nn::{BatchNorm, VarBuilder};

use super::Conv;

/// `3×3 conv → BN → ReLU → 3×3 conv → BN`, plus the shortcut, then ReLU.
///
/// The first convolution has the block's stride; when the stride is not 1 or the width changes,
/// the shortcut is a `1×1` convolution with that stride followed by batch norm (option B of the
/// paper), otherwise the identity.
///
/// Checkpoint names (torchvision's): `conv1`, `bn1`, `conv2`, `bn2`, and for a projection
/// `downsample.0` (the `1×1` convolution) and `downsample.1` (its batch norm).
#[derive(Clone, Debug)]
pub struct BasicBlock {
    conv1: Conv,
    bn1: BatchNorm,
    conv2: Conv,
    bn2: BatchNorm,
    downsample: Option<(Conv, BatchNorm)>,
}

impl BasicBlock {
    /// A block from `in_channels` to `out_channels` whose first convolution has `stride`.
    pub fn new(
        in_channels: usize,
        out_channels: usize,
        stride: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        let downsample = if stride != 1 || in_channels != out_channels {
            Some((
                Conv::new(
                    in_channels,
                    out_channels,
                    1,
                    stride,
                    0,
                    vb.pp("downsample.0"),
                )?,
                batch_norm(out_channels, vb.pp("downsample.1"))?,
            ))
        } else {
            None
        };
        Ok(Self {
            conv1: Conv::new(in_channels, out_channels, 3, stride, 1, vb.pp("conv1"))?,
            bn1: batch_norm(out_channels, vb.pp("bn1"))?,
            conv2: Conv::new(out_channels, out_channels, 3, 1, 1, vb.pp("conv2"))?,
            bn2: batch_norm(out_channels, vb.pp("bn2"))?,
            downsample,
        })
    }
}

impl ModuleT for BasicBlock {
    /// `x  N by C_in by H by W` → `N by C_out by ⌈H/stride⌉ by ⌈W/stride⌉`; `train` selects batch
    /// statistics (and updates the running ones) or the running statistics.
    fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let y = self.conv1.forward(x)?.apply_t(&self.bn1, train)?.relu()?;
        let y = self.conv2.forward(&y)?.apply_t(&self.bn2, train)?;
        let shortcut = match &self.downsample {
            Some((conv, bn)) => conv.forward(x)?.apply_t(bn, train)?,
            None => x.clone(),
        };
        (y + shortcut)?.relu()
    }
}

/// Batch norm with PyTorch's defaults: ε = 1e-5, momentum 0.1, affine γ = 1, β = 0.
pub(super) fn batch_norm(channels: usize, vb: VarBuilder) -> Result<BatchNorm> {
    candle_nn::batch_norm(channels, candle_nn::BatchNormConfig::default(), vb)
}
