//! ResNet-18 (He et al. 2016): the identity classifier's network.
//!
//! `stem → layer1 … layer4 (2 basic blocks each, widths w, 2w, 4w, 8w, the first block of
//! layers 2–4 with stride 2 and a 1×1 projection shortcut) → global average pool → fc`, batch
//! norm after every convolution. With [`Stem::ImageNet`], `base_width` 64 and 1000 classes it
//! is torchvision's `resnet18` (11,689,512 parameters), with the same checkpoint names.

mod block;
mod conv;

use candle_core::{Module, ModuleT, Result, Tensor};
use candle_nn::{BatchNorm, Linear, VarBuilder};
use serde::{Deserialize, Serialize};

pub use block::BasicBlock;
pub use conv::Conv;

/// The first layers, before `layer1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stem {
    /// `7×7` convolution with stride 2 and padding 3, BN, ReLU, `3×3` max pool with stride 2 and
    /// padding 1: the input is reduced 4× before `layer1` (the paper's ImageNet network).
    ImageNet,
    /// `3×3` convolution with stride 1 and padding 1, BN, ReLU, no pool: `layer1` runs at the
    /// input resolution (the CIFAR-style variant), 16× the cost of [`Stem::ImageNet`] per
    /// pixel of input in `layer1`.
    Small,
}

/// The shape of a ResNet-18.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResNet18Config {
    /// Number of classes C (identities).
    pub classes: usize,
    /// Side S of the square input images.
    pub input_size: usize,
    /// Width of `layer1` (64 in the paper); the layers have `w, 2w, 4w, 8w` channels.
    pub base_width: usize,
    /// The first layers.
    pub stem: Stem,
}

impl ResNet18Config {
    /// The identity classifier's default: the standard network (ImageNet stem, width 64) on
    /// `64 by 64` inputs.
    ///
    /// Why: at 64 px the ImageNet stem leaves `16 by 16` maps in `layer1` and `2 by 2` in
    /// `layer4`, ≈ 0.15 GMAC per image forward, which trains ≈ 10,000 renders for the default
    /// epochs in under 30 minutes on two CPU cores (`crate::classifier::TrainOptions`). The small
    /// stem at 64 px costs ≈ 2.3 GMAC per image (`layer1` at `64 by 64`), 15× more, and the
    /// ImageNet stem at 96 px 2.25× more; silhouettes of identities at 64 px still differ in
    /// proportions, which is what the classifier has to tell apart.
    pub fn new(classes: usize) -> Self {
        Self {
            classes,
            input_size: 64,
            base_width: 64,
            stem: Stem::ImageNet,
        }
    }

    /// Fails unless every field is usable: at least 1 class, width ≥ 1, and an input large
    /// enough to leave a `1 by 1` map before the pool (any S ≥ 1 does; S ≥ 32 is sensible).
    pub fn validate(&self) -> crate::Result<()> {
        let invalid = |message: String| {
            Err(crate::VisionError::InvalidArgument {
                name: "ResNet18Config",
                message,
            })
        };
        if self.classes == 0 {
            return invalid("classes is 0; a classifier needs at least 1 class".into());
        }
        if self.base_width == 0 {
            return invalid(
                "base_width is 0; use 64 (the paper's) or a smaller positive width".into(),
            );
        }
        if self.input_size == 0 {
            return invalid(
                "input_size is 0; use 64 (the default) or another positive side".into(),
            );
        }
        Ok(())
    }
}

/// ResNet-18 with batch norm in train mode (batch statistics, running statistics updated) or
/// in evaluation mode (running statistics), through [`ModuleT`].
///
/// Checkpoint names (torchvision's): `conv1`, `bn1`, `layer{1..4}.{0,1}.…` ([`BasicBlock`]),
/// `fc`; batch norms store `weight`, `bias`, `running_mean`, `running_var`.
#[derive(Clone, Debug)]
pub struct ResNet18 {
    config: ResNet18Config,
    conv1: Conv,
    bn1: BatchNorm,
    blocks: Vec<BasicBlock>,
    fc: Linear,
}

