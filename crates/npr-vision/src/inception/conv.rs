//! The convolution layer of the FID Inception-v3: conv (no bias) → batch norm → ReLU.

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp1, Layout, Module, Result, Shape, Tensor};
use candle_nn::VarBuilder;
use rayon::prelude::*;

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
///
/// On the CPU the layer runs as one fused op ([`ConvBiasRelu`]); other devices take candle's
/// `conv2d`, bias add and ReLU.
#[derive(Clone, Debug)]
pub(crate) struct ConvLayer {
    weight: Tensor,
    /// `1 by out by 1 by 1`.
    bias: Tensor,
    stride: usize,
    /// Rows, columns.
    padding: (usize, usize),
    fused: ConvBiasRelu,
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
        let fused = ConvBiasRelu {
            weight: Arc::new(weight.flatten_all()?.to_vec1()?),
            bias: Arc::new(bias.flatten_all()?.to_vec1()?),
            out_channels,
            in_channels,
            kernel,
            stride,
            padding,
        };
        Ok(Self {
            weight,
            bias,
            stride,
            padding,
            fused,
        })
    }
}

impl Module for ConvLayer {
    /// `x  N by in by H by W` → `N by out by H' by W'`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        if x.device().is_cpu() && x.dtype() == candle_core::DType::F32 {
            return x.contiguous()?.apply_op1_no_bwd(&self.fused);
        }
        self.forward_composite(x)
    }
}

