//! [`LatentDiffusion`]: both stages with their schedule, standardization and anchors.

use std::path::Path;

use candle_core::{Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use npr_nets::SeededInit;
use serde::{Deserialize, Serialize};

use crate::{
    DiffusionConfig, DiffusionError, FeatureDiffusion, KeypointDiffusion, LatentSet, LatentStats,
    NoiseSchedule, Result,
};

/// The format tag of a stored model's `config.json`.
pub const DIFFUSION_FORMAT: &str = "npr-diffusion/1";

const CONFIG_FILE: &str = "config.json";
const WEIGHTS_FILE: &str = "weights.safetensors";
const STATS_FILE: &str = "stats.safetensors";
const ANCHORS: &str = "anchors";

/// The latents a model generates: `K` keypoints with `D` feature channels, and whether they
/// carry the model's anchors.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LatentShape {
    /// `K`.
    pub keypoints: usize,
    /// `D`.
    pub dim: usize,
    /// Separate anchors shared by every latent (an extractor sampling at rest).
    pub anchored: bool,
}

#[derive(Serialize, Deserialize)]
struct StoredConfig {
    format: String,
    config: DiffusionConfig,
    shape: LatentShape,
}

/// The cascaded diffusion model of one identity (Sec. 3.5): [`KeypointDiffusion`] and
/// [`FeatureDiffusion`] on one parameter map (names `keypoints.…`, `features.…`), the
/// [`NoiseSchedule`], the [`LatentStats`] the latents are standardized with and, for an
/// extractor sampling at rest, the anchors every generated latent carries.
///
/// Stored as a folder: `config.json` (sizes, latent shape), `weights.safetensors`,
/// `stats.safetensors` (the statistics and the anchors `K by 3`).
#[derive(Clone)]
pub struct LatentDiffusion {
    varmap: VarMap,
    keypoints: KeypointDiffusion,
    features: FeatureDiffusion,
    schedule: NoiseSchedule,
    stats: LatentStats,
    anchors: Option<Tensor>,
    standardized_anchors: Option<Tensor>,
    config: DiffusionConfig,
    shape: LatentShape,
}

impl std::fmt::Debug for LatentDiffusion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LatentDiffusion")
            .field("config", &self.config)
            .field("shape", &self.shape)
            .field("parameters", &self.varmap.all_vars().len())
            .finish()
    }
}

impl LatentDiffusion {
    /// A model for the latents of `set` (its statistics and anchors), parameters drawn from
    /// `seed` (the same seed gives the same weights bit for bit).
    pub fn new(config: DiffusionConfig, set: &LatentSet, seed: u64) -> Result<Self> {
        let shape = LatentShape {
            keypoints: set.keypoint_count(),
            dim: set.dim(),
            anchored: set.anchors().is_some(),
        };
        let stats = LatentStats::of(set, config.standardization)?;
        Self::build(
            config,
            shape,
            stats,
            set.anchors().cloned(),
            seed,
            set.device(),
        )
    }

    /// The two denoisers of `config` for latents of `shape`, parameters from `vb`.
    fn networks(
        config: DiffusionConfig,
        shape: LatentShape,
        vb: VarBuilder,
    ) -> Result<(KeypointDiffusion, FeatureDiffusion)> {
        let keypoints =
            KeypointDiffusion::new(config.keypoint_denoiser, shape.anchored, vb.pp("keypoints"))?;
        let features = FeatureDiffusion::new(
            config.feature_denoiser,
            shape.dim,
            shape.anchored,
            vb.pp("features"),
        )?;
        Ok((keypoints, features))
    }

