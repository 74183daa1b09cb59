//! CPU kernels shared by the fused layers ([`super::Dense`], [`super::Norm`],
//! [`super::neighbour_attention`], [`super::relu`]): borrowing f32 values, matrix products
//! through faer, and row-parallel loops.
//!
//! Why fused layers at all: every candle op allocates its output and adds nodes (and gradient
//! accumulations) to the graph; a `Dense` was a matmul, a ones-vector matmul for the bias and an
//! add, forward and backward. docs/benchmarks.md ("Fused layers") measures what fusing buys.
//!
//! Determinism: results never depend on the thread count. Products split over output blocks
//! only (faer's parallel product); reductions over rows (weight and bias gradients, LayerNorm's
//! affine gradients) sum fixed-size row blocks in parallel and then add the partial sums in
//! block order, whatever the number of threads.

use candle_core::{CpuStorage, DType, Device, Layout, Result, Shape, Storage, Tensor};
use rayon::prelude::*;

/// Rows per block of a reduction over rows: fixed, so sums do not depend on the thread count.
pub(crate) const ROW_BLOCK: usize = 1024;

/// Whether a tensor takes the fused CPU path (f32 on the CPU); elsewhere layers fall back to
/// candle's composite ops, which every backend has.
pub(crate) fn fused(t: &Tensor) -> bool {
    t.device().is_cpu() && t.dtype() == DType::F32
}

/// Borrows the values of a contiguous f32 CPU storage.
pub(crate) fn values<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> Result<&'a [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((start, end))) => Ok(&v[start..end]),
        _ => candle_core::bail!("{what} needs a contiguous f32 CPU tensor"),
    }
}

/// Runs `f` on the values of `t` (made contiguous first), an f32 CPU tensor.
pub(crate) fn with_values<R>(t: &Tensor, what: &str, f: impl FnOnce(&[f32]) -> R) -> Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    let Storage::Cpu(s) = &*storage else {
        candle_core::bail!("{what} needs a CPU tensor");
    };
    Ok(f(values(s, layout, what)?))
}

/// A CPU tensor from row-major values.
pub(crate) fn tensor(v: Vec<f32>, shape: impl Into<Shape>) -> Result<Tensor> {
    Tensor::from_vec(v, shape, &Device::Cpu)
}

/// A row-major `rows by cols` matrix, or the transpose of one (`transposed`: the values are the
/// `cols by rows` matrix row-major, read as its transpose).
#[derive(Clone, Copy)]
pub(crate) struct Mat<'a> {
    pub values: &'a [f32],
    pub rows: usize,
    pub cols: usize,
    pub transposed: bool,
}

impl<'a> Mat<'a> {
    /// `values` as a row-major `rows by cols` matrix.
    pub(crate) fn rows(values: &'a [f32], rows: usize, cols: usize) -> Self {
        Self {
            values,
            rows,
            cols,
            transposed: false,
        }
    }

    /// `values`, a row-major `cols by rows` matrix, read as its `rows by cols` transpose.
    pub(crate) fn transpose_of(values: &'a [f32], rows: usize, cols: usize) -> Self {
        Self {
            values,
            rows,
            cols,
            transposed: true,
        }
    }

    fn view(&self) -> faer::MatRef<'a, f32> {
        if self.transposed {
            faer::MatRef::from_row_major_slice(self.values, self.cols, self.rows).transpose()
        } else {
            faer::MatRef::from_row_major_slice(self.values, self.rows, self.cols)
        }
    }
}

/// `dst ← a b` (or `dst ← dst + a b` with `accumulate`), `dst` row-major `a.rows by b.cols`,
/// by faer's matrix product (runtime-dispatched SIMD kernels).
///
/// `parallel`: allow both threads (faer splits by output blocks, so the result does not depend
/// on the thread count); small or thin products stay on one, where splitting measured slower.
/// Reductions that already run per block pass `false`.
pub(crate) fn matmul(dst: &mut [f32], accumulate: bool, a: Mat, b: Mat, parallel: bool) {
    let (m, k, n) = (a.rows, a.cols, b.cols);
    let threads = rayon::current_num_threads();
    let par = if parallel && threads > 1 && k >= 16 && m * n * k >= 1 << 20 {
        faer::Par::rayon(threads)
    } else {
        faer::Par::Seq
    };
    faer::linalg::matmul::matmul(
        faer::MatMut::from_row_major_slice_mut(dst, m, n),
        if accumulate {
            faer::Accum::Add
        } else {
            faer::Accum::Replace
        },
        a.view(),
        b.view(),
        1.0f32,
        par,
    );
}

/// `f(block_index, rows)` on blocks of [`ROW_BLOCK`] rows of a row-major matrix of width
/// `width`, in parallel, each writing `out` values; the partial results are summed in block
/// order (so the sum does not depend on the thread count).
pub(crate) fn sum_over_row_blocks(
    values: &[f32],
    width: usize,
    out: usize,
    f: impl Fn(usize, &[f32], &mut [f32]) + Sync,
) -> Vec<f32> {
    let blocks: Vec<Vec<f32>> = values
        .par_chunks(ROW_BLOCK * width.max(1))
        .enumerate()
        .map(|(i, rows)| {
            let mut partial = vec![0f32; out];
            f(i, rows, &mut partial);
            partial
        })
        .collect();
    add_in_block_order(&blocks, out)
}

/// The sum of per-block partial results of `len` values, added in block order.
pub(crate) fn add_in_block_order(partials: &[Vec<f32>], len: usize) -> Vec<f32> {
    let mut total = vec![0f32; len];
    for partial in partials {
        total.iter_mut().zip(partial).for_each(|(t, p)| *t += p);
    }
    total
}

/// Column sums of a row-major matrix of width `width` (`Σ_rows`), by [`sum_over_row_blocks`].
pub(crate) fn column_sums(values: &[f32], width: usize) -> Vec<f32> {
    sum_over_row_blocks(values, width, width, |_, rows, partial| {
        for row in rows.chunks_exact(width) {
            partial.iter_mut().zip(row).for_each(|(s, v)| *s += v);
        }
    })
}

/// Rows per parallel task of a row-wise loop: enough work per task to pay for the hand-off.
pub(crate) fn rows_per_task(width: usize) -> usize {
    (16384 / width.max(1)).max(1)
}
