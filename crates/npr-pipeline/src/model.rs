//! [`PoseModel`]: trained pose networks with the source template they were trained on.

use std::path::Path;

use candle_core::{DType, Device, Tensor};
use npr_fs::write_dir_atomically;
use npr_geom::ops::FaceGradients;
use npr_geom::{DVec3, TriMesh};
use npr_io::obj::{read_obj, write_obj};
use npr_nets::{ExtractorPlan, NetsConfig, PoseLatent, PoseNets, Tokens};
use serde::{Deserialize, Serialize};

use crate::{PipelineError, Result, TargetTemplate, Variant};

/// The format tag of a model folder.
pub const MODEL_FORMAT: &str = "npr-model/2";

const NETS_FILE: &str = "nets.safetensors";
const SOURCE_FILE: &str = "source.obj";
const INFO_FILE: &str = "model.json";

/// What a model folder records beside the weights.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct ModelInfo {
    format: String,
    variant: Variant,
    source: String,
    /// Free-form provenance (training options and results).
    #[serde(default)]
    provenance: serde_json::Value,
}

/// A pose extractor g and applier h ([`PoseNets`]) with the source identity's template.
///
/// The source template fixes the frame poses are read in: a source pose (same connectivity as
/// the template) is cleaned and normalized like the template, tokenized (face centroids and
/// Jacobians relative to the template, or vertices) and encoded to a [`PoseLatent`], which any
/// [`TargetTemplate`] of the same variant decodes.
///
/// A model folder holds `nets.safetensors` + `nets.json` (the networks), `source.obj` (the
/// source template as given, so the cleaning map is rebuilt exactly) and `model.json`.
#[derive(Clone, Debug)]
pub struct PoseModel {
    nets: PoseNets,
    source: TargetTemplate,
    source_grads: Option<FaceGradients>,
    provenance: serde_json::Value,
}

impl PoseModel {
    /// Pairs `nets` with the source identity's `template` (as given: it is cleaned and
    /// normalized here).
    pub fn new(nets: PoseNets, template: &TriMesh) -> Result<Self> {
        let variant = nets.config().variant;
        let source = TargetTemplate::new(template, variant)?;
        let source_grads = match variant {
            Variant::Jacobian => Some(FaceGradients::new(source.prepared().mesh())?),
            Variant::Vertex => None,
        };
        Ok(Self {
            nets,
            source,
            source_grads,
            provenance: serde_json::Value::Null,
        })
    }

    /// This model with `nets` (of the same configuration, e.g. [`PoseNets::with_parameters`] of
    /// its own) in place of its networks; the prepared source template is kept.
    pub(crate) fn with_nets(&self, nets: PoseNets) -> Self {
        debug_assert_eq!(nets.config(), self.nets.config());
        Self {
            nets,
            source: self.source.clone(),
            source_grads: self.source_grads.clone(),
            provenance: self.provenance.clone(),
        }
    }

    /// The networks.
    pub fn nets(&self) -> &PoseNets {
        &self.nets
    }

    /// The variant (its networks').
    pub fn variant(&self) -> Variant {
        self.nets.config().variant
    }

    /// Whether g samples its keypoints at rest ([`npr_nets::SamplingFrame::Rest`]): its latents
    /// then carry anchors, one rest point per token.
    pub fn samples_at_rest(&self) -> bool {
        self.nets.config().extractor.sampling == npr_nets::SamplingFrame::Rest
    }

    /// The source template, prepared as a decoding target (reconstruction).
    pub fn source(&self) -> &TargetTemplate {
        &self.source
    }

    /// What `model.json` records of how the model was made.
    pub fn provenance(&self) -> &serde_json::Value {
        &self.provenance
    }

    /// Sets the provenance written by [`PoseModel::save`].
    pub fn set_provenance(&mut self, provenance: serde_json::Value) {
        self.provenance = provenance;
    }

    /// The extractor's tokens of a pose already in the normalized source frame (connectivity of
    /// the prepared template).
    pub fn tokens(&self, prepared_pose: &TriMesh) -> Result<Tokens> {
        self.source
            .prepared()
            .mesh()
            .check_same_connectivity(prepared_pose)?;
        let tokens = match &self.source_grads {
            Some(grads) => Tokens::faces(grads, prepared_pose)?,
            None => Tokens::vertices(prepared_pose),
        };
        // The source template's queries are the same tokens at rest (face centroids or
        // vertices), which an extractor sampling at rest needs.
        Ok(tokens.with_rest(self.source.queries().to_vec())?)
    }

