//! The attention-weighted sum over the neighbour axis, `Σ_j softmax_j(L) ⊙ V`, fused on the CPU.
//!
//! Every attention of the networks ends in it. Composed from candle ops it is a softmax over
//! a middle axis, a product and a sum over that axis (a strided reduction): three full-size
//! buffers forward, more backward, and the reduction alone took a seventh of a training step
//! (perf, docs/benchmarks.md). Here the forward pass is one loop per query and the backward pass
//! another, using `∂/∂L = w ⊙ g ⊙ (V − y)` (the softmax's Jacobian contracted with `y = Σ_j w V`),
//! so no reduction is repeated.

use std::sync::OnceLock;

use candle_core::{CpuStorage, CustomOp2, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::{exp, host};

/// `L  #Q by k by C` logits, `V  #Q by k by C` values →
/// `y  #Q by C`, `y[q, c] = Σ_j softmax_j(L[q, ·, c])[j] · V[q, j, c]` (softmax per channel over
/// the k neighbours). One op for f32 on the CPU; candle's composite ops elsewhere.
pub fn neighbour_attention(logits: &Tensor, values: &Tensor) -> Result<Tensor> {
    if logits.dims() != values.dims() || logits.rank() != 3 {
        candle_core::bail!(
            "neighbour attention needs logits and values of one #Q by k by C shape, got {:?} and {:?}",
            logits.dims(),
            values.dims()
        );
    }
    if host::fused(logits) && host::fused(values) {
        logits.contiguous()?.apply_op2(
            &values.contiguous()?,
            NeighbourAttention {
                weights: OnceLock::new(),
            },
        )
    } else {
        candle_nn::ops::softmax(logits, 1)?.mul(values)?.sum(1)
    }
}

/// Keeps the softmax weights of its forward pass for the backward pass (the softmax output a
/// composite graph would keep too).
struct NeighbourAttention {
    weights: OnceLock<Vec<f32>>,
}

impl CustomOp2 for NeighbourAttention {
    fn name(&self) -> &'static str {
        "neighbour-attention"
    }

    fn cpu_fwd(
        &self,
        ls: &CpuStorage,
        ll: &Layout,
        vs: &CpuStorage,
        vl: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (q, k, c) = ll.shape().dims3()?;
        let l = host::values(ls, ll, "neighbour attention logits")?;
        let v = host::values(vs, vl, "neighbour attention values")?;
        let mut w = vec![0f32; l.len()];
        let mut y = vec![0f32; q * c];
        let per_task = host::rows_per_task(k * c);
        w.par_chunks_mut(per_task * k * c)
            .zip(y.par_chunks_mut(per_task * c))
            .zip(l.par_chunks(per_task * k * c))
            .zip(v.par_chunks(per_task * k * c))
            .for_each(|(((w, y), l), v)| {
                let mut acc = vec![0f32; c];
                for (((wq, yq), lq), vq) in w
                    .chunks_exact_mut(k * c)
                    .zip(y.chunks_exact_mut(c))
                    .zip(l.chunks_exact(k * c))
                    .zip(v.chunks_exact(k * c))
                {
                    acc.fill(f32::NEG_INFINITY);
                    for row in lq.chunks_exact(c) {
                        acc.iter_mut().zip(row).for_each(|(m, &x)| *m = m.max(x));
                    }
                    for (wr, lr) in wq.chunks_exact_mut(c).zip(lq.chunks_exact(c)) {
                        for ((o, &x), &m) in wr.iter_mut().zip(lr).zip(&acc) {
                            *o = x - m;
                        }
                    }
                    exp::exp_nonpositive_in_place(wq);
                    acc.fill(0.0);
                    for row in wq.chunks_exact(c) {
                        acc.iter_mut().zip(row).for_each(|(s, &x)| *s += x);
                    }
                    acc.iter_mut().for_each(|s| *s = 1.0 / *s);
                    for (wr, vr) in wq.chunks_exact_mut(c).zip(vq.chunks_exact(c)) {
                        for (((o, yc), &vc), &inv) in
                            wr.iter_mut().zip(yq.iter_mut()).zip(vr).zip(&acc)
                        {
                            *o *= inv;
                            *yc += *o * vc;
                        }
                    }
                }
            });
        // A second forward of the same op value cannot happen (candle builds one per call).
        let _ = self.weights.set(w);
        Ok((CpuStorage::F32(y), Shape::from((q, c))))
    }

    fn bwd(
        &self,
        logits: &Tensor,
        values: &Tensor,
        y: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let Some(w) = self.weights.get() else {
            candle_core::bail!("neighbour attention: backward pass without a CPU forward pass");
        };
        let (_, k, c) = logits.dims3()?;
        let (want_l, want_v) = (logits.track_op(), values.track_op());
        let grads = host::with_values(grad, "neighbour attention gradient", |g| {
            host::with_values(y, "neighbour attention output", |y| {
                host::with_values(values, "neighbour attention values", |v| {
                    // Both are computed: the logits' gradient needs the values' anyway.
                    let mut dl = vec![0f32; w.len()];
                    let mut dv = vec![0f32; w.len()];
                    let per_task = host::rows_per_task(k * c);
                    let task = per_task * k * c;
                    dv.par_chunks_mut(task)
                        .zip(dl.par_chunks_mut(task))
                        .zip(w.par_chunks(task))
                        .zip(v.par_chunks(task))
                        .zip(g.par_chunks(per_task * c))
                        .zip(y.par_chunks(per_task * c))
                        .for_each(|(((((dv, dl), w), v), g), y)| {
                            for (((((dvq, dlq), wq), vq), gq), yq) in dv
                                .chunks_exact_mut(k * c)
                                .zip(dl.chunks_exact_mut(k * c))
                                .zip(w.chunks_exact(k * c))
                                .zip(v.chunks_exact(k * c))
                                .zip(g.chunks_exact(c))
                                .zip(y.chunks_exact(c))
                            {
                                for (((dvr, dlr), wr), vr) in dvq
                                    .chunks_exact_mut(c)
                                    .zip(dlq.chunks_exact_mut(c))
                                    .zip(wq.chunks_exact(c))
                                    .zip(vq.chunks_exact(c))
                                {
                                    for (((((dvc, dlc), &wc), &vc), &gc), &yc) in dvr
                                        .iter_mut()
                                        .zip(dlr.iter_mut())
                                        .zip(wr)
                                        .zip(vr)
                                        .zip(gq)
                                        .zip(yq)
                                    {
                                        *dvc = wc * gc;
                                        *dlc = *dvc * (vc - yc);
                                    }
                                }
                            }
                        });
                    (want_l.then_some(dl), want_v.then_some(dv))
                })
            })
        })???;
        let shape = logits.shape();
        Ok((
            grads.0.map(|v| host::tensor(v, shape)).transpose()?,
            grads.1.map(|v| host::tensor(v, shape)).transpose()?,
        ))
    }
}