    fn build(
        config: DiffusionConfig,
        shape: LatentShape,
        stats: LatentStats,
        anchors: Option<Tensor>,
        seed: u64,
        device: &Device,
    ) -> Result<Self> {
        config.validate()?;
        let varmap = VarMap::new();
        let (keypoints, features) = Self::networks(
            config,
            shape,
            SeededInit::var_builder(&varmap, seed, device),
        )?;
        let standardized_anchors = anchors
            .as_ref()
            .map(|a| stats.standardize_anchors(a))
            .transpose()?;
        Ok(Self {
            varmap,
            keypoints,
            features,
            schedule: NoiseSchedule::new(config.schedule)?,
            stats,
            anchors,
            standardized_anchors,
            config,
            shape,
        })
    }

    /// The sizes.
    pub fn config(&self) -> &DiffusionConfig {
        &self.config
    }

    /// What it generates.
    pub fn shape(&self) -> LatentShape {
        self.shape
    }

    /// The schedule.
    pub fn schedule(&self) -> &NoiseSchedule {
        &self.schedule
    }

    /// The standardization.
    pub fn stats(&self) -> &LatentStats {
        &self.stats
    }

    /// The anchors `K by 3` every generated latent carries (an extractor sampling at rest).
    pub fn anchors(&self) -> Option<&Tensor> {
        self.anchors.as_ref()
    }

    /// Stage 1.
    pub fn keypoint_stage(&self) -> &KeypointDiffusion {
        &self.keypoints
    }

    /// Stage 2.
    pub fn feature_stage(&self) -> &FeatureDiffusion {
        &self.features
    }

    /// Both stages' parameters (what the optimizer updates).
    pub fn varmap(&self) -> &VarMap {
        &self.varmap
    }

    /// The device of the parameters.
    pub fn device(&self) -> &Device {
        self.stats.device()
    }

    /// Stage 1's noise prediction on standardized keypoints `z_t  B by K by 3` at `t  B`.
    pub fn keypoint_noise(&self, z_t: &Tensor, t: &[usize]) -> Result<Tensor> {
        Ok(self
            .keypoints
            .predict_noise(z_t, self.standardized_anchors.as_ref(), t)?)
    }

    /// Stage 2's noise prediction on standardized features `h_t  B by K by D` given the
    /// standardized clean keypoints `z_0  B by K by 3` at `t  B`.
    pub fn feature_noise(&self, h_t: &Tensor, z_0: &Tensor, t: &[usize]) -> Result<Tensor> {
        Ok(self
            .features
            .predict_noise(h_t, z_0, self.standardized_anchors.as_ref(), t)?)
    }

    /// `x_t = √ᾱ_t x_0 + √(1 − ᾱ_t) ε` for each set of the batch (`x_0`, `ε`  `B by K by C`,
    /// `t  B`).
    pub fn diffuse(&self, x0: &Tensor, noise: &Tensor, t: &[usize]) -> Result<Tensor> {
        let (a, b) = self.forward_columns(t)?;
        Ok((x0.broadcast_mul(&a)? + noise.broadcast_mul(&b)?)?)
    }

    /// What the denoisers learn to output for clean data `x_0` diffused with `noise` (both
    /// `B by K by C`) to `t  B` ([`crate::Prediction::target`] of the configured prediction).
    pub fn training_target(&self, x0: &Tensor, noise: &Tensor, t: &[usize]) -> Result<Tensor> {
        let (a, b) = self.forward_columns(t)?;
        self.config.prediction.target(x0, noise, &a, &b)
    }

    /// The forward coefficients `√ᾱ_t` and `√(1 − ᾱ_t)` of each set's `t`, as `B by 1 by 1`.
    fn forward_columns(&self, t: &[usize]) -> Result<(Tensor, Tensor)> {
        let (a, b): (Vec<f32>, Vec<f32>) = t
            .iter()
            .map(|&i| {
                let (a, b) = self.schedule.forward_coefficients(i);
                (a as f32, b as f32)
            })
            .unzip();
        let column = |v: Vec<f32>| Tensor::from_vec(v, (t.len(), 1, 1), self.device());
        Ok((column(a)?, column(b)?))
    }

