//! Normalization over channels (LayerNorm) or over the points of one input (instance statistics).

use candle_core::{CpuStorage, CustomOp3, D, Layout, Module, Result, Shape, Tensor};
use candle_nn::{Init, VarBuilder};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::host;
use super::{broadcast_rows, on_rows};

/// Which statistics a [`Norm`] uses.
///
/// The authors use BatchNorm with batch size 1 and never switch to eval mode, so its statistics
/// are those of the current input over its points: [`NormKind::Instance`] reproduces that.
/// [`NormKind::Layer`] (the default) normalizes each point over its channels instead: it does not
/// couple points, so a point's output does not depend on which other points were sampled, and it
/// stays defined for the tiny sets of the last levels.
///
/// Measured on the Fox overfit (`tests/overfit.rs`, small configuration, Adam 1e-3, seed 42,
/// mean squared per-coordinate vertex error on the unit cube, starting at 9.9e-4 / 9.6e-4):
///
/// | variant, steps     | `Layer`          | `Instance`       |
/// |--------------------|------------------|------------------|
/// | vertex, 200        | 1.28e-5 (77×)    | 2.94e-6 (336×)   |
/// | Jacobian, 300      | 1.32e-5 (73×)    | 1.33e-5 (73×)    |
///
/// (Both columns with candle's composite softmax; with the fused softmax (now [`super::neighbour_attention`])
/// round-off moves the `Layer` results to 9.93e-6 (99×) and 1.29e-5 (75×).)
///
/// Instance statistics converge faster early on (Jacobian, 25 steps: 1.4e-4 against 7.0e-4) and
/// further on the vertex variant; one pose says nothing about generalization across poses, so
/// the default stays `Layer` until a multi-pose run decides.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum NormKind {
    /// LayerNorm: per point, over its channels.
    #[default]
    Layer,
    /// Per channel, over the points (BatchNorm with batch 1 in train mode).
    Instance,
}

/// Normalization with a learned affine map: `x  … by C` → same shape.
///
/// Parameters: `gamma  C` (ones), `beta  C` (zeros).
///
/// [`NormKind::Layer`] on f32 CPU tensors is one op (forward and a backward pass that writes
/// dx, dγ and dβ directly); the rest runs candle's composite ops.
#[derive(Clone, Debug)]
pub struct Norm {
    kind: NormKind,
    gamma: Tensor,
    beta: Tensor,
}

const EPS: f64 = 1e-5;

impl Norm {
    /// A normalization of `dim` channels.
    pub fn new(kind: NormKind, dim: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            kind,
            gamma: vb.get_with_hints(dim, "gamma", Init::Const(1.0))?,
            beta: vb.get_with_hints(dim, "beta", Init::Const(0.0))?,
        })
    }
}

impl Module for Norm {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        on_rows(x, |x| {
            let n = x.dim(0)?;
            if self.kind == NormKind::Layer && host::fused(x) && host::fused(&self.gamma) {
                return x.contiguous()?.apply_op3(
                    &self.gamma.contiguous()?,
                    &self.beta.contiguous()?,
                    LayerNormOp,
                );
            }
            let normalized = match self.kind {
                NormKind::Layer => {
                    let centred = x.broadcast_sub(&x.mean_keepdim(D::Minus1)?)?;
                    let var = centred.sqr()?.mean_keepdim(D::Minus1)?;
                    centred.broadcast_div(&(var + EPS)?.sqrt()?)?
                }
                NormKind::Instance => {
                    // Column means as a matmul with a ones row: see `broadcast_rows`.
                    let ones = Tensor::ones((1, n), x.dtype(), x.device())?;
                    let mean = (ones.matmul(x)? / n as f64)?;
                    let centred = x.sub(&broadcast_rows(&mean, n)?)?;
                    let var = (ones.matmul(&centred.sqr()?)? / n as f64)?;
                    centred.div(&broadcast_rows(&(var + EPS)?.sqrt()?, n)?)?
                }
            };
            normalized
                .mul(&broadcast_rows(&self.gamma, n)?)?
                .add(&broadcast_rows(&self.beta, n)?)
        })
    }
}

/// `(x  n by C, γ  C, β  C)` → `(x − μ) / √(σ² + ε) ⊙ γ + β` per row.
struct LayerNormOp;

