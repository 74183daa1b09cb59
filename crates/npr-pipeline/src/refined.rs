//! Per-identity refinements α (npr-refine, paper Sec. 3.4) stored in model folders.
//!
//! A model folder gains `refined/<target>/` per refined target, written atomically:
//! - `refiner.safetensors` + `refiner.json`: α's weights, its configuration and the name and
//!   fingerprint of the prepared target template it was fitted on ([`npr_refine::fingerprint`],
//!   SHA-256 of the normalized vertex and face buffers), so it is refused for any other mesh;
//! - `fit.json`: the fit options and the training poses' count;
//! - `loss-log.jsonl`: one line per step (`step`, `lap`, `edge`, `reg`, `thick`, `total`);
//! - `checkpoint/` while a fit runs (removed when it completes).

use std::io::Write;
use std::path::{Path, PathBuf};

use candle_core::Device;
use npr_geom::TriMesh;
use npr_nets::PoseLatent;
use npr_refine::{
    Checkpoints, FitOptions, FitProgress, Fitted, REFINEMENT_FILE, RefineTarget, Refinement,
};
use serde::{Deserialize, Serialize};

use crate::model::{read_json, write_json};
use crate::{PipelineError, PoseModel, Result, TargetTemplate};

/// The subfolder of a model folder holding the refinements.
pub const REFINED_DIR: &str = "refined";

const FIT_FILE: &str = "fit.json";
const LOG_FILE: &str = "loss-log.jsonl";

/// `s` with every character other than ASCII letters, digits, `-`, `_` and `.` replaced by `_`:
/// usable as a file or folder name on every platform.
pub fn safe_file_name(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// What `fit.json` records.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct FitInfo {
    options: FitOptions,
    poses: usize,
    target: String,
}

impl TargetTemplate {
    /// The target as npr-refine sees it: the prepared (normalized) template, h's queries and,
    /// for Jacobians, the same prefactorized solver (shared, not factorized again).
    pub fn refine_target(&self) -> Result<RefineTarget> {
        Ok(RefineTarget::new(
            self.prepared().mesh().clone(),
            self.queries().to_vec(),
            self.solver().cloned(),
        )?)
    }
}

impl PoseModel {
    /// `model_dir/refined/<stem>` for a target named `name`: the [`npr_data::input_stem`] of the
    /// name (a template read from `elephant.obj` is stored under `elephant`), made
    /// [`safe_file_name`].
    pub fn refined_dir(model_dir: &Path, name: &str) -> PathBuf {
        model_dir
            .join(REFINED_DIR)
            .join(safe_file_name(&npr_data::input_stem(Path::new(name))))
    }

    /// Fits α on `target` from the latents of `poses` (the source's training poses, in the
    /// source template's own frame), with g and h frozen, and stores it in
    /// [`PoseModel::refined_dir`]`(model_dir, target.name())`. A killed fit resumes from
    /// `checkpoint/` there as `resume` says ([`crate::Resume::REFINEMENT`] by default). `progress` is called after every step. A second fit
    /// for the same target at the same time is refused ([`npr_fs::FolderLock`]).
    pub fn fit_refinement(
        &self,
        model_dir: &Path,
        poses: &[TriMesh],
        target: &TargetTemplate,
        options: FitOptions,
        resume: crate::Resume,
        progress: impl FnMut(&FitProgress),
    ) -> Result<Fitted> {
        let dir = Self::refined_dir(model_dir, target.name());
        let _lock = npr_fs::FolderLock::acquire(&dir)?;
        // Detached at once: each latent would otherwise keep g's whole forward pass alive
        // (g's weights are trainable variables), 24 GB for 300 body poses.
        let latents = poses
            .iter()
            .map(|p| Ok(self.extract(p)?.detach()))
            .collect::<Result<Vec<_>>>()?;
        let refine_target = target.refine_target()?;
        std::fs::create_dir_all(&dir).map_err(PipelineError::io(&dir))?;
        let checkpoints = Checkpoints {
            dir: dir.join("checkpoint"),
            every: resume.checkpoint_every,
            fresh: resume.fresh,
        };
        let fitted = npr_refine::fit(
            self.nets(),
            &latents,
            &refine_target,
            options,
            Some(checkpoints.clone()),
            progress,
        )?;
        let info = FitInfo {
            options,
            poses: poses.len(),
            target: target.name().into(),
        };
        npr_fs::write_dir_atomically(&dir, |tmp| -> Result<()> {
            fitted.refinement.save(&tmp.join(REFINEMENT_FILE))?;
            write_json(&tmp.join(FIT_FILE), &info)?;
            let path = tmp.join(LOG_FILE);
            let mut file = std::fs::File::create(&path).map_err(PipelineError::io(&path))?;
            for line in &fitted.log {
                let t = line.terms;
                let json = serde_json::json!({
                    "step": line.step, "lap": t.lap, "edge": t.edge, "reg": t.reg,
                    "thick": t.thick, "total": t.total
                });
                writeln!(file, "{json}").map_err(PipelineError::io(&path))?;
            }
            Ok(())
        })?;
        Ok(fitted)
    }

    /// The α stored for `target` in `model_dir`, if any; fails with
    /// [`npr_refine::RefineError::WrongTarget`] when the one stored under its name was fitted on
    /// another mesh.
    pub fn load_refinement(
        model_dir: &Path,
        target: &TargetTemplate,
        device: &Device,
    ) -> Result<Option<Refinement>> {
        let dir = Self::refined_dir(model_dir, target.name());
        let weights = dir.join(REFINEMENT_FILE);
        if !weights.is_file() {
            return Ok(None);
        }
        let refinement = Refinement::load(&weights, device)?;
        refinement.check_target(&target.refine_target()?)?;
        Ok(Some(refinement))
    }

