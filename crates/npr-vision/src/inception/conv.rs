//! The convolution layer of the FID Inception-v3: conv (no bias) → batch norm → ReLU.

use candle_core::{Module, Result, Tensor};
use candle_nn::VarBuilder;

/// Batch-norm epsilon of the TensorFlow graph (PyTorch's default would be 1e-5).
const BN_EPS: f64 = 1e-3;

/// How a convolution pads its input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Padding {
    /// No padding (TensorFlow's `VALID`).
    Valid,
    /// `k / 2` on each side of each axis, so stride 1 keeps the size (TensorFlow's `SAME` for odd
    /// kernels).
    Same,
}

/// One `Conv2dLayer` of the port: `relu(bn(conv(x)))`, the batch norm in inference mode with
/// `ε = 1e-3` and no scale γ (the TensorFlow graph has only β).
///
/// The batch norm is folded into the convolution at load time,
/// `w' = w / √(var + ε)`, `b' = β − mean / √(var + ε)`, so a forward is one convolution plus a
/// bias; this rounds differently from PyTorch's separate batch norm by about 1e-7 relative.
///
/// Checkpoint names: `weight` (`out by in by kh by kw`), `beta`, `mean`, `var` (`out`).
#[derive(Clone, Debug)]
pub(crate) struct ConvLayer {
    weight: Tensor,
    /// `1 by out by 1 by 1`.
    bias: Tensor,
    stride: usize,
    /// Rows, columns.
    padding: (usize, usize),
}

impl ConvLayer {
    /// A `kernel = (kh, kw)` convolution from `in_channels` to `out_channels`.
    pub(crate) fn new(
        in_channels: usize,
        out_channels: usize,
        kernel: (usize, usize),
        stride: usize,
        padding: Padding,
        vb: VarBuilder,
    ) -> Result<Self> {
        let weight = vb.get((out_channels, in_channels, kernel.0, kernel.1), "weight")?;
        let beta = vb.get(out_channels, "beta")?;
        let mean = vb.get(out_channels, "mean")?;
        let var = vb.get(out_channels, "var")?;
        let scale = (var + BN_EPS)?.sqrt()?.recip()?;
        let weight = weight.broadcast_mul(&scale.reshape((out_channels, 1, 1, 1))?)?;
        let bias = (beta - mean.mul(&scale)?)?.reshape((1, out_channels, 1, 1))?;
        let padding = match padding {
            Padding::Valid => (0, 0),
            Padding::Same => (kernel.0 / 2, kernel.1 / 2),
        };
        Ok(Self {
            weight,
            bias,
            stride,
            padding,
        })
    }
}

impl Module for ConvLayer {
    /// `x  N by in by H by W` → `N by out by H' by W'`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (rows, cols) = self.padding;
        let y = if rows == cols {
            x.conv2d(&self.weight, rows, self.stride, 1, 1)?
        } else {
            // candle pads both axes alike; the 1×7, 7×1, 1×3 and 3×1 kernels pad one axis only.
            x.pad_with_zeros(2, rows, rows)?
                .pad_with_zeros(3, cols, cols)?
                .conv2d(&self.weight, 0, self.stride, 1, 1)?
        };
        y.broadcast_add(&self.bias)?.relu()
    }
}

/// One layer of a [`Tower`]: output channels, kernel, stride, padding.
pub(crate) type LayerSpec = (usize, (usize, usize), usize, Padding);

/// A chain of [`ConvLayer`]s, the port's `Sequential` towers.
///
/// Checkpoint names: `conv`, `conv_1`, `conv_2`, … in order (PyTorch's names of repeated
/// attributes in the TensorFlow port).
#[derive(Clone, Debug)]
pub(crate) struct Tower {
    layers: Vec<ConvLayer>,
}

impl Tower {
    /// The layers of `specs` in order, the first reading `in_channels`.
    pub(crate) fn new(in_channels: usize, specs: &[LayerSpec], vb: VarBuilder) -> Result<Self> {
        let mut channels = in_channels;
        let mut layers = Vec::with_capacity(specs.len());
        for (i, &(out, kernel, stride, padding)) in specs.iter().enumerate() {
            let vb = vb.pp(layer_name(i));
            layers.push(ConvLayer::new(channels, out, kernel, stride, padding, vb)?);
            channels = out;
        }
        Ok(Self { layers })
    }
}

/// `conv`, `conv_1`, `conv_2`, …
pub(crate) fn layer_name(i: usize) -> String {
    if i == 0 {
        "conv".into()
    } else {
        format!("conv_{i}")
    }
}

impl Module for Tower {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.layers.iter().try_fold(x.clone(), |x, l| l.forward(&x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    #[test]
    fn asymmetric_and_strided_shapes() -> Result<()> {
        let dev = Device::Cpu;
        let vb = VarBuilder::zeros(DType::F32, &dev);
        let x = Tensor::ones((2, 4, 17, 17), DType::F32, &dev)?;
        let row = ConvLayer::new(4, 6, (1, 7), 1, Padding::Same, vb.pp("a"))?;
        assert_eq!(row.forward(&x)?.dims(), &[2, 6, 17, 17]);
        let col = ConvLayer::new(4, 6, (7, 1), 1, Padding::Same, vb.pp("b"))?;
        assert_eq!(col.forward(&x)?.dims(), &[2, 6, 17, 17]);
        let down = ConvLayer::new(4, 6, (3, 3), 2, Padding::Valid, vb.pp("c"))?;
        assert_eq!(down.forward(&x)?.dims(), &[2, 6, 8, 8]);
        Ok(())
    }

    #[test]
    fn folded_batch_norm_matches_the_formula() -> Result<()> {
        // 1×1 conv of weight 2 on input 3, β = 1, mean = 4, var = 0.25 − ε:
        // relu((6 − 4) / 0.5 + 1) = 5, and with input −3: relu((−6 − 4) / 0.5 + 1) = 0.
        let dev = Device::Cpu;
        let tensors = [
            ("weight", Tensor::full(2f32, (1, 1, 1, 1), &dev)?),
            ("beta", Tensor::full(1f32, 1, &dev)?),
            ("mean", Tensor::full(4f32, 1, &dev)?),
            ("var", Tensor::full(0.25f32 - BN_EPS as f32, 1, &dev)?),
        ]
        .into_iter()
        .map(|(n, t)| (n.to_string(), t))
        .collect();
        let vb = VarBuilder::from_tensors(tensors, DType::F32, &dev);
        let layer = ConvLayer::new(1, 1, (1, 1), 1, Padding::Valid, vb)?;
        let x = Tensor::new(&[3f32, -3.0], &dev)?.reshape((2, 1, 1, 1))?;
        let y = layer.forward(&x)?.flatten_all()?.to_vec1::<f32>()?;
        assert!((y[0] - 5.0).abs() < 1e-5 && y[1] == 0.0, "{y:?}");
        Ok(())
    }
}
