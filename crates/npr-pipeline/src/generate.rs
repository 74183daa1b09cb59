//! Pose generation (npr-diffusion, paper Sec. 3.5): a cascaded diffusion model of one
//! identity's pose latents stored in its model folder, and generated latents decoded on any
//! target.
//!
//! A model folder gains `diffusion/`, written atomically when training finishes:
//! - `config.json`, `weights.safetensors`, `stats.safetensors`: the [`LatentDiffusion`] (sizes,
//!   both denoisers, the per-channel standardization and, for an extractor sampling at rest,
//!   the anchors every generated latent carries);
//! - `train.json`: the training options and the number of training poses;
//! - `loss-log.jsonl`: one line per step (`step`, `keypoints`, `features`);
//! - `latents.safetensors` + `latents.json`: the training poses' latents as g extracts them,
//!   with the SHA-256 of the poses, reused while the poses are the same;
//! - `checkpoint/` while training runs (gone when it completes).
//!
//! Saving other networks into the model folder drops `diffusion/` ([`PoseModel::save`]): its
//! latents belong to the networks that extracted them.

use std::io::Write;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use npr_diffusion::{
    CheckpointPolicy, LatentDiffusion, SampleOptions, SampleProgress, StepLosses, TrainOptions,
    Trained,
};
use npr_geom::TriMesh;
use npr_nets::PoseLatent;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::model::{read_json, write_json};
use crate::{PipelineError, PoseModel, Result};

/// The subfolder of a model folder holding the diffusion model.
pub const DIFFUSION_DIR: &str = "diffusion";

const LATENTS_FILE: &str = "latents.safetensors";
const LATENTS_INFO: &str = "latents.json";
const TRAIN_FILE: &str = "train.json";
const LOG_FILE: &str = "loss-log.jsonl";

#[derive(Serialize, Deserialize)]
struct LatentsInfo {
    poses: String,
    count: usize,
}

#[derive(Serialize, Deserialize)]
struct TrainInfo {
    options: TrainOptions,
    poses: usize,
}

impl PoseModel {
    /// `model_dir/diffusion`.
    pub fn diffusion_dir(model_dir: &Path) -> PathBuf {
        model_dir.join(DIFFUSION_DIR)
    }

    /// The latents g extracts from `poses` (the source's training poses in its own frame),
    /// read from `diffusion/latents.safetensors` when it was written for the same poses (bit
    /// for bit), else extracted and cached there.
    pub fn training_latents(&self, model_dir: &Path, poses: &[TriMesh]) -> Result<Vec<PoseLatent>> {
        let dir = Self::diffusion_dir(model_dir);
        let fingerprint = poses_fingerprint(poses);
        let device = self.nets().device();
        if let Some(cached) = read_latents(&dir, &fingerprint, &device)? {
            return Ok(cached);
        }
        // Cut from g's graph: kept, the graphs of every pose's forward pass would stay alive.
        let latents = poses
            .iter()
            .map(|p| Ok(self.extract(p)?.detach()))
            .collect::<Result<Vec<_>>>()?;
        std::fs::create_dir_all(&dir).map_err(PipelineError::io(&dir))?;
        write_latents(&dir, &latents, &fingerprint)?;
        Ok(latents)
    }

    /// Trains the diffusion model on the latents of `poses` ([`PoseModel::training_latents`])
    /// and stores it in `model_dir/diffusion/`. A killed run resumes from `checkpoint/` there
    /// as `resume` says ([`crate::Resume::DIFFUSION`] by default); `progress` is called after every step. A second training on the same
    /// model folder at the same time is refused ([`npr_fs::FolderLock`]).
    pub fn train_diffusion(
        &self,
        model_dir: &Path,
        poses: &[TriMesh],
        options: TrainOptions,
        resume: crate::Resume,
        progress: impl FnMut(&StepLosses),
    ) -> Result<Trained> {
        let dir = Self::diffusion_dir(model_dir);
        let _lock = npr_fs::FolderLock::acquire(&dir)?;
        let latents = self.training_latents(model_dir, poses)?;
        let checkpoints = CheckpointPolicy {
            dir: dir.join("checkpoint"),
            every: resume.checkpoint_every,
            fresh: resume.fresh,
        };
        let trained = npr_diffusion::train(&latents, options, Some(checkpoints), progress)?;
        let fingerprint = poses_fingerprint(poses);
        npr_fs::write_dir_atomically(&dir, |tmp| -> Result<()> {
            trained.model.save(tmp)?;
            write_latents(tmp, &latents, &fingerprint)?;
            let info = TrainInfo {
                options,
                poses: poses.len(),
            };
            write_json(&tmp.join(TRAIN_FILE), &info)?;
            let path = tmp.join(LOG_FILE);
            let mut file = std::fs::File::create(&path).map_err(PipelineError::io(&path))?;
            for l in &trained.log {
                let json = serde_json::json!({
                    "step": l.step, "keypoints": l.keypoints, "features": l.features
                });
                writeln!(file, "{json}").map_err(PipelineError::io(&path))?;
            }
            Ok(())
        })?;
        Ok(trained)
    }

