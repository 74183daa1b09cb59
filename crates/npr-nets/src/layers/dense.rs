//! A fully connected layer, `y = x Wᵀ + b`, optionally followed by ReLU, fused on the CPU.

use candle_core::{CpuStorage, CustomOp3, Layout, Module, Result, Shape, Tensor};
use candle_nn::{Init, VarBuilder};
use rayon::prelude::*;

use super::host::{self, Mat};
use super::{broadcast_rows, on_rows};

/// A fully connected layer with bias: `x  … by in` → `… by out`.
///
/// Parameters: `weight  out by in`, `bias  out`, both uniform in `±1/√in` (PyTorch's default,
/// Kaiming-uniform with a = √5) or zero for [`Dense::zeroed`].
///
/// On f32 CPU tensors the layer is one op (a `CustomOp3` of x, W and b) whose backward pass
/// writes dx = g W, dW = gᵀ x and db = Σ_rows g directly, skipping the gradients of arguments
/// that depend on no variable; [`Dense::forward_relu`] folds a following ReLU into it (its mask
/// is the output's sign). Other devices run candle's composite ops.
#[derive(Clone, Debug)]
pub struct Dense {
    weight: Tensor,
    bias: Tensor,
}

impl Dense {
    /// A layer with PyTorch's default initialization.
    pub fn new(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        let bound = 1.0 / (in_dim as f64).sqrt();
        let init = Init::Uniform {
            lo: -bound,
            up: bound,
        };
        Ok(Self {
            weight: vb.get_with_hints((out_dim, in_dim), "weight", init)?,
            bias: vb.get_with_hints(out_dim, "bias", init)?,
        })
    }

    /// A layer whose weight and bias start at zero (an output head that starts at its residual).
    pub fn zeroed(in_dim: usize, out_dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            weight: vb.get_with_hints((out_dim, in_dim), "weight", Init::Const(0.0))?,
            bias: vb.get_with_hints(out_dim, "bias", Init::Const(0.0))?,
        })
    }

    /// `ReLU(x Wᵀ + b)`: `x  … by in` → `… by out`.
    pub fn forward_relu(&self, x: &Tensor) -> Result<Tensor> {
        self.apply(x, true)
    }

    fn apply(&self, x: &Tensor, relu: bool) -> Result<Tensor> {
        on_rows(x, |x| {
            if host::fused(x) && host::fused(&self.weight) {
                x.contiguous()?.apply_op3(
                    &self.weight.contiguous()?,
                    &self.bias.contiguous()?,
                    DenseOp { relu },
                )
            } else {
                let y = x
                    .matmul(&self.weight.t()?)?
                    .add(&broadcast_rows(&self.bias, x.dim(0)?)?)?;
                if relu { y.relu() } else { Ok(y) }
            }
        })
    }
}

impl Module for Dense {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.apply(x, false)
    }
}

/// `(x  m by in, W  out by in, b  out)` → `y  m by out`, ReLU'd when `relu`.
struct DenseOp {
    relu: bool,
}

impl CustomOp3 for DenseOp {
    fn name(&self) -> &'static str {
        if self.relu { "dense-relu" } else { "dense" }
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        ws: &CpuStorage,
        wl: &Layout,
        bs: &CpuStorage,
        bl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (m, d_in) = xl.shape().dims2()?;
        let (d_out, w_in) = wl.shape().dims2()?;
        if w_in != d_in || bl.shape().dims1()? != d_out {
            candle_core::bail!(
                "dense layer: input {:?}, weight {:?}, bias {:?}",
                xl.shape(),
                wl.shape(),
                bl.shape()
            );
        }
        let x = host::values(xs, xl, "dense layer input")?;
        let w = host::values(ws, wl, "dense layer weight")?;
        let b = host::values(bs, bl, "dense layer bias")?;
        // The bias is written first and the product accumulated onto it: no zero-filled buffer.
        let mut y = Vec::with_capacity(m * d_out);
        (0..m).for_each(|_| y.extend_from_slice(b));
        host::matmul(
            &mut y,
            true,
            Mat::rows(x, m, d_in),
            Mat::transpose_of(w, d_in, d_out),
            true,
        );
        if self.relu {
            y.par_chunks_mut(host::rows_per_task(1))
                .for_each(|c| c.iter_mut().for_each(|v| *v = v.max(0.0)));
        }
        Ok((CpuStorage::F32(y), Shape::from((m, d_out))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        y: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (m, d_in) = x.dims2()?;
        let d_out = w.dim(0)?;
        let g = if self.relu {
            super::relu::relu_mask(grad, y)?
        } else {
            grad.contiguous()?
        };
        let (dx, dw, db) = host::with_values(&g, "dense layer gradient", |g| {
            let dx = x.track_op().then(|| {
                host::with_values(w, "dense layer weight", |w| {
                    let mut dx = vec![0f32; m * d_in];
                    host::matmul(
                        &mut dx,
                        false,
                        Mat::rows(g, m, d_out),
                        Mat::rows(w, d_out, d_in),
                        true,
                    );
                    dx
                })
            });
            let dw = w.track_op().then(|| {
                host::with_values(x, "dense layer input", |x| {
                    host::sum_over_row_blocks(g, d_out, d_out * d_in, |i, g_rows, partial| {
                        let rows = g_rows.len() / d_out;
                        let start = i * host::ROW_BLOCK * d_in;
                        let x_rows = &x[start..start + rows * d_in];
                        host::matmul(
                            partial,
                            false,
                            Mat::transpose_of(g_rows, d_out, rows),
                            Mat::rows(x_rows, rows, d_in),
                            false,
                        );
                    })
                })
            });
            let db = b.track_op().then(|| host::column_sums(g, d_out));
            (dx, dw, db)
        })?;
        Ok((
            dx.transpose()?
                .map(|v| host::tensor(v, (m, d_in)))
                .transpose()?,
            dw.transpose()?
                .map(|v| host::tensor(v, (d_out, d_in)))
                .transpose()?,
            db.map(|v| host::tensor(v, d_out)).transpose()?,
        ))
    }
}
