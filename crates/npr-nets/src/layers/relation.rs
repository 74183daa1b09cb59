//! The relation of vector attention, `δ_qj − ψ_j + φ_q`, fused on the CPU.
//!
//! Composed from candle ops, the query term is a broadcast over the neighbour axis whose
//! backward pass is a strided reduction (`sum_keepdim` over the middle axis): a twentieth of a
//! training step after the other fusions (perf, docs/benchmarks.md). Here the backward pass
//! sums each query's k rows directly.

use candle_core::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::host;

/// `δ  #Q by k by C`, `keys  #Q by k by C`, `query  #Q by C` (one per query) or `1 by C`
/// (shared by all) → `δ − keys + query`, `#Q by k by C`. One op for f32 on the CPU; candle's
/// composite ops elsewhere.
pub fn neighbour_relation(delta: &Tensor, keys: &Tensor, query: &Tensor) -> Result<Tensor> {
    let (q, _, c) = delta.dims3()?;
    let (rows, width) = query.dims2()?;
    if keys.dims() != delta.dims() || width != c || (rows != q && rows != 1) {
        candle_core::bail!(
            "neighbour relation needs δ and keys of one #Q by k by C shape and a #Q or 1 by C query, got {:?}, {:?} and {:?}",
            delta.dims(),
            keys.dims(),
            query.dims()
        );
    }
    if host::fused(delta) && host::fused(keys) && host::fused(query) {
        delta
            .contiguous()?
            .apply_op3(&keys.contiguous()?, &query.contiguous()?, NeighbourRelation)
    } else {
        delta.sub(keys)?.broadcast_add(&query.unsqueeze(1)?)
    }
}

struct NeighbourRelation;

impl CustomOp3 for NeighbourRelation {
    fn name(&self) -> &'static str {
        "neighbour-relation"
    }

    fn cpu_fwd(
        &self,
        ds: &CpuStorage,
        dl: &Layout,
        ks: &CpuStorage,
        kl: &Layout,
        qs: &CpuStorage,
        ql: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (_, k, c) = dl.shape().dims3()?;
        let d = host::values(ds, dl, "neighbour relation δ")?;
        let keys = host::values(ks, kl, "neighbour relation keys")?;
        let query = host::values(qs, ql, "neighbour relation query")?;
        let shared = ql.shape().dims2()?.0 == 1;
        let mut out = vec![0f32; d.len()];
        let per_task = host::rows_per_task(k * c);
        out.par_chunks_mut(per_task * k * c)
            .zip(d.par_chunks(per_task * k * c))
            .zip(keys.par_chunks(per_task * k * c))
            .enumerate()
            .for_each(|(task, ((out, d), keys))| {
                for (i, ((oq, dq), kq)) in out
                    .chunks_exact_mut(k * c)
                    .zip(d.chunks_exact(k * c))
                    .zip(keys.chunks_exact(k * c))
                    .enumerate()
                {
                    let row = if shared { 0 } else { task * per_task + i };
                    let qr = &query[row * c..(row + 1) * c];
                    for ((or, dr), kr) in oq
                        .chunks_exact_mut(c)
                        .zip(dq.chunks_exact(c))
                        .zip(kq.chunks_exact(c))
                    {
                        for (((o, &dv), &kv), &qv) in or.iter_mut().zip(dr).zip(kr).zip(qr) {
                            *o = dv - kv + qv;
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(out), dl.shape().clone()))
    }

    fn bwd(
        &self,
        delta: &Tensor,
        keys: &Tensor,
        query: &Tensor,
        _: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (q, k, c) = delta.dims3()?;
        let shared = query.dim(0)? == 1;
        let grad = grad.contiguous()?;
        let dkeys = keys.track_op().then(|| grad.neg()).transpose()?;
        let dquery = query
            .track_op()
            .then(|| {
                host::with_values(&grad, "neighbour relation gradient", |g| {
                    if shared {
                        host::column_sums(g, c)
                    } else {
                        let mut sums = vec![0f32; q * c];
                        sums.par_chunks_mut(c)
                            .zip(g.par_chunks(k * c))
                            .with_min_len(host::rows_per_task(k * c))
                            .for_each(|(s, gq)| {
                                for row in gq.chunks_exact(c) {
                                    s.iter_mut().zip(row).for_each(|(s, v)| *s += v);
                                }
                            });
                        sums
                    }
                })
                .and_then(|sums| host::tensor(sums, query.shape()))
            })
            .transpose()?;
        Ok((delta.track_op().then_some(grad), dkeys, dquery))
    }
}
