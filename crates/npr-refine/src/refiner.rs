//! The refinement network α: a latent `Z = {(z_k, h_k)}` → `Z′` (Eq. 5).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use candle_core::{Device, Module, Tensor};
use candle_nn::{VarBuilder, VarMap};
use npr_nets::layers::{Dense, FullAttention, FullAttentionConfig};
use npr_nets::{PoseExtractor, PoseLatent, SeededInit};
use serde::{Deserialize, Serialize};

use crate::{RefineError, RefineTarget, RefinerConfig, Result};

/// The file name α's weights are stored under, in a checkpoint and in a model folder's
/// `refined/<target>/` (its configuration beside it, [`Refinement::config_path`]).
pub const REFINEMENT_FILE: &str = "refiner.safetensors";

/// The format tag of a stored refinement's JSON file.
pub const REFINEMENT_FORMAT: &str = "npr-refinement/1";

/// α: a shallow permutation-equivariant transformer over the `K` latent tokens.
///
/// - token `k`: `[z_k, h_k]`, the keypoint `z_k  3` and its feature `h_k  D` (no index or
///   positional encoding of `k`: permuting the tokens permutes the output);
/// - `embed` (3 + D → width), `depth` [`FullAttention`] blocks (multi-head self-attention among
///   all K tokens, with the block's learned encoding of the keypoint coordinates, and an MLP),
///   `out` (width → 3 + D) zero-initialized;
/// - output: `[z′_k, h′_k] = [z_k, h_k] + out(…)`, so α is exactly the identity at
///   initialization (the zero layer adds exact zeros).
///
/// Checkpoint names (under the builder's prefix): `embed`, `block{i}`, `out`.
#[derive(Clone, Debug)]
pub struct Refiner {
    config: RefinerConfig,
    embed: Dense,
    blocks: Vec<FullAttention>,
    out: Dense,
}

impl Refiner {
    /// Builds the layers from `vb`; `config` is validated first.
    pub fn new(config: RefinerConfig, vb: VarBuilder) -> Result<Self> {
        config.validate()?;
        let tokens = 3 + config.latent_dim;
        let block = FullAttentionConfig {
            dim: config.width,
            heads: config.heads,
            mlp_hidden: config.mlp_hidden,
            norm: config.norm,
        };
        Ok(Self {
            config,
            embed: Dense::new(tokens, config.width, vb.pp("embed"))?,
            blocks: (0..config.depth)
                .map(|i| FullAttention::new(block, vb.pp(format!("block{i}"))))
                .collect::<candle_core::Result<_>>()?,
            out: Dense::zeroed(config.width, tokens, vb.pp("out"))?,
        })
    }

    /// The sizes.
    pub fn config(&self) -> &RefinerConfig {
        &self.config
    }

    /// `Z  #K by 3`, `H  #K by D` → `(Z′  #K by 3, H′  #K by D)`.
    pub fn forward(&self, keypoints: &Tensor, features: &Tensor) -> Result<(Tensor, Tensor)> {
        let d = self.config.latent_dim;
        let got = features.dims().get(1).copied().unwrap_or(0);
        if got != d {
            return Err(RefineError::LatentWidth {
                index: 0,
                expected: d,
                got,
            });
        }
        let tokens = Tensor::cat(&[keypoints, features], 1)?;
        let mut x = self.embed.forward(&tokens)?;
        for block in &self.blocks {
            x = block.forward(&x, keypoints)?;
        }
        let refined = (&tokens + self.out.forward(&x)?)?;
        // The applier gathers rows with `index_select`, which needs contiguous tensors.
        Ok((
            refined.narrow(1, 0, 3)?.contiguous()?,
            refined.narrow(1, 3, d)?.contiguous()?,
        ))
    }

    /// `α(Z)`: the refined keypoints and features, with the global code recomputed from the
    /// refined features by the (frozen) `extractor` ([`PoseLatent::from_keypoints`]). Separate
    /// anchors (an extractor sampling at rest) stay the input's: they say where each keypoint
    /// sits on the source template at rest, which refinement does not change; otherwise the
    /// refined keypoints are their own anchors, so h's keypoint lookup follows them.
    pub fn refine(&self, latent: &PoseLatent, extractor: &PoseExtractor) -> Result<PoseLatent> {
        let (keypoints, features) = self.forward(latent.keypoints(), latent.features())?;
        Ok(PoseLatent::from_keypoints(keypoints, features, extractor)?
            .with_anchors_of(latent.separate_anchors())?)
    }
}

/// Which target template a refinement was fitted on.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FittedOn {
    /// The template's name.
    pub name: String,
    /// [`RefineTarget::fingerprint`] of it.
    pub fingerprint: String,
}

/// What a stored refinement records beside its weights.
#[derive(Serialize, Deserialize)]
struct RefinementMeta {
    format: String,
    config: RefinerConfig,
    fitted_on: Option<FittedOn>,
}

