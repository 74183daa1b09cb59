//! [`PoseNets`]: an extractor and an applier sharing one parameter map, with seeded
//! initialization and safetensors checkpoints.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use candle_core::Device;
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use crate::init::SeededInit;
use crate::{NetsConfig, NetsError, PoseApplier, PoseExtractor, Result};

/// The checkpoint format tag written beside the weights.
///
/// `npr-nets/2`: the configuration carries fixed length scales (earlier checkpoints divided
/// offsets by per-input statistics and must be retrained).
pub const CHECKPOINT_FORMAT: &str = "npr-nets/2";

/// The JSON file beside a checkpoint's safetensors.
#[derive(Serialize, Deserialize)]
struct CheckpointMeta {
    format: String,
    config: NetsConfig,
}

/// A pose extractor g (parameters under `extractor.`) and a pose applier h (under `applier.`),
/// trained jointly.
#[derive(Clone)]
pub struct PoseNets {
    config: NetsConfig,
    varmap: VarMap,
    extractor: PoseExtractor,
    applier: PoseApplier,
}

impl std::fmt::Debug for PoseNets {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoseNets")
            .field("config", &self.config)
            .field("parameters", &self.varmap.all_vars().len())
            .finish_non_exhaustive()
    }
}

impl PoseNets {
    /// Builds both networks with parameters drawn from `seed` (the same seed gives the same
    /// weights, bit for bit).
    pub fn new(config: NetsConfig, seed: u64, device: &Device) -> Result<Self> {
        config.validate()?;
        let varmap = VarMap::new();
        let (extractor, applier) =
            Self::networks(config, SeededInit::var_builder(&varmap, seed, device))?;
        Ok(Self {
            config,
            extractor,
            applier,
            varmap,
        })
    }

    /// g and h of `config` with their parameters from `vb`.
    fn networks(config: NetsConfig, vb: VarBuilder) -> Result<(PoseExtractor, PoseApplier)> {
        Ok((
            PoseExtractor::new(config.variant, config.extractor, vb.pp("extractor"))?,
            PoseApplier::new(config.variant, config.applier, vb.pp("applier"))?,
        ))
    }

    /// The sizes.
    pub fn config(&self) -> &NetsConfig {
        &self.config
    }

    /// The pose extractor g.
    pub fn extractor(&self) -> &PoseExtractor {
        &self.extractor
    }

    /// The pose applier h.
    pub fn applier(&self) -> &PoseApplier {
        &self.applier
    }

    /// Every parameter by name (pass `varmap().all_vars()` to an optimizer).
    pub fn varmap(&self) -> &VarMap {
        &self.varmap
    }

    /// The device the parameters live on.
    pub fn device(&self) -> Device {
        self.varmap
            .all_vars()
            .first()
            .map_or(Device::Cpu, |v| v.device().clone())
    }

    /// A copy of these networks with parameters of their own, set to `values` (every parameter
    /// by name, e.g. [`crate::ParameterAverage::values`]); these networks are unchanged. Fails
    /// with [`NetsError::ParametersMismatch`] unless `values` holds exactly these networks'
    /// parameters with their shapes and dtypes.
    pub fn with_parameters(&self, values: &BTreeMap<String, candle_core::Tensor>) -> Result<Self> {
        let copy = Self::new(self.config, 0, &self.device())?;
        copy.set_parameters(values)?.map_or(Ok(copy), |tensors| {
            Err(NetsError::ParametersMismatch {
                tensors: Box::new(tensors),
            })
        })
    }

    /// Sets every parameter from `values` when it holds exactly these parameters; otherwise
    /// sets nothing and returns how they differ.
    fn set_parameters(
        &self,
        values: &BTreeMap<String, candle_core::Tensor>,
    ) -> Result<Option<crate::TensorMismatch>> {
        let vars = self
            .varmap
            .data()
            .lock()
            .map_err(|_| crate::error::poisoned_lock())?;
        let expected = vars
            .iter()
            .map(|(name, var)| (name.clone(), var.as_tensor()));
        if let Some(tensors) = crate::TensorMismatch::between(expected, values) {
            return Ok(Some(tensors));
        }
        for (name, t) in values {
            vars[name].set(t)?;
        }
        Ok(None)
    }

    /// The JSON configuration file of a checkpoint at `weights`: the same path with extension
    /// `.json`.
    pub fn config_path(weights: &Path) -> PathBuf {
        weights.with_extension("json")
    }

    /// Writes the parameters to `weights` (safetensors) and the configuration to
    /// [`PoseNets::config_path`].
    pub fn save(&self, weights: &Path) -> Result<()> {
        let meta = CheckpointMeta {
            format: CHECKPOINT_FORMAT.into(),
            config: self.config,
        };
        let json_path = Self::config_path(weights);
        let json = serde_json::to_string_pretty(&meta).map_err(|source| NetsError::Json {
            path: json_path.clone(),
            source,
        })?;
        std::fs::write(&json_path, json).map_err(|source| NetsError::Io {
            path: json_path,
            source,
        })?;
        crate::save_varmap(&self.varmap, weights)?;
        Ok(())
    }

    /// Reads a checkpoint written by [`PoseNets::save`]; fails with
    /// [`NetsError::CheckpointMismatch`] unless the file holds exactly the parameters of the
    /// configured networks, with their shapes and dtypes.
    pub fn load(weights: &Path, device: &Device) -> Result<Self> {
        let json_path = Self::config_path(weights);
        let text = std::fs::read_to_string(&json_path).map_err(|source| NetsError::Io {
            path: json_path.clone(),
            source,
        })?;
        let json_error = |source| NetsError::Json {
            path: json_path.clone(),
            source,
        };
        // The format first: an older checkpoint's configuration may not parse at all.
        let value: serde_json::Value = serde_json::from_str(&text).map_err(json_error)?;
        let format = value.get("format").and_then(|f| f.as_str()).unwrap_or("");
        if format != CHECKPOINT_FORMAT {
            return Err(NetsError::InvalidConfig(format!(
                "{}: checkpoint format {format:?}, this version reads {CHECKPOINT_FORMAT:?}; \
                 retrain the model",
                json_path.display(),
            )));
        }
        let meta: CheckpointMeta = serde_json::from_value(value).map_err(json_error)?;
        if weights.exists() {
            crate::check_fits(&json_path, weights, device, |vb| {
                Self::networks(meta.config, vb)
            })?;
        }
        let nets = Self::new(meta.config, 0, device).map_err(|e| match e {
            NetsError::InvalidConfig(message) => {
                NetsError::InvalidConfig(format!("{}: {message}", json_path.display()))
            }
            e => e,
        })?;
        if !weights.exists() {
            return Err(NetsError::Io {
                path: weights.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
            });
        }
        crate::verify_tensors(weights)?;
        let stored: BTreeMap<String, candle_core::Tensor> =
            candle_core::safetensors::load(weights, device)?
                .into_iter()
                .collect();
        match nets.set_parameters(&stored)? {
            None => Ok(nets),
            Some(tensors) => Err(NetsError::CheckpointMismatch {
                path: weights.to_path_buf(),
                tensors: Box::new(tensors),
            }),
        }
    }
}
