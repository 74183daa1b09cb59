//! The DDPM noise schedule (Ho et al. 2020) with its closed forms, and the DDIM step
//! (Song et al. 2021).
//!
//! Timesteps are 0-based here: index `i` in `0..T` is the paper's `t = i + 1`, so index 0 is the
//! least noisy step (`β₁`) and `T − 1` the last (`β_T`).

use serde::{Deserialize, Serialize};

use crate::{DiffusionError, Result};

/// The schedule's sizes: `T` steps with `β` linear from `beta_start` to `beta_end`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScheduleConfig {
    /// `T`.
    pub steps: usize,
    /// `β₁`.
    pub beta_start: f64,
    /// `β_T`.
    pub beta_end: f64,
}

impl Default for ScheduleConfig {
    /// The paper's (Appendix A.1): `T = 1000`, `β` linear from 1e-4 to 5e-2. With these values
    /// `ᾱ_t` falls below 1e-2 near `t = 430` and is about 1e-11 at `T`, so the last half of the
    /// steps are close to pure noise.
    fn default() -> Self {
        Self {
            steps: 1000,
            beta_start: 1e-4,
            beta_end: 5e-2,
        }
    }
}

impl ScheduleConfig {
    /// Fails unless `T ≥ 2` and `0 < β_start ≤ β_end < 1`.
    pub fn validate(&self) -> Result<()> {
        if self.steps < 2 {
            return Err(DiffusionError::option(
                "schedule.steps",
                format!("{}: use at least 2 (the paper uses 1000)", self.steps),
            ));
        }
        let ok = self.beta_start > 0.0 && self.beta_start <= self.beta_end && self.beta_end < 1.0;
        if !ok {
            return Err(DiffusionError::option(
                "schedule.beta",
                format!(
                    "{} → {}: need 0 < beta_start ≤ beta_end < 1 (the paper: 1e-4 → 5e-2)",
                    self.beta_start, self.beta_end
                ),
            ));
        }
        Ok(())
    }
}

/// The coefficients of one DDIM step: `x_prev = clean_weight · x̂_0 + noise_weight · ε̂`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DdimStep {
    /// `√ᾱ_prev`.
    pub clean_weight: f64,
    /// `√(1 − ᾱ_prev)`.
    pub noise_weight: f64,
}

/// The forward process `q(x_t | x_0) = N(√ᾱ_t x_0, (1 − ᾱ_t) I)` of a linear-β schedule and the
/// reverse steps that undo it, every coefficient computed once in f64.
#[derive(Clone, Debug)]
pub struct NoiseSchedule {
    config: ScheduleConfig,
    betas: Vec<f64>,
    alpha_bars: Vec<f64>,
}

