//! Training both stages on the latents of one identity (Eq. 7–8): Adam on the sum of the two
//! denoising losses, seeded batches, atomic checkpoints and exact resume.

use std::path::{Path, PathBuf};

use candle_core::Tensor;
use npr_fs::{recover_dir, write_dir_atomically};
use npr_nets::{Adam, PoseLatent};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::{DiffusionError, LatentDiffusion, LatentSet, Result, TrainOptions};

/// Format tag of a training checkpoint's state file.
pub const TRAIN_STATE_FORMAT: &str = "npr-diffusion-train/1";

const MODEL_DIR: &str = "model";
const ADAM_FILE: &str = "adam.safetensors";
const STATE_FILE: &str = "state.json";

/// Where and how often training checkpoints (none of it changes the result).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CheckpointPolicy {
    /// The checkpoint folder, replaced atomically at every checkpoint: the model, Adam's
    /// moments and `state.json` (step, options, the latents' fingerprint, the loss log).
    pub dir: PathBuf,
    /// Checkpoint every this many steps (and after the last); 0: only after the last.
    pub every: u64,
    /// Ignore an existing checkpoint and start from the seeded initialization.
    pub fresh: bool,
}

/// The denoising losses of one step (batch means, before the update).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepLosses {
    /// Steps done after this one (1-based).
    pub step: u64,
    /// Stage 1's mean squared noise error (Eq. 7).
    pub keypoints: f32,
    /// Stage 2's (Eq. 8).
    pub features: f32,
}

/// The result of a training run.
#[derive(Clone, Debug)]
pub struct Trained {
    /// The model.
    pub model: LatentDiffusion,
    /// One line per step from step 1 (a resumed run's includes the steps before it).
    pub log: Vec<StepLosses>,
    /// The step training started from (0, or the checkpoint's step).
    pub resumed_from: u64,
}

#[derive(Serialize, Deserialize)]
struct State {
    format: String,
    step: u64,
    options: TrainOptions,
    latents: String,
    /// The log as the bits of `[keypoints, features]` per step (JSON numbers do not read back
    /// bit for bit).
    log: Vec<[u32; 2]>,
}

/// What step `s` draws from its ChaCha8 stream: the latents, each stage's timesteps and noise.
#[derive(Clone, Debug, PartialEq)]
pub struct StepDraw {
    /// `B` latent indices (with replacement).
    pub indices: Vec<u32>,
    /// Stage 1's timesteps `B`.
    pub keypoint_t: Vec<usize>,
    /// Stage 2's timesteps `B`.
    pub feature_t: Vec<usize>,
    /// Stage 1's noise, `B·K·3` values.
    pub keypoint_noise: Vec<f32>,
    /// Stage 2's noise, `B·K·D` values.
    pub feature_noise: Vec<f32>,
}