    /// [`PoseModel::transfer`] through α: the source pose's latent is refined before it is
    /// decoded on `target` (`h(α(Z), M̄^T)`, Eq. 5); fails unless α was fitted on `target`.
    pub fn transfer_refined(
        &self,
        pose: &TriMesh,
        target: &TargetTemplate,
        refinement: &Refinement,
    ) -> Result<TriMesh> {
        refinement.check_target(&target.refine_target()?)?;
        let refined = self.refine(&self.extract(pose)?, refinement)?;
        let normalized = self.decode(&refined, target)?;
        target.prepared().to_own_frame(&normalized)
    }

    /// `α(Z)`: `latent` refined by `refinement`, its global code recomputed by this model's g.
    /// Checking that α belongs to the target it is decoded on is the caller's
    /// ([`Refinement::check_target`]).
    pub fn refine(&self, latent: &PoseLatent, refinement: &Refinement) -> Result<PoseLatent> {
        Ok(refinement
            .refiner()
            .refine(latent, self.nets().extractor())?)
    }

    /// The fit options of `fit.json` beside a stored α (to report how it was made).
    pub fn refinement_options(model_dir: &Path, target_name: &str) -> Result<FitOptions> {
        let info: FitInfo = read_json(&Self::refined_dir(model_dir, target_name).join(FIT_FILE))?;
        Ok(info.options)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npr_geom::DVec3;
    use npr_geom::primitives::torus;
    use npr_nets::{NetsConfig, PoseNets};
    use npr_refine::RefineError;

    use crate::{Variant, measured_config};

    /// The template sheared along z by `amount · x²`.
    fn sheared(template: &TriMesh, amount: f64) -> TriMesh {
        let p = template.positions().iter();
        let p = p.map(|p| *p + DVec3::Z * (amount * p.x * p.x)).collect();
        template.with_positions("sheared", p).unwrap()
    }

    /// The identity α transfers bit for bit like no α; a fitted α is stored under the target's
    /// name, loads for that target and is refused for another mesh of the same name.
    #[test]
    fn stored_refinements_belong_to_their_target() {
        let source = torus(16, 8, 0.3, 0.1, 0.05, 1).unwrap();
        let config = measured_config(NetsConfig::small(), &source).unwrap();
        let nets = PoseNets::new(config, 3, &Device::Cpu).unwrap();
        // A non-zero last layer of h (as training leaves it), so the decode depends on the
        // latent and the identity check below is not trivially true.
        for (name, var) in nets.varmap().data().lock().unwrap().iter() {
            if name.starts_with("applier.out.") {
                let v: Vec<f32> = (0..var.elem_count())
                    .map(|i| 0.05 * (1.7 * i as f32 + 0.3).sin())
                    .collect();
                var.set(&candle_core::Tensor::from_vec(v, var.shape(), &Device::Cpu).unwrap())
                    .unwrap();
            }
        }
        let model = PoseModel::new(nets, &source).unwrap();
        let mut elephant = torus(20, 8, 0.3, 0.14, 0.05, 2).unwrap();
        elephant.set_name("elephant.obj");
        let target = TargetTemplate::new(&elephant, Variant::Jacobian).unwrap();
        let pose = sheared(&source, 0.8);

        let options = FitOptions {
            steps: 2,
            ..FitOptions::for_nets(model.nets().config())
        };
        let identity = Refinement::new(options.refiner, 0, &Device::Cpu).unwrap();
        let plain = model.transfer(&pose, &target).unwrap();
        let refined = model.transfer_refined(&pose, &target, &identity).unwrap();
        let bits = |m: &TriMesh| -> Vec<u64> {
            m.positions()
                .iter()
                .flat_map(|p| p.to_array().map(f64::to_bits))
                .collect()
        };
        assert_eq!(bits(&refined), bits(&plain));

        let dir = tempfile::tempdir().unwrap();
        let poses = [sheared(&source, 0.4), pose.clone()];
        let fitted = model
            .fit_refinement(
                dir.path(),
                &poses,
                &target,
                options,
                crate::Resume::REFINEMENT,
                |_| {},
            )
            .unwrap();
        let stored = PoseModel::refined_dir(dir.path(), target.name());
        assert!(stored.ends_with("refined/elephant"), "{}", stored.display());
        assert!(stored.join("loss-log.jsonl").is_file());
        assert!(
            !stored.join("checkpoint").exists(),
            "the checkpoint goes when the fit is done"
        );
        assert_eq!(
            PoseModel::refinement_options(dir.path(), target.name()).unwrap(),
            options
        );
        let loaded = PoseModel::load_refinement(dir.path(), &target, &Device::Cpu)
            .unwrap()
            .expect("stored");
        let a = model.transfer_refined(&pose, &target, &loaded).unwrap();
        let b = model
            .transfer_refined(&pose, &target, &fitted.refinement)
            .unwrap();
        assert_eq!(bits(&a), bits(&b));

        let mut impostor = torus(20, 8, 0.3, 0.12, 0.05, 2).unwrap();
        impostor.set_name("elephant.obj");
        let other = TargetTemplate::new(&impostor, Variant::Jacobian).unwrap();
        match PoseModel::load_refinement(dir.path(), &other, &Device::Cpu) {
            Err(PipelineError::Refine(RefineError::WrongTarget { .. })) => {}
            r => panic!("expected WrongTarget, got {r:?}"),
        }
        assert!(matches!(
            model.transfer_refined(&pose, &other, &loaded),
            Err(PipelineError::Refine(RefineError::WrongTarget { .. }))
        ));
    }
}