impl ResNet18 {
    /// Builds (or loads, depending on `vb`'s backend) the network of `config`.
    pub fn new(config: ResNet18Config, vb: VarBuilder) -> crate::Result<Self> {
        config.validate()?;
        Self::build(config, vb).map_err(|source| crate::VisionError::Candle {
            context: format!("building the ResNet-18 of {config:?}"),
            source,
        })
    }

    fn build(config: ResNet18Config, vb: VarBuilder) -> Result<Self> {
        let w = config.base_width;
        let conv1 = match config.stem {
            Stem::ImageNet => Conv::new(3, w, 7, 2, 3, vb.pp("conv1"))?,
            Stem::Small => Conv::new(3, w, 3, 1, 1, vb.pp("conv1"))?,
        };
        let mut blocks = Vec::with_capacity(8);
        let mut in_channels = w;
        for (layer, out_channels) in [w, 2 * w, 4 * w, 8 * w].into_iter().enumerate() {
            let stride = if layer == 0 { 1 } else { 2 };
            let vb = vb.pp(format!("layer{}", layer + 1));
            blocks.push(BasicBlock::new(
                in_channels,
                out_channels,
                stride,
                vb.pp("0"),
            )?);
            blocks.push(BasicBlock::new(out_channels, out_channels, 1, vb.pp("1"))?);
            in_channels = out_channels;
        }
        Ok(Self {
            config,
            conv1,
            bn1: block::batch_norm(w, vb.pp("bn1"))?,
            blocks,
            fc: candle_nn::linear(8 * w, config.classes, vb.pp("fc"))?,
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &ResNet18Config {
        &self.config
    }
}

impl ModuleT for ResNet18 {
    /// `x  N by 3 by S by S` (preprocessed images) → `logits  N by C`.
    fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let mut y = self.conv1.forward(x)?.apply_t(&self.bn1, train)?.relu()?;
        if self.config.stem == Stem::ImageNet {
            y = max_pool_3x3_s2(&y)?;
        }
        for block in &self.blocks {
            y = block.forward_t(&y, train)?;
        }
        self.fc.forward(&y.mean(3)?.mean(2)?)
    }
}

/// `3×3` max pool with stride 2 and padding 1 of `x  N by C by H by W` (≥ 0, after a ReLU) →
/// `N by C by ⌈H/2⌉ by ⌈W/2⌉`.
///
/// candle's `max_pool2d` has no padding and no backward for a stride below the kernel, so the
/// pool is the element-wise maximum of the 9 shifted stride-2 subsamplings of the zero-padded
/// map. Zero padding equals PyTorch's −∞ padding because `x ≥ 0`; where several taps share the
/// maximum the gradient is split between them, which only happens for zeros, whose gradient the
/// preceding ReLU discards.
pub fn max_pool_3x3_s2(x: &Tensor) -> Result<Tensor> {
    let (_, _, h, w) = x.dims4()?;
    let (ho, wo) = (h.div_ceil(2), w.div_ceil(2));
    // Rows -1 … 2·ho (2·ho + 2 of them) after padding: every tap dy ∈ {0, 1, 2} takes the rows
    // dy + 2i, i < ho.
    let padded = x
        .pad_with_zeros(2, 1, 2 * ho + 1 - h)?
        .pad_with_zeros(3, 1, 2 * wo + 1 - w)?;
    let (n, c, _, _) = padded.dims4()?;
    let mut out: Option<Tensor> = None;
    for dy in 0..3 {
        let rows = padded
            .narrow(2, dy, 2 * ho)?
            .reshape((n, c, ho, 2, 2 * wo + 2))?
            .narrow(3, 0, 1)?
            .squeeze(3)?;
        for dx in 0..3 {
            let tap = rows
                .narrow(3, dx, 2 * wo)?
                .reshape((n, c, ho, wo, 2))?
                .narrow(4, 0, 1)?
                .squeeze(4)?;
            out = Some(match out {
                Some(m) => m.maximum(&tap)?,
                None => tap,
            });
        }
    }
    Ok(out.expect("9 taps"))
}
