//! Seeded sampling of complete pose latents: keypoints by stage 1, then their features by
//! stage 2 given the sampled keypoints, then the global code by the pose extractor.

use candle_core::Tensor;
use npr_nets::{PoseExtractor, PoseLatent};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::{DiffusionError, LatentDiffusion, Result};

/// How the reverse process runs.
///
/// Both samplers read the clean sample `x̂_0` and the noise `ε̂` off the network's output
/// ([`crate::Prediction::estimates`]) and clamp `x̂_0` to ±[`SampleOptions::clip`] standardized units
/// before stepping (the original DDPM code's `clip_denoised`); DDIM steps with the network's
/// `ε̂`. With the paper's schedule `√ᾱ_t` is about 3e-6 at `T`, so a noise prediction's error
/// reaches `x̂_0` multiplied by up to 3e5 ([`crate::Prediction::Noise`]). Measured without the
/// clamp: DDIM put two-mode test samples at 11 standard deviations instead
/// of 1, and the ancestral step in its `ε̂` form (Eq. 9 plus noise, algebraically the same
/// posterior mean) drove the 600-step body model's samples to 1.4e5 standard deviations, because
/// at high noise it grows `x` by `1/√α_t` unless `ε̂` cancels it exactly.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Sampler {
    /// Ancestral DDPM over all `T` steps: `x_{t−1} ~ q(x_{t−1} | x_t, x̂_0)`
    /// ([`crate::NoiseSchedule::posterior`]).
    Ddpm,
    /// Deterministic DDIM (η = 0) over `steps` evenly spaced timesteps
    /// ([`crate::NoiseSchedule::ddim_step`]): `T / steps` times fewer network evaluations.
    Ddim {
        /// Timesteps visited, 2 to `T`.
        steps: usize,
    },
}

/// The default bound on the predicted clean sample, in standardized units (per-channel standard
/// deviations of the training latents).
pub const CLEAN_CLIP: f64 = 5.0;

/// How to sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleOptions {
    /// DDPM or DDIM.
    pub sampler: Sampler,
    /// Sample `i` draws all its noise from a ChaCha8 stream of this seed keyed by `i`, so the
    /// same seed gives the same samples and sample `i` does not depend on how many are drawn.
    pub seed: u64,
    /// Samples denoised together (memory against speed; the result does not depend on it up
    /// to float round-off of the batched products).
    pub batch: usize,
    /// The bound on the predicted clean sample `x̂_0` at every step, in standardized units
    /// (default [`CLEAN_CLIP`]).
    pub clip: f64,
}

impl Default for SampleOptions {
    fn default() -> Self {
        Self {
            sampler: Sampler::Ddpm,
            seed: 0,
            batch: 64,
            clip: CLEAN_CLIP,
        }
    }
}

/// Which stage a progress report is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    /// Stage 1, the keypoints.
    Keypoints,
    /// Stage 2, the features.
    Features,
}

/// What the progress callback of [`LatentDiffusion::sample`] is told after every network
/// evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SampleProgress {
    /// Samples finished before the current batch.
    pub done: usize,
    /// Samples asked for.
    pub count: usize,
    /// The stage running.
    pub stage: Stage,
    /// Reverse steps done in this stage of this batch.
    pub step: usize,
    /// Reverse steps per stage.
    pub steps: usize,
}

impl LatentDiffusion {
    /// `count` pose latents: standardized keypoints from stage 1, features from stage 2 given
    /// them, both restored to the latents' scale; the global code computed by `extractor` (the
    /// g that made the training latents) and, for an extractor sampling at rest, the model's
    /// anchors attached ([`PoseLatent::with_anchors_of`]), so each latent decodes with h.
    pub fn sample(
        &self,
        count: usize,
        options: &SampleOptions,
        extractor: &PoseExtractor,
        mut progress: impl FnMut(&SampleProgress),
    ) -> Result<Vec<PoseLatent>> {
        let d = self.shape().dim;
        if extractor.config().latent_dim != d {
            return Err(DiffusionError::Shape {
                what: "the extractor's latent width",
                expected: vec![d],
                got: vec![extractor.config().latent_dim],
            });
        }
        if options.batch == 0 {
            return Err(DiffusionError::option(
                "batch",
                "0: denoise at least 1 sample at a time",
            ));
        }
        let mut latents = Vec::with_capacity(count);
        for start in (0..count).step_by(options.batch) {
            let end = (start + options.batch).min(count);
            let (z, h) = self.sample_standardized(start..end, options, |stage, step, steps| {
                progress(&SampleProgress {
                    done: start,
                    count,
                    stage,
                    step,
                    steps,
                })
            })?;
            let z = self.stats().restore_keypoints(&z)?;
            let h = self.stats().restore_features(&h)?;
            for i in 0..end - start {
                let latent = PoseLatent::from_keypoints(
                    z.get(i)?.contiguous()?,
                    h.get(i)?.contiguous()?,
                    extractor,
                )?;
                latents.push(latent.with_anchors_of(self.anchors())?);
            }
        }
        Ok(latents)
    }

