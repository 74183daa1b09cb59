//! The convolutions of ResNet-18 as one matrix product over an im2col buffer, forward and
//! backward, on the CPU.
//!
//! Why: candle's CPU `conv2d` backward takes the input gradient through `conv_transpose2d`,
//! a direct loop, which made a training step ≈ 3× slower than PyTorch's (docs in
//! `crate::classifier`'s training module). Here `y = W · cols(x)` with
//! `cols  C_in·k·k by N·H_o·W_o` and `W  C_out by C_in·k·k` is a single candle matmul (its
//! gemm), so the backward is two products (`dW = dy · colsᵀ`, `dcols = Wᵀ · dy`) and a
//! col2im scatter. The product comes out as `C_out by N by H_o by W_o`, which the network sees
//! as the transposed view `N by C_out by H_o by W_o`: candle's batch norm transposes it back,
//! so no copy is made between a convolution and its batch norm.
//!
//! Determinism: im2col copies; col2im sums each input pixel's contributions in a fixed order
//! (kernel row, kernel column, output position) inside one task per image plane, so results do
//! not depend on the thread count.

use candle_core::{CpuStorage, CustomOp1, Layout, Module, Result, Shape, Tensor};
use candle_nn::VarBuilder;
use rayon::prelude::*;

/// A bias-free square convolution `C_in → C_out` with kernel k, stride and zero padding.
///
/// Checkpoint name: `weight`, `C_out by C_in by k by k` (PyTorch's layout), Kaiming-normal for
/// ReLU.
#[derive(Clone, Debug)]
pub struct Conv {
    weight: Tensor,
    kernel: usize,
    stride: usize,
    padding: usize,
}

impl Conv {
    /// A `kernel by kernel` convolution from `in_channels` to `out_channels`.
    pub fn new(
        in_channels: usize,
        out_channels: usize,
        kernel: usize,
        stride: usize,
        padding: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        let weight = vb.get_with_hints(
            (out_channels, in_channels, kernel, kernel),
            "weight",
            candle_nn::init::DEFAULT_KAIMING_NORMAL,
        )?;
        Ok(Self {
            weight,
            kernel,
            stride,
            padding,
        })
    }
}

impl Module for Conv {
    /// `x  N by C_in by H by W` (any strides) → `N by C_out by H_o by W_o`,
    /// `H_o = (H + 2·padding − k) / stride + 1`, laid out `C_out by N by H_o by W_o` in memory.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (n, c, h, w) = x.dims4()?;
        let (c_out, c_in, _, _) = self.weight.dims4()?;
        if c != c_in {
            candle_core::bail!("convolution of {c_in} input channels given {c} channels");
        }
        let geometry = Geometry::new(n, c, h, w, self.kernel, self.stride, self.padding)?;
        let cols = x.apply_op1(Im2Col(geometry))?;
        let y = self
            .weight
            .reshape((c_out, c * self.kernel * self.kernel))?
            .matmul(&cols)?;
        y.reshape((c_out, n, geometry.ho, geometry.wo))?
            .transpose(0, 1)
    }
}

/// The shapes of one convolution.
#[derive(Clone, Copy, Debug)]
struct Geometry {
    n: usize,
    c: usize,
    h: usize,
    w: usize,
    k: usize,
    stride: usize,
    pad: usize,
    ho: usize,
    wo: usize,
}

impl Geometry {
    fn new(
        n: usize,
        c: usize,
        h: usize,
        w: usize,
        k: usize,
        stride: usize,
        pad: usize,
    ) -> Result<Self> {
        if h + 2 * pad < k || w + 2 * pad < k || stride == 0 {
            candle_core::bail!(
                "a {k}×{k} convolution (stride {stride}, padding {pad}) cannot run on a {h}×{w} map"
            );
        }
        Ok(Self {
            n,
            c,
            h,
            w,
            k,
            stride,
            pad,
            ho: (h + 2 * pad - k) / stride + 1,
            wo: (w + 2 * pad - k) / stride + 1,
        })
    }