impl NoiseSchedule {
    /// The schedule of `config`.
    pub fn new(config: ScheduleConfig) -> Result<Self> {
        config.validate()?;
        let t = config.steps;
        let betas: Vec<f64> = (0..t)
            .map(|i| {
                config.beta_start
                    + (config.beta_end - config.beta_start) * i as f64 / (t - 1) as f64
            })
            .collect();
        let alpha_bars = betas
            .iter()
            .scan(1.0, |acc, b| {
                *acc *= 1.0 - b;
                Some(*acc)
            })
            .collect();
        Ok(Self {
            config,
            betas,
            alpha_bars,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ScheduleConfig {
        &self.config
    }

    /// `T`.
    pub fn steps(&self) -> usize {
        self.betas.len()
    }

    /// `β` of step `i` (0-based).
    pub fn beta(&self, i: usize) -> f64 {
        self.betas[i]
    }

    /// `ᾱ_i = Π_{j ≤ i} (1 − β_j)`; `ᾱ_{−1} = 1` is [`NoiseSchedule::alpha_bar_before`]`(0)`.
    pub fn alpha_bar(&self, i: usize) -> f64 {
        self.alpha_bars[i]
    }

    /// `ᾱ` of the step before `i`: 1 for `i = 0` (the clean data).
    pub fn alpha_bar_before(&self, i: usize) -> f64 {
        if i == 0 { 1.0 } else { self.alpha_bars[i - 1] }
    }

    /// The forward process's coefficients `(√ᾱ_i, √(1 − ᾱ_i))`: `x_i = a x_0 + b ε`.
    pub fn forward_coefficients(&self, i: usize) -> (f64, f64) {
        let ab = self.alpha_bars[i];
        (ab.sqrt(), (1.0 - ab).sqrt())
    }

    /// The posterior `q(x_{i−1} | x_i, x_0) = N(c₀ x_0 + c_t x_i, σ̃² I)` as `(c₀, c_t, σ̃²)`:
    /// `c₀ = β_i √ᾱ_{i−1} / (1 − ᾱ_i)`, `c_t = (1 − ᾱ_{i−1}) √α_i / (1 − ᾱ_i)`,
    /// `σ̃² = β_i (1 − ᾱ_{i−1}) / (1 − ᾱ_i)`; at `i = 0`: `(1, 0, 0)`.
    pub fn posterior(&self, i: usize) -> (f64, f64, f64) {
        if i == 0 {
            return (1.0, 0.0, 0.0);
        }
        let (beta, ab, prev) = (self.betas[i], self.alpha_bars[i], self.alpha_bar_before(i));
        (
            beta * prev.sqrt() / (1.0 - ab),
            (1.0 - prev) * (1.0 - beta).sqrt() / (1.0 - ab),
            beta * (1.0 - prev) / (1.0 - ab),
        )
    }

    /// The prediction of the clean sample from the noise prediction,
    /// `x̂_0 = (x_i − √(1 − ᾱ_i) ε̂) / √ᾱ_i`, as the coefficients `(1/√ᾱ_i, −√(1 − ᾱ_i)/√ᾱ_i)`
    /// of `x_i` and `ε̂`.
    ///
    /// The ancestral DDPM step draws `x_{i−1}` from the posterior of
    /// [`NoiseSchedule::posterior`] at this `x̂_0` (bounded first, see [`crate::Sampler`]). Its
    /// mean is the paper's Eq. 9–10 written in `x̂_0`; Eq. 9–10 as printed stop at the mean,
    /// while DDPM's ancestral sampler adds `σ̃_i z` with the posterior's standard deviation,
    /// which the sampler does (without it every sample collapses toward the data mean).
    pub fn clean_estimate(&self, i: usize) -> (f64, f64) {
        let (a, b) = self.forward_coefficients(i);
        (1.0 / a, -b / a)
    }

    /// The deterministic DDIM step (η = 0) to `prev` (`None`: to the clean data) from any later
    /// step:
    /// `x_prev = √ᾱ_prev x̂_0 + √(1 − ᾱ_prev) ε̂` with `x̂_0` from
    /// [`NoiseSchedule::clean_estimate`] (bounded first, see [`crate::Sampler`]).
    pub fn ddim_step(&self, prev: Option<usize>) -> DdimStep {
        let ab_prev = prev.map_or(1.0, |p| self.alpha_bars[p]);
        DdimStep {
            clean_weight: ab_prev.sqrt(),
            noise_weight: (1.0 - ab_prev).sqrt(),
        }
    }

    /// `count` timesteps of a DDIM run, from `T − 1` down to 0, evenly spaced (rounded).
    pub fn ddim_timesteps(&self, count: usize) -> Result<Vec<usize>> {
        let t = self.steps();
        if !(2..=t).contains(&count) {
            return Err(DiffusionError::option(
                "ddim steps",
                format!("{count}: use 2 to {t} (50 is usual)"),
            ));
        }
        Ok((0..count)
            .rev()
            .map(|j| ((j * (t - 1)) as f64 / (count - 1) as f64).round() as usize)
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> NoiseSchedule {
        NoiseSchedule::new(ScheduleConfig::default()).unwrap()
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn alpha_bar_is_the_product_of_one_minus_beta() {
        let s = paper();
        assert!(close(s.beta(0), 1e-4) && close(s.beta(999), 5e-2));
        for i in [0, 1, 7, 430, 998, 999] {
            let direct: f64 = (0..=i).map(|j| 1.0 - s.beta(j)).product();
            assert!(close(s.alpha_bar(i), direct), "step {i}");
        }
        assert!(s.alpha_bar(430) < 1.1e-2 && s.alpha_bar(400) > 1e-2);
    }

    /// The posterior from Gaussian conditioning, `q(x_{i−1} | x_0) q(x_i | x_{i−1})`: precision
    /// `1/(1 − ᾱ_{i−1}) + α_i/β_i`, mean `σ̃² (√ᾱ_{i−1} x_0/(1 − ᾱ_{i−1}) + √α_i x_i/β_i)`.
    #[test]
    fn posterior_matches_gaussian_conditioning() {
        let s = paper();
        let (x0, xt) = (0.7, -1.3);
        for i in [1, 2, 50, 300, 999] {
            let (beta, prev) = (s.beta(i), s.alpha_bar(i - 1));
            let var = 1.0 / (1.0 / (1.0 - prev) + (1.0 - beta) / beta);
            let mean = var * (prev.sqrt() * x0 / (1.0 - prev) + (1.0 - beta).sqrt() * xt / beta);
            let (c0, ct, v) = s.posterior(i);
            assert!(close(v, var), "variance at {i}: {v} vs {var}");
            assert!((c0 * x0 + ct * xt - mean).abs() < 1e-9, "mean at {i}");
        }
        assert_eq!(s.posterior(0), (1.0, 0.0, 0.0));
    }

    /// Eq. 9's mean is the posterior mean at `x̂_0 = (x_i − √(1 − ᾱ_i) ε̂)/√ᾱ_i`, and DDIM moves
    /// `x̂_0` to the earlier step's noise level with the same `ε̂`.
    #[test]
    fn reverse_steps_follow_from_the_predicted_clean_sample() {
        let s = paper();
        let (xt, eps) = (0.4, -0.9);
        for i in [1, 10, 200, 420] {
            let (a, b) = s.forward_coefficients(i);
            let x0 = (xt - b * eps) / a;
            let (c0, ct, _) = s.posterior(i);
            let beta = s.beta(i);
            let eq9 = (xt - beta / (1.0 - s.alpha_bar(i)).sqrt() * eps) / (1.0 - beta).sqrt();
            assert!((eq9 - (c0 * x0 + ct * xt)).abs() < 1e-9, "DDPM at {i}");
            let (ca, ce) = s.clean_estimate(i);
            let clean = ca * xt + ce * eps;
            assert!((clean - x0).abs() < 1e-9 * x0.abs().max(1.0));
            let prev = s.alpha_bar(i / 2);
            let ddim = s.ddim_step(Some(i / 2));
            let expected = prev.sqrt() * x0 + (1.0 - prev).sqrt() * eps;
            let got = ddim.clean_weight * clean + ddim.noise_weight * eps;
            assert!((got - expected).abs() < 1e-9);
        }
        let last = s.ddim_step(None);
        assert_eq!((last.clean_weight, last.noise_weight), (1.0, 0.0));
    }

    #[test]
    fn ddim_timesteps_span_the_schedule() {
        let s = paper();
        let t = s.ddim_timesteps(50).unwrap();
        assert_eq!((t.len(), t[0], t[49]), (50, 999, 0));
        assert!(t.windows(2).all(|w| w[0] > w[1]));
        assert!(s.ddim_timesteps(1).is_err() && s.ddim_timesteps(1001).is_err());
        assert!(
            NoiseSchedule::new(ScheduleConfig {
                beta_end: 1.0,
                ..ScheduleConfig::default()
            })
            .is_err()
        );
    }
}