/// A [`Refiner`] with its own parameter map (separate from g's and h's, so an optimizer over
/// it never touches them), seeded initialization, and safetensors storage with its
/// configuration and the target it was fitted on beside it as JSON.
#[derive(Clone)]
pub struct Refinement {
    varmap: VarMap,
    refiner: Refiner,
    fitted_on: Option<FittedOn>,
}

impl std::fmt::Debug for Refinement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Refinement")
            .field("config", self.refiner.config())
            .field("parameters", &self.varmap.all_vars().len())
            .field("fitted_on", &self.fitted_on)
            .finish()
    }
}

impl Refinement {
    /// α with parameters drawn from `seed` (the same seed gives the same weights bit for bit),
    /// the identity map.
    pub fn new(config: RefinerConfig, seed: u64, device: &Device) -> Result<Self> {
        let varmap = VarMap::new();
        let refiner = Refiner::new(config, SeededInit::var_builder(&varmap, seed, device))?;
        Ok(Self {
            varmap,
            refiner,
            fitted_on: None,
        })
    }

    /// The network.
    pub fn refiner(&self) -> &Refiner {
        &self.refiner
    }

    /// α's parameters only (what an optimizer of the refinement updates).
    pub fn varmap(&self) -> &VarMap {
        &self.varmap
    }

    /// The target it was fitted on (none before a fit).
    pub fn fitted_on(&self) -> Option<&FittedOn> {
        self.fitted_on.as_ref()
    }

    /// Records the target it is fitted on.
    pub fn set_fitted_on(&mut self, target: &RefineTarget) {
        self.fitted_on = Some(FittedOn {
            name: target.name().to_string(),
            fingerprint: target.fingerprint().to_string(),
        });
    }

    /// Fails with [`RefineError::WrongTarget`] unless it was fitted on `target` (same
    /// fingerprint); an unfitted refinement (the identity) fits any target.
    pub fn check_target(&self, target: &RefineTarget) -> Result<()> {
        match &self.fitted_on {
            Some(f) if f.fingerprint != target.fingerprint() => Err(RefineError::WrongTarget {
                fitted_name: f.name.clone(),
                fitted: f.fingerprint.clone(),
                target: target.name().to_string(),
                actual: target.fingerprint().to_string(),
            }),
            _ => Ok(()),
        }
    }

    /// The JSON file beside the weights at `weights`: the same path with extension `.json`.
    pub fn config_path(weights: &Path) -> PathBuf {
        weights.with_extension("json")
    }

    /// Writes the parameters to `weights` (safetensors) and the configuration and target to
    /// [`Refinement::config_path`].
    pub fn save(&self, weights: &Path) -> Result<()> {
        let meta = RefinementMeta {
            format: REFINEMENT_FORMAT.into(),
            config: *self.refiner.config(),
            fitted_on: self.fitted_on.clone(),
        };
        let json_path = Self::config_path(weights);
        let text = serde_json::to_string_pretty(&meta).map_err(RefineError::json(&json_path))?;
        std::fs::write(&json_path, text).map_err(RefineError::io(&json_path))?;
        npr_nets::save_varmap(&self.varmap, weights)?;
        Ok(())
    }

    /// Reads a refinement written by [`Refinement::save`]; fails with
    /// [`RefineError::BadCheckpoint`] unless the file holds exactly α's parameters with their
    /// shapes.
    pub fn load(weights: &Path, device: &Device) -> Result<Self> {
        let json_path = Self::config_path(weights);
        let text = std::fs::read_to_string(&json_path).map_err(RefineError::io(&json_path))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(RefineError::json(&json_path))?;
        let format = value.get("format").and_then(|f| f.as_str()).unwrap_or("");
        if format != REFINEMENT_FORMAT {
            return Err(RefineError::BadCheckpoint {
                path: json_path,
                message: format!(
                    "refinement format {format:?}, this version reads {REFINEMENT_FORMAT:?}; \
                     fit the refinement again"
                ),
            });
        }
        let meta: RefinementMeta =
            serde_json::from_value(value).map_err(RefineError::json(&json_path))?;
        meta.config
            .validate()
            .map_err(|e| RefineError::BadCheckpoint {
                path: json_path.clone(),
                message: format!("{e}; the file is damaged: fit the refinement again"),
            })?;
        npr_nets::check_fits(&json_path, weights, device, |vb| {
            Refiner::new(meta.config, vb)
        })?;
        let mut refinement = Self::new(meta.config, 0, device)?;
        refinement.fitted_on = meta.fitted_on;
        npr_nets::verify_tensors(weights)?;
        let stored: BTreeMap<String, Tensor> = candle_core::safetensors::load(weights, device)
            .map_err(|e| RefineError::BadCheckpoint {
                path: weights.to_path_buf(),
                message: format!("cannot read the weights ({e}); fit the refinement again"),
            })?
            .into_iter()
            .collect();
        refinement.set_parameters(weights, &stored)?;
        Ok(refinement)
    }