    /// The sampling plan of `tokens` (deterministic: every FPS starts at token 0).
    pub fn plan(&self, tokens: &Tokens) -> Result<ExtractorPlan> {
        Ok(self.nets.extractor().plan(tokens, 0)?)
    }

    /// Encodes a pose already in the normalized source frame.
    pub fn extract_prepared(&self, prepared_pose: &TriMesh) -> Result<PoseLatent> {
        let tokens = self.tokens(prepared_pose)?;
        let plan = self.plan(&tokens)?;
        Ok(self.nets.extractor().forward(&tokens, &plan)?)
    }

    /// Encodes a pose of the source template in the template's own frame.
    pub fn extract(&self, pose: &TriMesh) -> Result<PoseLatent> {
        self.extract_prepared(&self.source.prepared().prepare_pose(pose)?)
    }

    /// Decodes `latent` on `target` as a tensor `V  #V by 3` (f32, normalized frame,
    /// differentiable): the Poisson solve of the predicted Jacobians (centred on the vertex
    /// mean) or the predicted vertices.
    pub fn decode_tensor(&self, latent: &PoseLatent, target: &TargetTemplate) -> Result<Tensor> {
        self.decode_output(latent, target, false)
    }

    /// [`PoseModel::decode_tensor`], detached from the graph when `inference` (h frees each
    /// block of queries as it goes: [`npr_nets::PoseApplier::infer`]).
    fn decode_output(
        &self,
        latent: &PoseLatent,
        target: &TargetTemplate,
        inference: bool,
    ) -> Result<Tensor> {
        let out = self.applier_output(latent, target, inference)?;
        self.solve_output(&out, target)
    }

    /// h's output on `target`'s queries (Jacobians `#F by 3 by 3` or vertices `#V by 3`),
    /// before the solve.
    pub(crate) fn applier_output(
        &self,
        latent: &PoseLatent,
        target: &TargetTemplate,
        inference: bool,
    ) -> Result<Tensor> {
        if target.variant() != self.variant() {
            return Err(PipelineError::InvalidArgument {
                name: "target",
                message: format!(
                    "{} was prepared for the {} variant but the model is the {} variant; \
                     build the target with TargetTemplate::new(.., model.variant())",
                    target.name(),
                    target.variant(),
                    self.variant()
                ),
            });
        }
        let applier = self.nets.applier();
        Ok(if inference {
            applier.infer(latent, target.queries())?
        } else {
            applier.forward(latent, target.queries())?
        })
    }

    /// Vertices `#V by 3` from h's output on `target`: the Poisson solve of Jacobians, or the
    /// vertices themselves.
    pub(crate) fn solve_output(&self, out: &Tensor, target: &TargetTemplate) -> Result<Tensor> {
        Ok(match target.solver() {
            Some(solver) => solver.solve_tensor(out)?,
            None => out.clone(),
        })
    }

    /// Decodes `latent` on `target` into a mesh in the target's normalized frame. The Jacobian
    /// variant fixes shape only, not placement: its solution is moved so that its vertex mean
    /// is the template's.
    pub fn decode(&self, latent: &PoseLatent, target: &TargetTemplate) -> Result<TriMesh> {
        let mut positions = tensor_points(&self.decode_output(latent, target, true)?)?;
        let template = target.prepared().mesh();
        if self.variant() == Variant::Jacobian {
            let mean = mean_point(template.positions());
            positions.iter_mut().for_each(|p| *p += mean);
        }
        Ok(template.with_positions(template.name(), positions)?)
    }

    /// Transfers a pose of the source template (its own frame) to `target`, returning the
    /// posed target in the target's own frame (its cleaned connectivity).
    pub fn transfer(&self, pose: &TriMesh, target: &TargetTemplate) -> Result<TriMesh> {
        let latent = self.extract(pose)?;
        let normalized = self.decode(&latent, target)?;
        target.prepared().to_own_frame(&normalized)
    }