    /// The diffusion model stored in `model_dir/diffusion/`, checked against this model's
    /// networks (same `K`, `D` and sampling frame).
    pub fn load_diffusion(&self, model_dir: &Path, device: &Device) -> Result<LatentDiffusion> {
        let dir = Self::diffusion_dir(model_dir);
        let diffusion = LatentDiffusion::load(&dir, device)?;
        let e = &self.nets().config().extractor;
        let shape = diffusion.shape();
        let rest = self.samples_at_rest();
        if (shape.keypoints, shape.dim, shape.anchored) != (e.keypoints, e.latent_dim, rest) {
            return Err(PipelineError::BadCheckpoint {
                path: dir,
                message: format!(
                    "the diffusion model generates {} keypoints of {} channels (anchored: {}) \
                     but the networks have {} of {} (sampling at rest: {rest}); train it again \
                     with `npr train-diffusion`",
                    shape.keypoints, shape.dim, shape.anchored, e.keypoints, e.latent_dim
                ),
            });
        }
        Ok(diffusion)
    }

    /// The diffusion model stored in `model_dir/diffusion/` when it was trained with `options`
    /// on `poses` (bit for bit), so a protocol can reuse it; `None` when there is none or it
    /// was trained otherwise.
    pub fn stored_diffusion(
        &self,
        model_dir: &Path,
        poses: &[TriMesh],
        options: &TrainOptions,
        device: &Device,
    ) -> Result<Option<LatentDiffusion>> {
        let dir = Self::diffusion_dir(model_dir);
        let (train_path, latents_path) = (dir.join(TRAIN_FILE), dir.join(LATENTS_INFO));
        if !train_path.is_file() || !latents_path.is_file() {
            return Ok(None);
        }
        let trained: TrainInfo = read_json(&train_path)?;
        let latents: LatentsInfo = read_json(&latents_path)?;
        if trained.options != *options || latents.poses != poses_fingerprint(poses) {
            return Ok(None);
        }
        self.load_diffusion(model_dir, device).map(Some)
    }

    /// `count` latents sampled from `diffusion` (global codes by this model's g), ready for
    /// [`PoseModel::decode`] on any target.
    pub fn generate(
        &self,
        diffusion: &LatentDiffusion,
        count: usize,
        options: &SampleOptions,
        progress: impl FnMut(&SampleProgress),
    ) -> Result<Vec<PoseLatent>> {
        Ok(diffusion.sample(count, options, self.nets().extractor(), progress)?)
    }
}

