//! Softmax over the neighbour axis of `#Q by k by C`, fused on the CPU.
//!
//! candle's composite `softmax(x, 1)` reduces over a middle axis and its backward pass goes
//! through max, exp, broadcast-divide and their reductions: measured on `2048 by 8 by 64` f32,
//! 10.8 ms forward and 134 ms forward + backward. These two loops do the same in one pass each.

use candle_core::{CpuStorage, CustomOp1, CustomOp2, DType, Layout, Result, Shape, Tensor};

/// `x  #Q by k by C` → `softmax_j(x[q, j, c])`, same shape. Fused for contiguous f32 on the
/// CPU; candle's composite softmax elsewhere (other devices, other dtypes).
pub fn neighbour_softmax(x: &Tensor) -> Result<Tensor> {
    if x.device().is_cpu() && x.dtype() == DType::F32 && x.rank() == 3 {
        x.contiguous()?.apply_op1(NeighbourSoftmax)
    } else {
        candle_nn::ops::softmax(x, 1)
    }
}

/// `(#Q, k, C)`.
type Dims3 = (usize, usize, usize);

/// Borrows a contiguous f32 CPU tensor's values and its `(#Q, k, C)`.
fn values<'a>(s: &'a CpuStorage, l: &Layout) -> Result<(&'a [f32], Dims3)> {
    let (CpuStorage::F32(v), Some((start, end))) = (s, l.contiguous_offsets()) else {
        candle_core::bail!("neighbour softmax needs a contiguous f32 tensor");
    };
    Ok((&v[start..end], l.shape().dims3()?))
}

struct NeighbourSoftmax;

impl CustomOp1 for NeighbourSoftmax {
    fn name(&self) -> &'static str {
        "neighbour-softmax"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let (x, (_, k, c)) = values(s, l)?;
        let mut y = vec![0f32; x.len()];
        let mut acc = vec![0f32; c];
        for (xq, yq) in x.chunks_exact(k * c).zip(y.chunks_exact_mut(k * c)) {
            acc.fill(f32::NEG_INFINITY);
            for row in xq.chunks_exact(c) {
                acc.iter_mut().zip(row).for_each(|(m, &v)| *m = m.max(v));
            }
            for (yr, xr) in yq.chunks_exact_mut(c).zip(xq.chunks_exact(c)) {
                for ((o, &v), &m) in yr.iter_mut().zip(xr).zip(&acc) {
                    *o = (v - m).exp();
                }
            }
            acc.fill(0.0);
            for row in yq.chunks_exact(c) {
                acc.iter_mut().zip(row).for_each(|(s, &v)| *s += v);
            }
            for row in yq.chunks_exact_mut(c) {
                row.iter_mut().zip(&acc).for_each(|(o, &s)| *o /= s);
            }
        }
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(&self, _: &Tensor, res: &Tensor, grad_res: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(res.apply_op2_no_bwd(
            &grad_res.contiguous()?,
            &NeighbourSoftmaxGrad,
        )?))
    }
}

/// `(y, g)` → `y ⊙ (g − Σ_j y ⊙ g)`, the softmax's vector-Jacobian product.
struct NeighbourSoftmaxGrad;

impl CustomOp2 for NeighbourSoftmaxGrad {
    fn name(&self) -> &'static str {
        "neighbour-softmax-grad"
    }

    fn cpu_fwd(
        &self,
        ys: &CpuStorage,
        yl: &Layout,
        gs: &CpuStorage,
        gl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (y, (_, k, c)) = values(ys, yl)?;
        let (g, dims) = values(gs, gl)?;
        if dims != yl.shape().dims3()? {
            candle_core::bail!(
                "neighbour softmax gradient of shape {dims:?} for {:?}",
                yl.shape()
            );
        }
        let mut dx = vec![0f32; y.len()];
        let mut dot = vec![0f32; c];
        for ((yq, gq), dq) in y
            .chunks_exact(k * c)
            .zip(g.chunks_exact(k * c))
            .zip(dx.chunks_exact_mut(k * c))
        {
            dot.fill(0.0);
            for (yr, gr) in yq.chunks_exact(c).zip(gq.chunks_exact(c)) {
                for ((d, &a), &b) in dot.iter_mut().zip(yr).zip(gr) {
                    *d += a * b;
                }
            }
            for ((dr, yr), gr) in dq
                .chunks_exact_mut(c)
                .zip(yq.chunks_exact(c))
                .zip(gq.chunks_exact(c))
            {
                for (((o, &a), &b), &d) in dr.iter_mut().zip(yr).zip(gr).zip(&dot) {
                    *o = a * (b - d);
                }
            }
        }
        Ok((CpuStorage::F32(dx), yl.shape().clone()))
    }
}