    /// Columns of the im2col matrix: one per output pixel of every image.
    fn positions(&self) -> usize {
        self.n * self.ho * self.wo
    }

    /// The input coordinate of output coordinate `o` under kernel tap `t`, if inside `0..len`.
    fn source(&self, o: usize, t: usize, len: usize) -> Option<usize> {
        (o * self.stride + t)
            .checked_sub(self.pad)
            .filter(|&i| i < len)
    }
}

/// `x  N by C by H by W` → `cols  C·k·k by N·H_o·W_o`, row `(c·k + ky)·k + kx`, column
/// `(n·H_o + oy)·W_o + ox` holding `x[n, c, oy·stride − pad + ky, ox·stride − pad + kx]` (0 in
/// the padding). Backward: [`Col2Im`].
struct Im2Col(Geometry);

impl CustomOp1 for Im2Col {
    fn name(&self) -> &'static str {
        "im2col"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let g = self.0;
        let CpuStorage::F32(x) = storage else {
            candle_core::bail!("im2col needs an f32 tensor");
        };
        let [sn, sc, sy, sx]: [usize; 4] = layout
            .stride()
            .try_into()
            .map_err(|_| candle_core::Error::Msg("im2col needs a 4-d input".into()))?;
        let start = layout.start_offset();
        let m = g.positions();
        let mut cols = vec![0f32; g.c * g.k * g.k * m];
        cols.par_chunks_mut(m).enumerate().for_each(|(r, row)| {
            let (c, ky, kx) = (r / (g.k * g.k), r / g.k % g.k, r % g.k);
            for n in 0..g.n {
                let image = start + n * sn + c * sc;
                for oy in 0..g.ho {
                    let Some(iy) = g.source(oy, ky, g.h) else {
                        continue;
                    };
                    let out = &mut row[(n * g.ho + oy) * g.wo..(n * g.ho + oy + 1) * g.wo];
                    for (ox, v) in out.iter_mut().enumerate() {
                        if let Some(ix) = g.source(ox, kx, g.w) {
                            *v = x[image + iy * sy + ix * sx];
                        }
                    }
                }
            }
        });
        Ok((CpuStorage::F32(cols), Shape::from((g.c * g.k * g.k, m))))
    }

    fn bwd(&self, _arg: &Tensor, _res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(
            grad_res.contiguous()?.apply_op1_no_bwd(&Col2Im(self.0))?,
        ))
    }
}

/// The adjoint of [`Im2Col`]: `dcols  C·k·k by N·H_o·W_o` (contiguous) → `dx  N by C by H by W`,
/// each input pixel the sum of the entries that copied it.
struct Col2Im(Geometry);

impl CustomOp1 for Col2Im {
    fn name(&self) -> &'static str {
        "col2im"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let g = self.0;
        let (CpuStorage::F32(all), Some((begin, end))) = (storage, layout.contiguous_offsets())
        else {
            candle_core::bail!("col2im needs a contiguous f32 tensor");
        };
        let cols = &all[begin..end];
        let m = g.positions();
        let mut dx = vec![0f32; g.n * g.c * g.h * g.w];
        dx.par_chunks_mut(g.h * g.w)
            .enumerate()
            .for_each(|(plane, out)| {
                let (n, c) = (plane / g.c, plane % g.c);
                for ky in 0..g.k {
                    for kx in 0..g.k {
                        let row = &cols[((c * g.k + ky) * g.k + kx) * m..][..m];
                        for oy in 0..g.ho {
                            let Some(iy) = g.source(oy, ky, g.h) else {
                                continue;
                            };
                            let src = &row[(n * g.ho + oy) * g.wo..][..g.wo];
                            for (ox, v) in src.iter().enumerate() {
                                if let Some(ix) = g.source(ox, kx, g.w) {
                                    out[iy * g.w + ix] += v;
                                }
                            }
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(dx), Shape::from((g.n, g.c, g.h, g.w))))
    }
}