/// SHA-256 over the poses' vertex and face buffers ([`npr_refine::fingerprint`] of each).
fn poses_fingerprint(poses: &[TriMesh]) -> String {
    let mut h = Sha256::new();
    for p in poses {
        h.update(npr_refine::fingerprint(p).as_bytes());
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

fn write_latents(dir: &Path, latents: &[PoseLatent], fingerprint: &str) -> Result<()> {
    let stack = |f: fn(&PoseLatent) -> &Tensor| -> Result<Tensor> {
        Ok(Tensor::stack(
            &latents.iter().map(f).collect::<Vec<_>>(),
            0,
        )?)
    };
    let mut tensors = std::collections::HashMap::from([
        ("keypoints".to_string(), stack(PoseLatent::keypoints)?),
        ("features".to_string(), stack(PoseLatent::features)?),
        ("global".to_string(), stack(PoseLatent::global)?),
    ]);
    if let Some(a) = latents.first().and_then(PoseLatent::separate_anchors) {
        tensors.insert("anchors".into(), a.clone());
    }
    npr_nets::save_tensors(&tensors, &dir.join(LATENTS_FILE))?;
    let info = LatentsInfo {
        poses: fingerprint.into(),
        count: latents.len(),
    };
    write_json(&dir.join(LATENTS_INFO), &info)
}

/// The cached latents, if they were written for the poses of `fingerprint`.
fn read_latents(dir: &Path, fingerprint: &str, device: &Device) -> Result<Option<Vec<PoseLatent>>> {
    let info_path = dir.join(LATENTS_INFO);
    if !info_path.is_file() {
        return Ok(None);
    }
    let info: LatentsInfo = read_json(&info_path)?;
    if info.poses != fingerprint {
        return Ok(None);
    }
    npr_nets::verify_tensors(&dir.join(LATENTS_FILE))?;
    let mut t = candle_core::safetensors::load(dir.join(LATENTS_FILE), device)?;
    let mut take = |name: &str| {
        t.remove(name).ok_or_else(|| PipelineError::BadCheckpoint {
            path: dir.join(LATENTS_FILE),
            message: format!("no {name} tensor; delete the file to extract the latents again"),
        })
    };
    let (z, h, g) = (take("keypoints")?, take("features")?, take("global")?);
    let anchors = take("anchors").ok();
    let d = h.dim(2)?;
    (0..info.count)
        .map(|i| {
            Ok(PoseLatent::new(z.get(i)?, h.get(i)?, g.get(i)?, d)?
                .with_anchors_of(anchors.as_ref())?)
        })
        .collect::<Result<Vec<_>>>()
        .map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;
    use npr_diffusion::{DenoiserConfig, DiffusionConfig, Sampler};
    use npr_geom::DVec3;
    use npr_geom::primitives::torus;
    use npr_nets::{NetsConfig, PoseNets};

    use crate::{TargetTemplate, Variant, measured_config};

    /// Latents are cached per pose set; a tiny diffusion model trains into the model folder,
    /// loads, and its samples (carrying the model's anchors) decode on the source template.
    #[test]
    fn trains_stores_and_generates() {
        let source = torus(16, 8, 0.3, 0.1, 0.05, 1).unwrap();
        let mut config = NetsConfig::small_rest();
        config.extractor.keypoints = 16;
        config.extractor.mid_points = 64;
        let config = measured_config(config, &source).unwrap();
        let model =
            PoseModel::new(PoseNets::new(config, 3, &Device::Cpu).unwrap(), &source).unwrap();
        let poses: Vec<TriMesh> = (0..4)
            .map(|i| {
                let p = source.positions().iter();
                let p = p
                    .map(|p| *p + DVec3::Z * (0.2 * i as f64 * p.x * p.x))
                    .collect();
                source.with_positions("pose", p).unwrap()
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let a = model.training_latents(dir.path(), &poses).unwrap();
        let b = model.training_latents(dir.path(), &poses).unwrap();
        assert_eq!(
            a[3].features().to_vec2::<f32>().unwrap(),
            b[3].features().to_vec2::<f32>().unwrap()
        );
        assert!(b[0].separate_anchors().is_some());

        let denoiser = DenoiserConfig {
            width: 16,
            depth: 1,
            heads: 2,
            mlp_hidden: 16,
            time_features: 8,
        };
        let options = TrainOptions {
            config: DiffusionConfig {
                keypoint_denoiser: denoiser,
                feature_denoiser: denoiser,
                ..DiffusionConfig::small()
            },
            steps: 3,
            batch: 2,
            ..TrainOptions::small()
        };
        let trained = model
            .train_diffusion(
                dir.path(),
                &poses,
                options,
                crate::Resume::DIFFUSION,
                |_| {},
            )
            .unwrap();
        assert_eq!(trained.log.len(), 3);
        let stored = PoseModel::diffusion_dir(dir.path());
        assert!(stored.join("loss-log.jsonl").is_file() && stored.join(LATENTS_FILE).is_file());
        assert!(!stored.join("checkpoint").exists());
        let diffusion = model.load_diffusion(dir.path(), &Device::Cpu).unwrap();
        // Reused only for the same options and the same poses.
        let reused = |poses: &[TriMesh], options: &TrainOptions| {
            model
                .stored_diffusion(dir.path(), poses, options, &Device::Cpu)
                .unwrap()
                .is_some()
        };
        let longer = TrainOptions {
            steps: 4,
            ..options
        };
        assert!(reused(&poses, &options));
        assert!(!reused(&poses, &longer) && !reused(&poses[..3], &options));
        let sample = SampleOptions {
            sampler: Sampler::Ddim { steps: 4 },
            ..SampleOptions::default()
        };
        let latents = model.generate(&diffusion, 2, &sample, |_| {}).unwrap();
        let anchors = |l: &PoseLatent| l.separate_anchors().unwrap().to_vec2::<f32>().unwrap();
        assert_eq!(anchors(&latents[1]), anchors(&a[0]));
        let target = TargetTemplate::new(&source, Variant::Jacobian).unwrap();
        let mesh = model.decode(&latents[0], &target).unwrap();
        assert_eq!(mesh.vertex_count(), source.vertex_count());
    }
}
