//! ReLU with a one-pass backward on the CPU.
//!
//! candle's `relu` backward builds its mask from `ge`, `to_dtype` and a `mul` on fresh
//! buffers; here the gradient is one pass over the output's sign.

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::host;

/// `max(x, 0)`, same shape; one op forward and backward for f32 on the CPU, candle's `relu`
/// elsewhere.
pub fn relu(x: &Tensor) -> Result<Tensor> {
    if host::fused(x) {
        x.contiguous()?.apply_op1(Relu)
    } else {
        x.relu()
    }
}

struct Relu;

impl CustomOp1 for Relu {
    fn name(&self) -> &'static str {
        "relu"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = host::values(s, l, "ReLU input")?;
        let y: Vec<f32> = x
            .par_iter()
            .with_min_len(host::rows_per_task(1))
            .map(|v| v.max(0.0))
            .collect();
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(&self, _: &Tensor, y: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(relu_mask(grad, y)?))
    }
}

/// `g ⊙ [y > 0]`: the gradient through a ReLU whose output is `y` (same shape as `g`).
pub(crate) fn relu_mask(g: &Tensor, y: &Tensor) -> Result<Tensor> {
    let masked = host::with_values(g, "ReLU gradient", |g| {
        host::with_values(y, "ReLU output", |y| {
            g.par_iter()
                .zip(y)
                .with_min_len(host::rows_per_task(1))
                .map(|(&g, &y)| if y > 0.0 { g } else { 0.0 })
                .collect::<Vec<f32>>()
        })
    })??;
    host::tensor(masked, g.shape())
}