    /// Writes the model folder `dir` atomically (a killed write leaves the old folder intact).
    ///
    /// What was made from the model and stored in its folder (the refinements of
    /// [`crate::REFINED_DIR`], the diffusion model of [`crate::DIFFUSION_DIR`]) is kept when
    /// the folder already held these same networks (the same weight file, byte for byte: a
    /// finished training saved again) and dropped otherwise, since it was fitted on other g
    /// and h.
    pub fn save(&self, dir: &Path) -> Result<()> {
        write_dir_atomically(dir, |tmp| {
            self.nets.save(&tmp.join(NETS_FILE))?;
            let (old, new) = (dir.join(NETS_FILE), tmp.join(NETS_FILE));
            let read = |p: &Path| std::fs::read(p).map_err(PipelineError::io(p));
            if old.is_file() && read(&old)? == read(&new)? {
                for product in [crate::REFINED_DIR, crate::DIFFUSION_DIR] {
                    let from = dir.join(product);
                    if from.is_dir() {
                        copy_dir(&from, &tmp.join(product))?;
                    }
                }
            }
            write_obj(tmp.join(SOURCE_FILE), self.source.prepared().original())?;
            let info = ModelInfo {
                format: MODEL_FORMAT.into(),
                variant: self.variant(),
                source: self.source.name().into(),
                provenance: self.provenance.clone(),
            };
            write_json(&tmp.join(INFO_FILE), &info)
        })
    }

    /// Reads a model folder written by [`PoseModel::save`].
    pub fn load(dir: &Path, device: &Device) -> Result<Self> {
        let info_path = dir.join(INFO_FILE);
        if !info_path.is_file() {
            return Err(PipelineError::BadCheckpoint {
                path: dir.to_path_buf(),
                message: format!(
                    "not a model folder (no {INFO_FILE}); pass the `model` folder written by \
                     `npr train`"
                ),
            });
        }
        let info: ModelInfo = read_json(&info_path)?;
        if info.format != MODEL_FORMAT {
            return Err(PipelineError::BadCheckpoint {
                path: info_path,
                message: format!(
                    "model format {:?}, this version reads {MODEL_FORMAT:?}; retrain the model",
                    info.format
                ),
            });
        }
        let nets = PoseNets::load(&dir.join(NETS_FILE), device)?;
        let source_path = dir.join(SOURCE_FILE);
        let mut template = read_obj(&source_path)?;
        template.set_name(info.source.clone());
        let mut model = Self::new(nets, &template).map_err(|e| PipelineError::BadCheckpoint {
            path: source_path,
            message: format!("the source template does not prepare: {e}; retrain the model"),
        })?;
        if model.variant() != info.variant {
            return Err(PipelineError::BadCheckpoint {
                path: info_path,
                message: format!(
                    "{INFO_FILE} says {} but the networks are the {} variant; the folder mixes \
                     two models",
                    info.variant,
                    model.variant()
                ),
            });
        }
        model.provenance = info.provenance;
        Ok(model)
    }
}

/// `config` with its length scales measured on `template` (as given; prepared here like the
/// source of a [`PoseModel`]): at the rest points its variant tokenizes and queries
/// ([`Variant::queries`]).
pub fn measured_config(config: NetsConfig, template: &TriMesh) -> Result<NetsConfig> {
    let prepared = crate::PreparedMesh::new(template)?;
    Ok(config.with_length_scales_of(&config.variant.queries(prepared.mesh()))?)
}

/// `#N by 3` tensor → points.
pub(crate) fn tensor_points(t: &Tensor) -> Result<Vec<DVec3>> {
    Ok(t.to_dtype(DType::F64)?
        .to_vec2::<f64>()?
        .into_iter()
        .map(|p| DVec3::new(p[0], p[1], p[2]))
        .collect())
}

/// Points → `#N by 3` f32 tensor.
pub(crate) fn points_tensor(points: &[DVec3], device: &Device) -> Result<Tensor> {
    Ok(npr_nets::positions_tensor(points, device)?)
}

pub(crate) fn mean_point(points: &[DVec3]) -> DVec3 {
    points.iter().copied().sum::<DVec3>() / points.len().max(1) as f64
}

pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(PipelineError::json(path))?;
    std::fs::write(path, text).map_err(PipelineError::io(path))
}

pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(PipelineError::io(path))?;
    serde_json::from_str(&text).map_err(PipelineError::json(path))
}

/// Copies the folder `from` to `to` (created), recursively.
fn copy_dir(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).map_err(PipelineError::io(to))?;
    for entry in std::fs::read_dir(from).map_err(PipelineError::io(from))? {
        let entry = entry.map_err(PipelineError::io(from))?;
        let (path, dest) = (entry.path(), to.join(entry.file_name()));
        if path.is_dir() {
            copy_dir(&path, &dest)?;
        } else {
            std::fs::copy(&path, &dest).map_err(PipelineError::io(&path))?;
        }
    }
    Ok(())
}