/// `x̂ = (x − μ) r` of one row, and `r = 1 / √(σ² + ε)`.
fn normalize_row(x: &[f32], out: &mut [f32]) -> f32 {
    let c = x.len() as f32;
    let mean = x.iter().sum::<f32>() / c;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / c;
    let r = 1.0 / (var + EPS as f32).sqrt();
    out.iter_mut().zip(x).for_each(|(o, v)| *o = (v - mean) * r);
    r
}

impl CustomOp3 for LayerNormOp {
    fn name(&self) -> &'static str {
        "layer-norm"
    }

    fn cpu_fwd(
        &self,
        xs: &CpuStorage,
        xl: &Layout,
        gs: &CpuStorage,
        gl: &Layout,
        bs: &CpuStorage,
        bl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (_, c) = xl.shape().dims2()?;
        if gl.shape().dims1()? != c || bl.shape().dims1()? != c {
            candle_core::bail!(
                "layer norm: input {:?}, gamma {:?}, beta {:?}",
                xl.shape(),
                gl.shape(),
                bl.shape()
            );
        }
        let x = host::values(xs, xl, "layer norm input")?;
        let gamma = host::values(gs, gl, "layer norm gamma")?;
        let beta = host::values(bs, bl, "layer norm beta")?;
        let mut y = vec![0f32; x.len()];
        let task = host::rows_per_task(c) * c;
        y.par_chunks_mut(task)
            .zip(x.par_chunks(task))
            .for_each(|(y, x)| {
                for (yr, xr) in y.chunks_exact_mut(c).zip(x.chunks_exact(c)) {
                    normalize_row(xr, yr);
                    for ((o, g), b) in yr.iter_mut().zip(gamma).zip(beta) {
                        *o = *o * g + b;
                    }
                }
            });
        Ok((CpuStorage::F32(y), xl.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        beta: &Tensor,
        _: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (n, c) = x.dims2()?;
        // dx = r (gγ − mean(gγ) − x̂ mean(gγ ⊙ x̂)); dγ = Σ_rows g ⊙ x̂; dβ = Σ_rows g, the
        // column sums per fixed block of rows, added in block order.
        let (dx, partials) = host::with_values(x, "layer norm input", |x| {
            host::with_values(gamma, "layer norm gamma", |gamma| {
                host::with_values(grad, "layer norm gradient", |g| {
                    let mut dx = vec![0f32; x.len()];
                    let block = host::ROW_BLOCK * c;
                    let partials: Vec<Vec<f32>> = dx
                        .par_chunks_mut(block)
                        .zip(x.par_chunks(block))
                        .zip(g.par_chunks(block))
                        .map(|((dx, x), g)| {
                            let mut partial = vec![0f32; 2 * c];
                            let mut xhat = vec![0f32; c];
                            let mut gg = vec![0f32; c];
                            for ((dxr, xr), gr) in dx
                                .chunks_exact_mut(c)
                                .zip(x.chunks_exact(c))
                                .zip(g.chunks_exact(c))
                            {
                                let r = normalize_row(xr, &mut xhat);
                                let (dgamma, dbeta) = partial.split_at_mut(c);
                                for (((dg, db), &gv), &xh) in
                                    dgamma.iter_mut().zip(dbeta).zip(gr).zip(&xhat)
                                {
                                    *dg += gv * xh;
                                    *db += gv;
                                }
                                gg.iter_mut()
                                    .zip(gr)
                                    .zip(gamma)
                                    .for_each(|((o, &gv), &ga)| *o = gv * ga);
                                let mean_gg = gg.iter().sum::<f32>() / c as f32;
                                let mean_ggx =
                                    gg.iter().zip(&xhat).map(|(a, b)| a * b).sum::<f32>()
                                        / c as f32;
                                for ((o, &a), &xh) in dxr.iter_mut().zip(&gg).zip(&xhat) {
                                    *o = r * (a - mean_gg - xh * mean_ggx);
                                }
                            }
                            partial
                        })
                        .collect();
                    (dx, partials)
                })
            })
        })???;
        let mut sums = host::add_in_block_order(&partials, 2 * c);
        let dbeta = sums.split_off(c);
        Ok((
            x.track_op().then(|| host::tensor(dx, (n, c))).transpose()?,
            gamma
                .track_op()
                .then(|| host::tensor(sums, c))
                .transpose()?,
            beta.track_op()
                .then(|| host::tensor(dbeta, c))
                .transpose()?,
        ))
    }
}