/// A training run in progress.
///
/// Step `s` draws [`Trainer::draw`]`(s)`, diffuses the standardized latents to their timesteps
/// and takes one Adam step on `L_Z + L_H`: stage 1 predicts the keypoints' noise, stage 2 the
/// features' noise given the clean keypoints (teacher forcing, as Eq. 8 conditions on `Z^S`).
/// The draws depend only on the seed and the step and the checkpoint holds the model, Adam's
/// moments and the log, so a resumed run ends with the same model, bit for bit, as an
/// uninterrupted one.
pub struct Trainer {
    model: LatentDiffusion,
    keypoints: Tensor,
    features: Tensor,
    options: TrainOptions,
    adam: Adam,
    step: u64,
    resumed_from: u64,
    log: Vec<StepLosses>,
    checkpoints: Option<CheckpointPolicy>,
    fingerprint: String,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("latents", &self.keypoints.dims()[0])
            .field("options", &self.options)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl Trainer {
    /// Prepares training on `latents` (all from one pose extractor: the same `K`, `D` and
    /// anchors, see [`LatentSet::new`]). With `checkpoints` and a checkpoint there (unless
    /// `fresh`), resumes from it, failing with [`DiffusionError::ResumeMismatch`] when it was
    /// written with other options or other latents.
    pub fn new(
        latents: &[PoseLatent],
        options: TrainOptions,
        checkpoints: Option<CheckpointPolicy>,
    ) -> Result<Self> {
        options.validate()?;
        let set = LatentSet::new(latents)?;
        let mut model = LatentDiffusion::new(options.config, &set, options.seed)?;
        let mut adam = Adam::new(model.varmap(), options.adam)?;
        let mut resumed = None;
        if let Some(c) = checkpoints.as_ref().filter(|c| !c.fresh) {
            recover_dir(&c.dir)?;
            let state_path = c.dir.join(STATE_FILE);
            if state_path.is_file() {
                let text = std::fs::read_to_string(&state_path)
                    .map_err(DiffusionError::io(&state_path))?;
                let state: State =
                    serde_json::from_str(&text).map_err(DiffusionError::json(&state_path))?;
                check_resume(&state_path, &state, &options, set.fingerprint())?;
                model = LatentDiffusion::load(&c.dir.join(MODEL_DIR), set.device())?;
                adam = Adam::new(model.varmap(), options.adam)?;
                adam.load(&c.dir.join(ADAM_FILE), state.step)?;
                resumed = Some(state);
            }
        }
        let (step, log) = resumed.map_or((0, Vec::new()), |s| (s.step, log_from_bits(&s.log)));
        Ok(Self {
            keypoints: model.stats().standardize_keypoints(set.keypoints())?,
            features: model.stats().standardize_features(set.features())?,
            model,
            options,
            adam,
            step,
            resumed_from: step,
            log,
            checkpoints,
            fingerprint: set.fingerprint().to_string(),
        })
    }

    /// Steps done.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The model as it is now.
    pub fn model(&self) -> &LatentDiffusion {
        &self.model
    }

    /// The loss log so far.
    pub fn log(&self) -> &[StepLosses] {
        &self.log
    }

    /// The random choices of step `step` (0-based), from a ChaCha8 stream of the seed keyed by
    /// the step.
    pub fn draw(&self, step: u64) -> StepDraw {
        let mut rng = ChaCha8Rng::seed_from_u64(self.options.seed);
        rng.set_stream(step);
        let (n, k, d) = (
            self.keypoints.dims()[0],
            self.keypoints.dims()[1],
            self.model.shape().dim,
        );
        let b = self.options.batch;
        let t = self.model.schedule().steps();
        let indices = (0..b).map(|_| rng.random_range(0..n) as u32).collect();
        let keypoint_t = (0..b).map(|_| rng.random_range(0..t)).collect();
        let feature_t = (0..b).map(|_| rng.random_range(0..t)).collect();
        let mut normals = |count: usize| -> Vec<f32> {
            (0..count)
                .map(|_| StandardNormal.sample(&mut rng))
                .collect()
        };
        StepDraw {
            indices,
            keypoint_t,
            feature_t,
            keypoint_noise: normals(b * k * 3),
            feature_noise: normals(b * k * d),
        }
    }

    /// Both stages' losses on `draw`, as tensors with their graph.
    pub fn losses(&self, draw: &StepDraw) -> Result<(Tensor, Tensor)> {
        let device = self.model.device();
        let b = draw.indices.len();
        let (k, d) = (self.keypoints.dims()[1], self.model.shape().dim);
        let idx = Tensor::from_slice(&draw.indices, b, device)?;
        let z0 = self.keypoints.index_select(&idx, 0)?;
        let h0 = self.features.index_select(&idx, 0)?;
        let eps_z = Tensor::from_slice(&draw.keypoint_noise, (b, k, 3), device)?;
        let eps_h = Tensor::from_slice(&draw.feature_noise, (b, k, d), device)?;
        let z_t = self.model.diffuse(&z0, &eps_z, &draw.keypoint_t)?;
        let h_t = self.model.diffuse(&h0, &eps_h, &draw.feature_t)?;
        let target_z = self.model.training_target(&z0, &eps_z, &draw.keypoint_t)?;
        let target_h = self.model.training_target(&h0, &eps_h, &draw.feature_t)?;
        let lz = (self.model.keypoint_noise(&z_t, &draw.keypoint_t)? - target_z)?
            .sqr()?
            .mean_all()?;
        let lh = (self.model.feature_noise(&h_t, &z0, &draw.feature_t)? - target_h)?
            .sqr()?
            .mean_all()?;
        Ok((lz, lh))
    }

    /// One optimizer step; returns its losses (before the update).
    pub fn train_step(&mut self) -> Result<StepLosses> {
        let (lz, lh) = self.losses(&self.draw(self.step))?;
        let total = (&lz + &lh)?;
        let (kz, kh) = (lz.to_scalar::<f32>()?, lh.to_scalar::<f32>()?);
        let lr = self.options.lr_at(self.step);
        if !(kz + kh).is_finite() {
            return Err(DiffusionError::Diverged {
                step: self.step + 1,
                loss: f64::from(kz + kh),
                lr,
            });
        }
        self.adam.step(&total.backward()?, lr)?;
        self.step += 1;
        let line = StepLosses {
            step: self.step,
            keypoints: kz,
            features: kh,
        };
        self.log.push(line);
        Ok(line)
    }

    /// Trains up to step `until` (at most the configured steps), checkpointing on the way and
    /// calling `progress` after every step with the step's losses. Stopping earlier (or being
    /// killed) leaves the checkpoint to resume from.
    pub fn run_until(&mut self, until: u64, mut progress: impl FnMut(&StepLosses)) -> Result<()> {
        let until = until.min(self.options.steps);
        while self.step < until {
            let line = self.train_step()?;
            progress(&line);
            let every = self.checkpoints.as_ref().map_or(0, |c| c.every);
            if self.step == self.options.steps || (every > 0 && self.step.is_multiple_of(every)) {
                self.checkpoint()?;
            }
        }
        Ok(())
    }

    /// The model and the log.
    pub fn finish(self) -> Trained {
        Trained {
            model: self.model,
            log: self.log,
            resumed_from: self.resumed_from,
        }
    }

    fn checkpoint(&self) -> Result<()> {
        let Some(c) = &self.checkpoints else {
            return Ok(());
        };
        write_dir_atomically(&c.dir, |tmp| -> Result<()> {
            self.model.save(&tmp.join(MODEL_DIR))?;
            self.adam.save(&tmp.join(ADAM_FILE))?;
            let state = State {
                format: TRAIN_STATE_FORMAT.into(),
                step: self.step,
                options: self.options,
                latents: self.fingerprint.clone(),
                log: self
                    .log
                    .iter()
                    .map(|l| [l.keypoints.to_bits(), l.features.to_bits()])
                    .collect(),
            };
            let path = tmp.join(STATE_FILE);
            let text = serde_json::to_string(&state).map_err(DiffusionError::json(&path))?;
            std::fs::write(&path, text).map_err(DiffusionError::io(&path))
        })
    }
}

/// Trains a model on `latents` ([`Trainer`]), all configured steps, calling `progress` after
/// every step.
pub fn train(
    latents: &[PoseLatent],
    options: TrainOptions,
    checkpoints: Option<CheckpointPolicy>,
    progress: impl FnMut(&StepLosses),
) -> Result<Trained> {
    let mut trainer = Trainer::new(latents, options, checkpoints)?;
    trainer.run_until(options.steps, progress)?;
    Ok(trainer.finish())
}

fn log_from_bits(bits: &[[u32; 2]]) -> Vec<StepLosses> {
    bits.iter()
        .zip(1..)
        .map(|(b, step)| StepLosses {
            step,
            keypoints: f32::from_bits(b[0]),
            features: f32::from_bits(b[1]),
        })
        .collect()
}

/// The first of format, options and latents in which `state` differs from this run.
fn check_resume(path: &Path, state: &State, options: &TrainOptions, latents: &str) -> Result<()> {
    let checks = [
        (
            "state format",
            state.format.clone(),
            TRAIN_STATE_FORMAT.to_string(),
        ),
        (
            "options",
            format!("{:?}", state.options),
            format!("{options:?}"),
        ),
        (
            "latents (SHA-256)",
            state.latents.clone(),
            latents.to_string(),
        ),
    ];
    match checks
        .into_iter()
        .find(|(_, stored, requested)| stored != requested)
    {
        None => Ok(()),
        Some((field, stored, requested)) => Err(DiffusionError::ResumeMismatch {
            path: path.to_path_buf(),
            field,
            stored,
            requested,
        }),
    }
}
