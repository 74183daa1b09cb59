//! Triangular solves with a simplicial Cholesky factor for a few right-hand sides stored
//! row-major.
//!
//! Inputs:
//! - `L  n by n` lower triangular in CSC form (faer's simplicial factor: the diagonal is the first
//!   stored entry of each column), with the reciprocals of its diagonal
//! - `X  n by W` row-major (the `W` values of one row are adjacent), in the factor's (permuted)
//!   ordering
//!
//! Output: `X ← (L Lᵀ)⁻¹ X`.
//!
//! faer's own simplicial solve works column by column; with the handful of columns of a Poisson
//! solve (three per pose, padded to four) keeping a row's values together lets each factor entry
//! update all of them with one load of its index and value. Both substitutions are gathers (the
//! forward one reads a row-wise copy of the factor's index), with four partial sums to hide the
//! latency of the multiply-adds. Measured on the 7k-vertex cat: 3 columns as fast as faer's
//! column-major simplicial solve, 12 and 24 columns 1.7 to 1.9 times faster.

/// A simplicial factor: faer's CSC arrays (`col_ptr  n + 1`, `values  nnz`, diagonal first in
/// each column) with the index arrays this kernel reads.
pub(crate) struct SimplicialFactor<'a> {
    pub col_ptr: &'a [usize],
    pub values: &'a [f64],
    pub index: &'a KernelIndex,
}

/// What the kernel needs besides faer's arrays: the row indices as u32 (less memory traffic), the
/// strictly lower part by rows (CSR, so that the forward substitution gathers from finished rows
/// instead of scattering into unfinished ones) and the reciprocals of the diagonal.
#[derive(Debug, Default)]
pub(crate) struct KernelIndex {
    row_idx: Vec<u32>,
    row_ptr: Vec<usize>,
    col_idx: Vec<u32>,
    row_values: Vec<f64>,
    inv_diag: Vec<f64>,
}

impl KernelIndex {
    /// Builds the index of a CSC lower-triangular factor whose diagonal is the first entry of
    /// each column (at most `u32::MAX` rows, as vertex indices are).
    pub(crate) fn new(col_ptr: &[usize], row_idx: &[usize], values: &[f64]) -> Self {
        let n = col_ptr.len() - 1;
        let mut row_ptr = vec![0usize; n + 1];
        for j in 0..n {
            for &i in &row_idx[col_ptr[j] + 1..col_ptr[j + 1]] {
                row_ptr[i + 1] += 1;
            }
        }
        for i in 0..n {
            row_ptr[i + 1] += row_ptr[i];
        }
        let mut next = row_ptr.clone();
        let mut col_idx = vec![0u32; row_ptr[n]];
        let mut row_values = vec![0.0; row_ptr[n]];
        for j in 0..n {
            for k in col_ptr[j] + 1..col_ptr[j + 1] {
                let i = row_idx[k];
                col_idx[next[i]] = j as u32;
                row_values[next[i]] = values[k];
                next[i] += 1;
            }
        }
        Self {
            row_idx: row_idx.iter().map(|&i| i as u32).collect(),
            row_ptr,
            col_idx,
            row_values,
            inv_diag: col_ptr[..n]
                .iter()
                .map(|&start| 1.0 / values[start])
                .collect(),
        }
    }
}

/// `Σ_k val[k] · x[idx[k]]` with four independent partial sums (one chain of dependent fused
/// multiply-adds would be bound by their latency).
#[inline(always)]
fn dot<const W: usize>(idx: &[u32], val: &[f64], x: &[[f64; W]]) -> [f64; W] {
    let mut acc = [[0.0f64; W]; 4];
    let split = idx.len() / 4 * 4;
    for (i4, l4) in idx[..split]
        .chunks_exact(4)
        .zip(val[..split].chunks_exact(4))
    {
        for k in 0..4 {
            let xi = &x[i4[k] as usize];
            for c in 0..W {
                acc[k][c] += l4[k] * xi[c];
            }
        }
    }
    for (&i, &l) in idx[split..].iter().zip(&val[split..]) {
        let xi = &x[i as usize];
        for c in 0..W {
            acc[0][c] += l * xi[c];
        }
    }
    std::array::from_fn(|c| (acc[0][c] + acc[1][c]) + (acc[2][c] + acc[3][c]))
}

impl SimplicialFactor<'_> {
    /// Solves `L Lᵀ X = X` in place for `X  n by W`, row-major.
    pub(crate) fn solve<const W: usize>(&self, x: &mut [[f64; W]]) {
        let n = x.len();
        debug_assert_eq!(self.col_ptr.len(), n + 1);
        let ix = self.index;
        // Forward: L y = b, row by row (each row gathers from the finished rows above).
        for i in 0..n {
            let (start, end) = (ix.row_ptr[i], ix.row_ptr[i + 1]);
            let s = dot(&ix.col_idx[start..end], &ix.row_values[start..end], x);
            let xi = x[i];
            x[i] = std::array::from_fn(|c| (xi[c] - s[c]) * ix.inv_diag[i]);
        }
        // Backward: Lᵀ z = y, column by column (each column gathers from the rows below).
        for j in (0..n).rev() {
            let (start, end) = (self.col_ptr[j] + 1, self.col_ptr[j + 1]);
            let s = dot(&ix.row_idx[start..end], &self.values[start..end], x);
            let xj = x[j];
            x[j] = std::array::from_fn(|c| (xj[c] - s[c]) * ix.inv_diag[j]);
        }
    }
}
