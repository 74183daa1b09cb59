//! Evaluation of a model on held-out source poses and on target identities with references.

use npr_data::{EvalPoses, PoseSet};
use npr_eval::{ErrorSummary, FlipCounter, FlipSummary, SelfIntersectionCounter, VertexErrors};
use npr_geom::TriMesh;
use npr_refine::Refinement;
use serde::{Deserialize, Serialize};

use crate::{PipelineError, PoseModel, PreparedMesh, Result, TargetTemplate};

/// One target identity with its reference poses, normalized by the target template's transform.
#[derive(Clone, Debug)]
pub struct EvalTarget {
    target: TargetTemplate,
    references: Vec<TriMesh>,
    flips: FlipCounter,
    crossings: SelfIntersectionCounter,
}

impl EvalTarget {
    /// The prepared target.
    pub fn target(&self) -> &TargetTemplate {
        &self.target
    }

    /// The reference poses (normalized target frame), aligned with the eval set's source poses.
    pub fn references(&self) -> &[TriMesh] {
        &self.references
    }
}

/// Source poses to transfer and, for each target, the same poses on the target as references.
///
/// Every mesh is compared in its own identity's unit-cube frame (the frame of the paper's
/// numbers); the source poses also measure reconstruction (decoding on the source template).
#[derive(Clone, Debug)]
pub struct EvalSet {
    source_poses: Vec<TriMesh>,
    source_flips: FlipCounter,
    targets: Vec<EvalTarget>,
}

impl EvalSet {
    /// Prepares `poses` (poses of the model's source template, and each target template in
    /// the same poses as references), restricted to the pose indices `picked` (all when
    /// `None`).
    pub fn new(model: &PoseModel, poses: &EvalPoses, picked: Option<&[usize]>) -> Result<Self> {
        let all: Vec<usize> = (0..poses.len()).collect();
        let picked = picked.unwrap_or(&all);
        let source_prepared = model.source().prepared();
        let source_poses = pick(poses.source(), picked)?
            .into_iter()
            .map(|p| source_prepared.prepare_pose(p))
            .collect::<Result<_>>()?;
        let targets = poses
            .targets()
            .iter()
            .map(|set| {
                let mut template = set.template().clone();
                template.set_name(set.name());
                let prepared = PreparedMesh::new(&template)?;
                let references = pick(set, picked)?
                    .into_iter()
                    .map(|p| prepared.prepare_pose(p))
                    .collect::<Result<_>>()?;
                Ok(EvalTarget {
                    flips: FlipCounter::new(prepared.mesh()),
                    crossings: SelfIntersectionCounter::new(prepared.mesh()),
                    target: TargetTemplate::from_prepared(prepared, model.variant())?,
                    references,
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            source_poses,
            source_flips: FlipCounter::new(source_prepared.mesh()),
            targets,
        })
    }

    /// The prepared source poses.
    pub fn source_poses(&self) -> &[TriMesh] {
        &self.source_poses
    }

    /// The targets.
    pub fn targets(&self) -> &[EvalTarget] {
        &self.targets
    }

    /// Transfers every source pose to every target (and back onto the source) and compares with
    /// the references. `on_pose` is called after each source pose (for progress).
    pub fn evaluate(&self, model: &PoseModel, on_pose: impl FnMut()) -> Result<EvalReport> {
        self.evaluate_refined(model, &vec![None; self.targets.len()], on_pose)
    }

    /// [`EvalSet::evaluate`] with target `t`'s latents refined by `refinements[t]` where it is
    /// `Some` (Eq. 5, `h(α(Z), M̄^T)`); the reconstruction on the source is never refined.
    /// Fails unless there is one entry per target and each α was fitted on its target.
    pub fn evaluate_refined(
        &self,
        model: &PoseModel,
        refinements: &[Option<&Refinement>],
        mut on_pose: impl FnMut(),
    ) -> Result<EvalReport> {
        if refinements.len() != self.targets.len() {
            return Err(PipelineError::InvalidArgument {
                name: "refinements",
                message: format!(
                    "{} given for {} targets; pass one (or None) per target, in order",
                    refinements.len(),
                    self.targets.len()
                ),
            });
        }
        for (t, r) in self.targets.iter().zip(refinements) {
            if let Some(r) = r {
                r.check_target(&t.target.refine_target()?)?;
            }
        }
        let mut reconstruction = ErrorSummary::default();
        let mut reconstruction_flips = FlipSummary::default();
        let mut targets: Vec<TargetReport> = self
            .targets
            .iter()
            .map(|t| TargetReport {
                name: t.target.name().into(),
                transfer: ErrorSummary::default(),
                no_transfer: ErrorSummary::default(),
                flips: FlipSummary::default(),
                crossings: 0,
            })
            .collect();
        for (i, pose) in self.source_poses.iter().enumerate() {
            let latent = model.extract_prepared(pose)?;
            let rebuilt = model.decode(&latent, model.source())?;
            reconstruction.push(&VertexErrors::between(&rebuilt, pose)?);
            reconstruction_flips.push(&self.source_flips.report(&rebuilt)?);
            for ((t, report), refinement) in self.targets.iter().zip(&mut targets).zip(refinements)
            {
                let reference = &t.references[i];
                let predicted = match refinement {
                    Some(r) => model.decode(&model.refine(&latent, r)?, &t.target)?,
                    None => model.decode(&latent, &t.target)?,
                };
                report
                    .transfer
                    .push(&VertexErrors::between(&predicted, reference)?);
                report.flips.push(&t.flips.report(&predicted)?);
                report.crossings += t.crossings.count(&predicted)?.pairs;
                report.no_transfer.push(&VertexErrors::between(
                    t.target.prepared().mesh(),
                    reference,
                )?);
            }
            on_pose();
        }
        Ok(EvalReport {
            reconstruction,
            reconstruction_flips,
            targets,
        })
    }
}

/// The poses of `set` at `indices`, naming the set when one is missing.
fn pick<'a>(set: &'a PoseSet, indices: &[usize]) -> Result<Vec<&'a TriMesh>> {
    indices
        .iter()
        .map(|&i| {
            set.pose(i).ok_or_else(|| PipelineError::InvalidArgument {
                name: "evaluation poses",
                message: format!(
                    "pose {i} does not exist in {} ({} poses)",
                    set.name(),
                    set.len()
                ),
            })
        })
        .collect()
}