    /// Writes the model folder `dir` (created if missing; its files replaced).
    pub fn save(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(DiffusionError::io(dir))?;
        let stored = StoredConfig {
            format: DIFFUSION_FORMAT.into(),
            config: self.config,
            shape: self.shape,
        };
        let path = dir.join(CONFIG_FILE);
        let text = serde_json::to_string_pretty(&stored).map_err(DiffusionError::json(&path))?;
        std::fs::write(&path, text).map_err(DiffusionError::io(&path))?;
        npr_nets::save_varmap(&self.varmap, &dir.join(WEIGHTS_FILE))?;
        let mut tensors = self.stats.tensors();
        if let Some(a) = &self.anchors {
            tensors.insert(ANCHORS.into(), a.clone());
        }
        npr_nets::save_tensors(&tensors, &dir.join(STATS_FILE))?;
        Ok(())
    }

    /// Reads a model folder written by [`LatentDiffusion::save`].
    pub fn load(dir: &Path, device: &Device) -> Result<Self> {
        let path = dir.join(CONFIG_FILE);
        let bad = |path: &Path, message: String| DiffusionError::BadCheckpoint {
            path: path.to_path_buf(),
            message,
        };
        if !path.is_file() {
            return Err(bad(
                dir,
                format!("not a diffusion model folder (no {CONFIG_FILE}); train one first"),
            ));
        }
        let text = std::fs::read_to_string(&path).map_err(DiffusionError::io(&path))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(DiffusionError::json(&path))?;
        let format = value.get("format").and_then(|f| f.as_str()).unwrap_or("");
        if format != DIFFUSION_FORMAT {
            return Err(bad(
                &path,
                format!("format {format:?}, this version reads {DIFFUSION_FORMAT:?}; train again"),
            ));
        }
        let stored: StoredConfig =
            serde_json::from_value(value).map_err(DiffusionError::json(&path))?;
        let stats_path = dir.join(STATS_FILE);
        npr_nets::verify_tensors(&stats_path)?;
        let mut tensors: std::collections::HashMap<String, Tensor> =
            candle_core::safetensors::load(&stats_path, device)
                .map_err(|e| bad(&stats_path, format!("cannot read the statistics ({e})")))?;
        let anchors = tensors.remove(ANCHORS);
        let k = stored.shape.keypoints;
        if anchors.is_some() != stored.shape.anchored
            || anchors.as_ref().is_some_and(|a| a.dims() != [k, 3])
        {
            return Err(bad(
                &stats_path,
                format!(
                    "anchors {:?} do not match {CONFIG_FILE} (anchored: {}, {k} keypoints); the \
                     folder mixes two models",
                    anchors.as_ref().map(|a| a.dims().to_vec()),
                    stored.shape.anchored
                ),
            ));
        }
        let stats = LatentStats::from_tensors(
            &mut tensors,
            stored.config.standardization,
            k,
            stored.shape.dim,
            device,
        )
        .map_err(|e| {
            bad(
                &stats_path,
                format!("{e}; the folder is damaged: train again"),
            )
        })?;
        let weights = dir.join(WEIGHTS_FILE);
        if weights.exists() {
            stored.config.validate()?;
            npr_nets::check_fits(&path, &weights, device, |vb| {
                Self::networks(stored.config, stored.shape, vb)
            })?;
        }
        let model = Self::build(stored.config, stored.shape, stats, anchors, 0, device)?;
        npr_nets::verify_tensors(&weights)?;
        let mut varmap = model.varmap.clone();
        let expected = varmap.all_vars().len();
        let found = candle_core::safetensors::load(&weights, device)
            .map_err(|e| bad(&weights, format!("cannot read the weights ({e})")))?
            .len();
        varmap.load(&weights).map_err(|e| {
            bad(
                &weights,
                format!("the weights do not match {CONFIG_FILE} ({e}); train again"),
            )
        })?;
        if found != expected {
            return Err(bad(
                &weights,
                format!("{found} tensors stored, the configuration has {expected}; train again"),
            ));
        }
        Ok(model)
    }
}