    /// The standardized keypoints `B by K by 3` and features `B by K by D` of the samples with
    /// indices `samples` (each seeded by its index, see [`SampleOptions::seed`]); `progress` gets
    /// the stage, the steps done and the steps per stage.
    pub fn sample_standardized(
        &self,
        samples: std::ops::Range<usize>,
        options: &SampleOptions,
        mut progress: impl FnMut(Stage, usize, usize),
    ) -> Result<(Tensor, Tensor)> {
        if options.clip.is_nan() || options.clip <= 0.0 {
            return Err(DiffusionError::option(
                "clip",
                format!(
                    "{}: the bound on x̂_0 must be positive (default {CLEAN_CLIP})",
                    options.clip
                ),
            ));
        }
        let shape = self.shape();
        let mut rngs: Vec<ChaCha8Rng> = samples
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
                rng.set_stream(i as u64);
                rng
            })
            .collect();
        let z = self.reverse(
            &mut rngs,
            3,
            options,
            |x, t| self.keypoint_noise(x, t),
            |s, n| progress(Stage::Keypoints, s, n),
        )?;
        let h = self.reverse(
            &mut rngs,
            shape.dim,
            options,
            |x, t| self.feature_noise(x, &z, t),
            |s, n| progress(Stage::Features, s, n),
        )?;
        Ok((z, h))
    }

    /// One stage's reverse process from `x_T ~ N(0, I)` (`B by K by channels`, one ChaCha8
    /// stream per set) with the noise predictor `predict`.
    fn reverse(
        &self,
        rngs: &mut [ChaCha8Rng],
        channels: usize,
        options: &SampleOptions,
        predict: impl Fn(&Tensor, &[usize]) -> Result<Tensor>,
        mut progress: impl FnMut(usize, usize),
    ) -> Result<Tensor> {
        let (schedule, sampler) = (self.schedule(), options.sampler);
        let timesteps: Vec<usize> = match sampler {
            Sampler::Ddpm => (0..schedule.steps()).rev().collect(),
            Sampler::Ddim { steps } => schedule.ddim_timesteps(steps)?,
        };
        let b = rngs.len();
        let k = self.shape().keypoints;
        let mut x = self.gaussian(rngs, k, channels)?;
        for (j, &i) in timesteps.iter().enumerate() {
            let out = predict(&x, &vec![i; b])?;
            let (clean, eps) = self.config().prediction.estimates(schedule, i, &x, &out)?;
            let clean = clean.clamp(-options.clip, options.clip)?;
            let next = match sampler {
                Sampler::Ddpm => {
                    let (c0, ct, var) = schedule.posterior(i);
                    let mean = ((clean * c0)? + (&x * ct)?)?;
                    if var > 0.0 {
                        (mean + (self.gaussian(rngs, k, channels)? * var.sqrt())?)?
                    } else {
                        mean
                    }
                }
                Sampler::Ddim { .. } => {
                    let step = schedule.ddim_step(timesteps.get(j + 1).copied());
                    ((clean * step.clean_weight)? + (eps * step.noise_weight)?)?
                }
            };
            // Cut the graph of this step's network evaluation.
            x = next.detach();
            progress(j + 1, timesteps.len());
        }
        Ok(x)
    }

    /// `B by K by C` standard normal values, set `s` drawn from `rngs[s]`.
    fn gaussian(&self, rngs: &mut [ChaCha8Rng], k: usize, c: usize) -> Result<Tensor> {
        let mut v = Vec::with_capacity(rngs.len() * k * c);
        for rng in rngs.iter_mut() {
            v.extend((0..k * c).map(|_| {
                let x: f32 = StandardNormal.sample(rng);
                x
            }));
        }
        Ok(Tensor::from_vec(v, (rngs.len(), k, c), self.device())?)
    }
}
