//! Seeded sampling of test identities (macro parameters) around the default adult.
//!
//! anny's fitted distribution (`anny/shape_distribution.py`) keeps its age-conditioned Beta
//! parameters in PyTorch pickles (`shape_calibration/*.pth`), which cannot be read without
//! torch; this sampler is simpler and documented instead:
//!
//! - gender, muscle, weight, height, proportions: `0.5 + σ · N(0, 1)`, clamped to `[0, 1]`
//! - age: `0.5 + σ · N(0, 1)` clamped to `[AGE_MIN, 1]` (adults: MakeHuman age 0.375 is about
//!   19 years, 0.5 is 25, 1 is 90), so no child or baby is drawn
//! - race: each share `1/3 + σ · N(0, 1)`, clamped at 0, then normalized
//!
//! with `σ = CLOSE_SIGMA` for identities close to the default and `σ = WIDE_SIGMA =
//! 2.5 · CLOSE_SIGMA` for the wide ones (the paper's 2.5 ratio). Draws come from a
//! `ChaCha8Rng` seeded by the caller, in a fixed order per identity.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::macros::MacroParams;

/// Spread of the identities close to the default (parameter units).
pub const CLOSE_SIGMA: f64 = 0.08;
/// Spread of the wide identities: 2.5 × [`CLOSE_SIGMA`].
pub const WIDE_SIGMA: f64 = 2.5 * CLOSE_SIGMA;
/// Lowest age drawn (about 19 years).
pub const AGE_MIN: f64 = 0.375;

/// A seeded sampler of [`MacroParams`].
#[derive(Debug)]
pub struct IdentitySampler {
    rng: ChaCha8Rng,
}

impl IdentitySampler {
    /// A sampler seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    /// The next identity with spread `sigma` around [`MacroParams::default`]; always valid.
    pub fn sample(&mut self, sigma: f64) -> MacroParams {
        let mut around = |lo: f64| (0.5 + sigma * self.normal()).clamp(lo, 1.0);
        let gender = around(0.0);
        let age = around(AGE_MIN);
        let muscle = around(0.0);
        let weight = around(0.0);
        let height = around(0.0);
        let proportions = around(0.0);
        let race = [0; 3].map(|_| (1.0 / 3.0 + sigma * self.normal()).max(0.0));
        let params = MacroParams {
            gender,
            age,
            muscle,
            weight,
            height,
            proportions,
            race,
        };
        MacroParams {
            race: params.race_shares(),
            ..params
        }
    }

    /// `close` identities with [`CLOSE_SIGMA`] followed by `wide` with [`WIDE_SIGMA`].
    pub fn test_identities(&mut self, close: usize, wide: usize) -> Vec<MacroParams> {
        let mut out: Vec<MacroParams> = (0..close).map(|_| self.sample(CLOSE_SIGMA)).collect();
        out.extend((0..wide).map(|_| self.sample(WIDE_SIGMA)));
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_valid_and_wider() {
        let a = IdentitySampler::new(3).test_identities(10, 30);
        let b = IdentitySampler::new(3).test_identities(10, 30);
        assert_eq!(a, b);
        for p in &a {
            p.validate().unwrap();
            assert!(p.age >= AGE_MIN);
            assert!((p.race.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
        let spread = |ps: &[MacroParams]| {
            ps.iter().map(|p| (p.weight - 0.5).powi(2)).sum::<f64>() / ps.len() as f64
        };
        assert!(spread(&a[10..]) > 2.0 * spread(&a[..10]));
    }
}
