//! Fréchet inception distance (Heusel et al. 2017) between two sets of feature vectors.
//!
//! Inputs: features `X  N₁ by D`, `Y  N₂ by D` ([`Features`]). Each set is summarized by its
//! mean `μ` and unbiased covariance `Σ` (divided by `N − 1`, as `numpy.cov`), and
//!
//! `FID = ‖μ₁ − μ₂‖² + tr Σ₁ + tr Σ₂ − 2 tr (Σ₁ Σ₂)^{1/2}`.
//!
//! The reference implementations take `scipy.linalg.sqrtm` of the `D by D` product `Σ₂ Σ₁`.
//! Here each covariance is kept as a factor `Σ = F Fᵀ`, and `tr (Σ₁ Σ₂)^{1/2}` is the nuclear
//! norm (sum of singular values) of `F₁ᵀ F₂`: the eigenvalues of `Σ₁Σ₂ = F₁(F₁ᵀF₂F₂ᵀ)F₁ᵀ` that
//! are not zero are those of `(F₁ᵀF₂)(F₁ᵀF₂)ᵀ`, the squared singular values. With fewer images
//! than dimensions (the usual case for renders: hundreds of images, 2048 features) the factor is
//! the centred features themselves, `F = Cᵀ / √(N − 1)  D by N`, so the product is only
//! `N₁ by N₂` and no square root of a singular matrix's rounding noise enters the result (scipy's
//! `sqrtm` turns noise `ε` on each null direction into `√ε`). With more images than dimensions
//! the factor is `U diag(√λ)` from a symmetric eigen decomposition of `Σ` (faer).

use faer::{Mat, MatRef, Par, Side};

use crate::features::Features;
use crate::{EvalError, Result};

/// Mean `μ  D` and unbiased covariance `Σ  D by D` of a feature set, the Gaussian FID compares,
/// with the covariance held as a factor `Σ = F Fᵀ` (`F  D by min(N, D)`).
#[derive(Clone, Debug)]
pub struct FeatureStats {
    count: usize,
    mean: Vec<f64>,
    factor: Mat<f64>,
}

impl FeatureStats {
    /// Mean and covariance of `features`; fails with fewer than two vectors.
    pub fn of(features: &Features) -> Result<Self> {
        features.check_count(2, "a covariance")?;
        let (n, d) = (features.len(), features.dim());
        let x = features.rows();
        let mean: Vec<f64> = (0..d)
            .map(|j| (0..n).map(|i| x[(i, j)]).sum::<f64>() / n as f64)
            .collect();
        let norm = 1.0 / ((n - 1) as f64).sqrt();
        let factor = Mat::from_fn(d, n, |j, i| (x[(i, j)] - mean[j]) * norm);
        let factor = if n <= d {
            factor
        } else {
            psd_factor(product(factor.as_ref(), factor.transpose()))?
        };
        Ok(Self {
            count: n,
            mean,
            factor,
        })
    }

    /// Number of feature vectors summarized.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Mean `μ  D`.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Covariance `Σ  D by D` (formed from the factor on each call).
    pub fn covariance(&self) -> Mat<f64> {
        product(self.factor.as_ref(), self.factor.transpose())
    }

    /// `tr Σ`, the total variance.
    pub fn total_variance(&self) -> f64 {
        self.factor.squared_norm_l2()
    }
}

/// FID between two feature sets (see the module documentation). Fails when a set has fewer
/// than two vectors or the dimensions differ.
pub fn fid(x: &Features, y: &Features) -> Result<f64> {
    x.check_same_dim(y)?;
    frechet_distance(&FeatureStats::of(x)?, &FeatureStats::of(y)?)
}

/// Fréchet distance between the Gaussians `N(μ₁, Σ₁)` and `N(μ₂, Σ₂)`.
///
/// Non-negative up to rounding; small negative results from rounding are returned as they are
/// (clamping would hide how close to zero identical sets come).
pub fn frechet_distance(a: &FeatureStats, b: &FeatureStats) -> Result<f64> {
    if a.mean.len() != b.mean.len() {
        return Err(EvalError::Features {
            set: "second Gaussian".into(),
            detail: format!(
                "it has {} dimensions but the first has {}",
                b.mean.len(),
                a.mean.len()
            ),
        });
    }
    let mean_term: f64 = a
        .mean
        .iter()
        .zip(&b.mean)
        .map(|(p, q)| (p - q).powi(2))
        .sum();
    let cross = product(a.factor.transpose(), b.factor.as_ref());
    let nuclear_norm: f64 = cross
        .singular_values()
        .map_err(|e| EvalError::Eigen(format!("{e:?}")))?
        .iter()
        .sum();
    Ok(mean_term + a.total_variance() + b.total_variance() - 2.0 * nuclear_norm)
}

/// `A B`, in parallel.
fn product(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(a.nrows(), b.ncols());
    faer::linalg::matmul::matmul(out.as_mut(), faer::Accum::Replace, a, b, 1.0, Par::rayon(0));
    out
}

/// A factor `F = U diag(√λ)` of a symmetric positive semi-definite `S = U diag(λ) Uᵀ`, with the
/// rounding noise of null eigenvalues (at or below the numerical rank threshold
/// `D · ε_f64 · λ_max`, of either sign) taken as the zeros they are in exact arithmetic.
fn psd_factor(mut s: Mat<f64>) -> Result<Mat<f64>> {
    let d = s.nrows();
    for i in 0..d {
        for j in 0..i {
            let v = 0.5 * (s[(i, j)] + s[(j, i)]);
            s[(i, j)] = v;
            s[(j, i)] = v;
        }
    }
    let eigen = s
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| EvalError::Eigen(format!("{e:?}")))?;
    let (u, lambda) = (eigen.U(), eigen.S().column_vector());
    let largest = (0..d).fold(0.0f64, |m, k| m.max(lambda[k].abs()));
    let floor = d as f64 * f64::EPSILON * largest;
    Ok(Mat::from_fn(d, d, |i, k| {
        if lambda[k] > floor {
            u[(i, k)] * lambda[k].sqrt()
        } else {
            0.0
        }
    }))
}
