//! Kernel inception distance (Bińkowski et al. 2018) between two sets of feature vectors.
//!
//! Inputs: features `X  N₁ by D`, `Y  N₂ by D` ([`Features`]). KID is the unbiased estimate of
//! the squared maximum mean discrepancy with the cubic polynomial kernel
//! `k(x, y) = (x·y / D + 1)³`, averaged over random subsets of `m` vectors drawn without
//! replacement from each set:
//!
//! `MMD²ᵤ = Σ_{i≠j} k(xᵢ, xⱼ) / (m(m−1)) + Σ_{i≠j} k(yᵢ, yⱼ) / (m(m−1)) − 2 Σ_{i,j} k(xᵢ, yⱼ) / m²`,
//!
//! as torch-fidelity and clean-fid compute it (100 subsets of 1000 by default, `m` capped at the
//! smaller set's size). Unbiased: its expectation is 0 when both sets come from one
//! distribution, so single estimates can be negative. The kernel matrices are computed once for
//! all rows (faer matrix products), and each subset sums its entries.

use faer::{Mat, Par};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::Result;
use crate::features::Features;

/// How KID draws its subsets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct KidOptions {
    /// Number of subset pairs averaged.
    pub subsets: usize,
    /// Vectors per subset `m`, capped at the smaller set's size.
    pub subset_size: usize,
    /// Seed of the subset draws.
    pub seed: u64,
}

impl Default for KidOptions {
    /// torch-fidelity's and clean-fid's defaults: 100 subsets of 1000, seed 0.
    fn default() -> Self {
        Self {
            subsets: 100,
            subset_size: 1000,
            seed: 0,
        }
    }
}

/// A KID estimate: the mean and standard deviation of `MMD²ᵤ` over the subsets, and how the
/// subsets were drawn (report them beside the number).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Kid {
    /// Mean of the subsets' estimates.
    pub mean: f64,
    /// Standard deviation of the subsets' estimates (population, 0 for one subset).
    pub std: f64,
    /// Subset pairs averaged.
    pub subsets: usize,
    /// Vectors per subset actually used.
    pub subset_size: usize,
}

/// KID between two feature sets. Fails when a set has fewer than two vectors, the dimensions
/// differ or `options.subsets` is 0.
///
/// When `subset_size` covers both sets entirely, every subset is the whole set and the result
/// is the plain unbiased `MMD²ᵤ` of the two sets (deterministic; one subset suffices).
pub fn kid(x: &Features, y: &Features, options: &KidOptions) -> Result<Kid> {
    x.check_same_dim(y)?;
    x.check_count(2, "KID")?;
    y.check_count(2, "KID")?;
    if options.subsets == 0 || options.subset_size < 2 {
        return Err(crate::EvalError::Features {
            set: x.name().to_owned(),
            detail: format!(
                "KID with {} subsets of {} vectors; use at least one subset of at least two",
                options.subsets, options.subset_size
            ),
        });
    }
    let m = options.subset_size.min(x.len()).min(y.len());
    let kxx = kernel(x, x);
    let kyy = kernel(y, y);
    let kxy = kernel(x, y);
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let mut estimates = Vec::with_capacity(options.subsets);
    for _ in 0..options.subsets {
        let sx = draw(&mut rng, x.len(), m);
        let sy = draw(&mut rng, y.len(), m);
        estimates.push(mmd2_unbiased(&kxx, &kyy, &kxy, &sx, &sy));
    }
    let count = estimates.len() as f64;
    let mean = estimates.iter().sum::<f64>() / count;
    let std = (estimates.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / count).sqrt();
    Ok(Kid {
        mean,
        std,
        subsets: options.subsets,
        subset_size: m,
    })
}

/// `m` distinct indices of `0..n`, in increasing order when `m == n` (the whole set) and drawn
/// without replacement otherwise.
fn draw(rng: &mut ChaCha8Rng, n: usize, m: usize) -> Vec<usize> {
    if m == n {
        return (0..n).collect();
    }
    rand::seq::index::sample(rng, n, m).into_vec()
}

/// The polynomial kernel matrix `(A Bᵀ / D + 1)³  N_A by N_B`.
fn kernel(a: &Features, b: &Features) -> Mat<f64> {
    let mut k = Mat::<f64>::zeros(a.len(), b.len());
    faer::linalg::matmul::matmul(
        k.as_mut(),
        faer::Accum::Replace,
        a.rows(),
        b.rows().transpose(),
        1.0 / a.dim() as f64,
        Par::rayon(0),
    );
    for j in 0..k.ncols() {
        for i in 0..k.nrows() {
            k[(i, j)] = (k[(i, j)] + 1.0).powi(3);
        }
    }
    k
}

/// `MMD²ᵤ` of the subsets `sx` of X and `sy` of Y (both of size `m ≥ 2`) from the full kernel
/// matrices.
fn mmd2_unbiased(
    kxx: &Mat<f64>,
    kyy: &Mat<f64>,
    kxy: &Mat<f64>,
    sx: &[usize],
    sy: &[usize],
) -> f64 {
    let off_diagonal = |k: &Mat<f64>, s: &[usize]| {
        let mut sum = 0.0;
        for (a, &i) in s.iter().enumerate() {
            for (b, &j) in s.iter().enumerate() {
                if a != b {
                    sum += k[(i, j)];
                }
            }
        }
        sum
    };
    let mut cross = 0.0;
    for &i in sx {
        for &j in sy {
            cross += kxy[(i, j)];
        }
    }
    let m = sx.len() as f64;
    (off_diagonal(kxx, sx) + off_diagonal(kyy, sy)) / (m * (m - 1.0)) - 2.0 * cross / (m * m)
}