/// Errors of one target identity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetReport {
    /// The target's name.
    pub name: String,
    /// The transferred poses against the references.
    pub transfer: ErrorSummary,
    /// The target template at rest against the references (the floor any transfer must beat).
    pub no_transfer: ErrorSummary,
    /// Faces of the transferred poses turned inside out against the target template
    /// ([`npr_eval::flipped_faces`]).
    #[serde(default)]
    pub flips: FlipSummary,
    /// Face pairs of the transferred poses that cross and do not cross in the target template
    /// at rest, summed over the poses ([`npr_eval::new_self_intersections`]).
    #[serde(default)]
    pub crossings: usize,
}

/// Errors of a model on an [`EvalSet`] (unit-cube frames; PMD in squared unit-cube lengths).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Source poses decoded on the source template.
    pub reconstruction: ErrorSummary,
    /// Faces of the reconstructions turned inside out against the source template.
    #[serde(default)]
    pub reconstruction_flips: FlipSummary,
    /// Per target.
    pub targets: Vec<TargetReport>,
}

impl EvalReport {
    /// All targets' transfer errors together.
    pub fn transfer(&self) -> ErrorSummary {
        self.fold(|t| &t.transfer)
    }

    /// All targets' no-transfer errors together.
    pub fn no_transfer(&self) -> ErrorSummary {
        self.fold(|t| &t.no_transfer)
    }

    fn fold(&self, f: impl Fn(&TargetReport) -> &ErrorSummary) -> ErrorSummary {
        let mut s = ErrorSummary::default();
        for t in &self.targets {
            s.merge(f(t));
        }
        s
    }
}