    /// Sets every parameter from `stored`, which must hold exactly them with their shapes.
    fn set_parameters(&mut self, path: &Path, stored: &BTreeMap<String, Tensor>) -> Result<()> {
        let vars =
            self.varmap.data().lock().map_err(|_| {
                RefineError::option("parameters", "the parameter map lock is poisoned")
            })?;
        let expected: BTreeSet<&String> = vars.keys().collect();
        let found: BTreeSet<&String> = stored.keys().collect();
        let wrong_shape: Vec<&String> = stored
            .iter()
            .filter(|(n, t)| vars.get(*n).is_some_and(|v| v.shape() != t.shape()))
            .map(|(n, _)| n)
            .collect();
        if expected != found || !wrong_shape.is_empty() {
            return Err(RefineError::BadCheckpoint {
                path: path.to_path_buf(),
                message: format!(
                    "the weights do not match the configuration beside them: missing {:?}, \
                     unexpected {:?}, wrong shape {wrong_shape:?}",
                    expected.difference(&found).collect::<Vec<_>>(),
                    found.difference(&expected).collect::<Vec<_>>(),
                ),
            });
        }
        for (name, t) in stored {
            vars[name].set(t)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npr_nets::layers::NormKind;
    use proptest::prelude::*;

    const K: usize = 6;
    const D: usize = 8;

    /// α with a non-zero output layer (the zero one would make every test trivially pass).
    fn moved_alpha() -> Refinement {
        let config = RefinerConfig {
            latent_dim: D,
            width: 8,
            depth: 2,
            heads: 2,
            mlp_hidden: 16,
            norm: NormKind::Layer,
        };
        let r = Refinement::new(config, 5, &Device::Cpu).unwrap();
        for (name, var) in r.varmap().data().lock().unwrap().iter() {
            if name.starts_with("out.") {
                let v: Vec<f32> = (0..var.elem_count())
                    .map(|i| 0.1 * (0.9 * i as f32 + 0.2).cos())
                    .collect();
                var.set(&Tensor::from_vec(v, var.shape(), &Device::Cpu).unwrap())
                    .unwrap();
            }
        }
        r
    }

    fn rows(t: &Tensor) -> Vec<Vec<f32>> {
        t.to_vec2().unwrap()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]

        /// Permuting the K tokens permutes α's output the same way (no index encoding).
        #[test]
        fn alpha_is_permutation_equivariant(
            values in prop::collection::vec(-1.0f32..1.0, K * (3 + D)),
            perm in Just((0..K).collect::<Vec<usize>>()).prop_shuffle(),
        ) {
            let alpha = moved_alpha();
            let dev = &Device::Cpu;
            let (kp, ft): (Vec<&[f32]>, Vec<&[f32]>) =
                values.chunks(3 + D).map(|r| r.split_at(3)).unzip();
            let tensor = |rows: Vec<&[f32]>, w: usize| {
                Tensor::from_vec(rows.concat(), (K, w), dev).unwrap()
            };
            fn permuted<'a>(rows: &[&'a [f32]], perm: &[usize]) -> Vec<&'a [f32]> {
                perm.iter().map(|&i| rows[i]).collect()
            }
            let (z, h) = alpha
                .refiner()
                .forward(&tensor(kp.clone(), 3), &tensor(ft.clone(), D))
                .unwrap();
            let (zp, hp) = alpha
                .refiner()
                .forward(&tensor(permuted(&kp, &perm), 3), &tensor(permuted(&ft, &perm), D))
                .unwrap();
            prop_assert!(rows(&z) != kp.iter().map(|r| r.to_vec()).collect::<Vec<_>>());
            let (z, h, zp, hp) = (rows(&z), rows(&h), rows(&zp), rows(&hp));
            for (j, &i) in perm.iter().enumerate() {
                for (a, b) in z[i].iter().chain(&h[i]).zip(zp[j].iter().chain(&hp[j])) {
                    prop_assert!((a - b).abs() < 1e-5, "token {i}: {a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn rejects_latents_of_another_width() {
        let alpha = moved_alpha();
        let z = Tensor::zeros((K, 3), candle_core::DType::F32, &Device::Cpu).unwrap();
        let h = Tensor::zeros((K, D + 1), candle_core::DType::F32, &Device::Cpu).unwrap();
        match alpha.refiner().forward(&z, &h) {
            Err(RefineError::LatentWidth { expected, got, .. }) => {
                assert_eq!((expected, got), (D, D + 1))
            }
            r => panic!("expected LatentWidth, got {r:?}"),
        }
    }
}