impl ConvLayer {
    /// The layer from candle's own ops (other devices and dtypes; the fused op's reference).
    fn forward_composite(&self, x: &Tensor) -> Result<Tensor> {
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

/// `relu(conv(x) + b)` for f32 on the CPU, inference only: per image one matrix product
/// `Y = W · cols(x)` (faer, both cores) with `W  out by in·kh·kw` and the im2col buffer
/// `cols  in·kh·kw by H'·W'` (the image itself for 1×1 stride-1 kernels), written straight into
/// the NCHW output, then the bias and ReLU in place.
///
/// Why not candle's `conv2d`: its CPU path transposes the input to NHWC and runs a 512-pixel
/// tile product at a time, single-threaded outside the products; a profile of the Inception
/// forward showed more time there than in the products themselves.
#[derive(Clone, Debug)]
struct ConvBiasRelu {
    /// `out by in·kh·kw`, row-major (PyTorch's `out by in by kh by kw` flattened).
    weight: Arc<Vec<f32>>,
    /// `out`.
    bias: Arc<Vec<f32>>,
    out_channels: usize,
    in_channels: usize,
    kernel: (usize, usize),
    stride: usize,
    padding: (usize, usize),
}

impl CustomOp1 for ConvBiasRelu {
    fn name(&self) -> &'static str {
        "inception-conv-bias-relu"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let CpuStorage::F32(data) = storage else {
            candle_core::bail!("{}: f32 input expected", self.name())
        };
        let Some((start, end)) = layout.contiguous_offsets() else {
            candle_core::bail!("{}: contiguous input expected", self.name())
        };
        let x = &data[start..end];
        let (n, c, h, w) = layout.shape().dims4()?;
        if c != self.in_channels {
            candle_core::bail!(
                "{}: {c} input channels, expected {}",
                self.name(),
                self.in_channels
            )
        }
        let ((kh, kw), (ph, pw), s) = (self.kernel, self.padding, self.stride);
        let (ho, wo) = ((h + 2 * ph - kh) / s + 1, (w + 2 * pw - kw) / s + 1);
        let (k, pixels) = (c * kh * kw, ho * wo);
        let direct = kh == 1 && kw == 1 && s == 1 && ph == 0 && pw == 0;
        let mut out = vec![0f32; n * self.out_channels * pixels];
        let mut cols = if direct {
            Vec::new()
        } else {
            vec![0f32; k * pixels]
        };
        for (b, y) in out.chunks_mut(self.out_channels * pixels).enumerate() {
            let image = &x[b * c * h * w..(b + 1) * c * h * w];
            if !direct {
                cols.par_chunks_mut(pixels)
                    .enumerate()
                    .for_each(|(r, row)| {
                        let (ci, ki, kj) = (r / (kh * kw), (r / kw) % kh, r % kw);
                        let plane = &image[ci * h * w..(ci + 1) * h * w];
                        for oy in 0..ho {
                            let iy = (oy * s + ki) as isize - ph as isize;
                            let dst = &mut row[oy * wo..(oy + 1) * wo];
                            if iy < 0 || iy >= h as isize {
                                dst.fill(0.0);
                                continue;
                            }
                            let src = &plane[iy as usize * w..(iy as usize + 1) * w];
                            for (ox, v) in dst.iter_mut().enumerate() {
                                let ix = (ox * s + kj) as isize - pw as isize;
                                *v = if ix < 0 || ix >= w as isize {
                                    0.0
                                } else {
                                    src[ix as usize]
                                };
                            }
                        }
                    });
            }
            let columns = if direct { image } else { &cols };
            faer::linalg::matmul::matmul(
                faer::MatMut::from_row_major_slice_mut(y, self.out_channels, pixels),
                faer::Accum::Replace,
                faer::MatRef::from_row_major_slice(&self.weight, self.out_channels, k),
                faer::MatRef::from_row_major_slice(columns, k, pixels),
                1.0,
                faer::Par::rayon(0),
            );
            y.par_chunks_mut(pixels)
                .zip(self.bias.par_iter())
                .for_each(|(channel, &bias)| {
                    channel.iter_mut().for_each(|v| *v = (*v + bias).max(0.0));
                });
        }
        Ok((
            CpuStorage::F32(out),
            Shape::from((n, self.out_channels, ho, wo)),
        ))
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

    /// The fused CPU op against candle's conv2d + bias + ReLU, for every kernel shape, stride
    /// and padding of the network, with random weights and inputs of both signs.
    #[test]
    fn fused_op_matches_candles_convolution() -> Result<()> {
        let dev = Device::Cpu;
        let varmap = candle_nn::VarMap::new();
        // Seeded weights and inputs (candle's own generator is not seedable), so the comparison
        // sees the same numbers on every run.
        let vb = npr_nets::SeededInit::var_builder(&varmap, 6, &dev);
        let randn = |name: &str, mean: f64, dims: &[usize]| {
            vb.get_with_hints(dims, name, candle_nn::Init::Randn { mean, stdev: 1.0 })
        };
        let x = randn("x", 0.0, &[2, 5, 13, 11])?;
        for (i, (kernel, stride, padding)) in [
            ((1, 1), 1, Padding::Valid),
            ((3, 3), 1, Padding::Valid),
            ((3, 3), 2, Padding::Valid),
            ((3, 3), 1, Padding::Same),
            ((5, 5), 1, Padding::Same),
            ((1, 7), 1, Padding::Same),
            ((7, 1), 1, Padding::Same),
            ((1, 3), 1, Padding::Same),
            ((3, 1), 1, Padding::Same),
        ]
        .into_iter()
        .enumerate()
        {
            // The first construction creates the variables; the statistics are then given a
            // spread (so the folded bias is not zero) and the layer is built again to fold them.
            ConvLayer::new(5, 7, kernel, stride, padding, vb.pp(format!("l{i}")))?;
            for (name, value) in [("beta", 0.3f32), ("mean", -0.2), ("var", 0.5)] {
                let var = varmap.data().lock().unwrap()[&format!("l{i}.{name}")].clone();
                let spread = randn(&format!("spread.l{i}.{name}"), 0.0, &[7])?;
                var.set(&spread.affine(0.1, value as f64)?.abs()?)?;
            }
            let layer = ConvLayer::new(5, 7, kernel, stride, padding, vb.pp(format!("l{i}")))?;
            let fused = layer.forward(&x)?;
            let composite = layer.forward_composite(&x)?;
            assert_eq!(fused.dims(), composite.dims(), "{kernel:?} stride {stride}");
            let diff = (fused - &composite)?.abs()?.max_all()?.to_scalar::<f32>()?;
            let scale = composite.abs()?.max_all()?.to_scalar::<f32>()?;
            assert!(
                scale > 0.0 && diff <= 1e-5 * scale,
                "{kernel:?}: {diff} of {scale}"
            );
        }
        Ok(())
    }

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
