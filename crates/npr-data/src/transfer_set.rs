//! A transfer set: one source identity's training poses and the poses a transfer is measured on,
//! with the same poses on target identities as references. Every data set that trains and
//! evaluates a pose model has this shape: the embedded body, the body benchmark, the
//! Sumner & Popović pairs, a user's folder with held-out poses.

use crate::{DataError, PoseSet, Result};

/// Source poses with target identities in the same poses: target `t`'s pose `i` is the
/// reference for transferring source pose `i` to it.
///
/// - `source`  the source template (at rest) and `#P` poses of it
/// - `targets` `#T` sets, each a target template and `#P` poses, pose-wise aligned with `source`
///   (`#T` may be 0: source poses only, which still measure reconstruction)
#[derive(Clone, Debug)]
pub struct EvalPoses {
    source: PoseSet,
    targets: Vec<PoseSet>,
}

impl EvalPoses {
    /// Checks that every target has as many poses as `source`.
    pub fn new(source: PoseSet, targets: Vec<PoseSet>) -> Result<Self> {
        for target in &targets {
            if target.len() != source.len() {
                return Err(DataError::Inconsistent {
                    set: format!("{} → {}", source.name(), target.name()),
                    message: format!(
                        "{} source poses but {} reference poses; references must be the source \
                         poses on the target, in the same order",
                        source.len(),
                        target.len()
                    ),
                });
            }
        }
        Ok(Self { source, targets })
    }

    /// The source template and its poses.
    pub fn source(&self) -> &PoseSet {
        &self.source
    }

    /// The target identities in the same poses.
    pub fn targets(&self) -> &[PoseSet] {
        &self.targets
    }

    /// Poses per set (`#P`).
    pub fn len(&self) -> usize {
        self.source.len()
    }

    /// Whether there are no poses.
    pub fn is_empty(&self) -> bool {
        self.source.is_empty()
    }

    /// The poses at `poses` (in that order) on the source and on the targets at `targets`
    /// (in that order); fails naming the index past the end.
    pub fn select(&self, poses: &[usize], targets: &[usize]) -> Result<Self> {
        let targets = targets
            .iter()
            .map(|&t| {
                self.targets
                    .get(t)
                    .ok_or_else(|| DataError::InvalidArgument {
                        name: "targets",
                        message: format!(
                            "target {t} does not exist, {} has {} targets",
                            self.source.name(),
                            self.targets.len()
                        ),
                    })?
                    .select(poses)
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            source: self.source.select(poses)?,
            targets,
        })
    }

    /// The parts: (source, targets).
    pub fn into_parts(self) -> (PoseSet, Vec<PoseSet>) {
        (self.source, self.targets)
    }
}

/// One source identity's training poses and the poses a transfer is measured on.
///
/// - `train` the source template and the poses a model trains on
/// - `eval`  source poses with references on the targets ([`EvalPoses`]), in sequence order;
///   each marked held out (never trained on) or seen (a training pose, measured beside the
///   held-out ones)
/// - `out_of_distribution` poses from another sampler than the training poses, with references
///   on the targets, so generalization is measured rather than assumed
///
/// The evaluated poses are those of `train`'s template: same vertex count and faces.
///
/// ```
/// use npr_data::{EvalPoses, PoseSet, TransferSet};
/// use npr_geom::{DVec3, primitives::torus};
///
/// // Pose k of a torus: lifted by k / 10 of its x² (the same pose on any torus).
/// let posed = |name: &str, minor: f64, poses: std::ops::Range<usize>| {
///     let template = torus(12, 6, 1.0, minor, 0.0, 0).unwrap();
///     let poses = poses
///         .map(|k| {
///             let lift = |p: &DVec3| *p + DVec3::Z * (0.1 * k as f64 * p.x * p.x);
///             let p = template.positions().iter().map(lift).collect();
///             template.with_positions(format!("{name} {k}"), p).unwrap()
///         })
///         .collect();
///     PoseSet::new(name, template, poses).unwrap()
/// };
/// // Train on poses 0–3 of the source; evaluate poses 4–7 on a thicker torus, the last two of
/// // them training poses measured for comparison.
/// let eval = EvalPoses::new(posed("source", 0.3, 4..8), vec![posed("thick", 0.4, 4..8)])?;
/// let set = TransferSet::new("tori", posed("source", 0.3, 0..4))
///     .with_eval_marked(eval, vec![true, true, false, false])?;
/// assert_eq!(set.held_out()?.unwrap().len(), 2);
/// // A training watches the first held-out pose on every target.
/// let watched = set.watched(1, None)?;
/// assert_eq!(watched.eval().unwrap().targets()[0].pose_names().next(), Some("thick 4"));
/// # Ok::<(), npr_data::DataError>(())
/// ```
#[derive(Clone, Debug)]
pub struct TransferSet {
    name: String,
    train: PoseSet,
    eval: Option<EvalPoses>,
    held_out: Vec<bool>,
    out_of_distribution: Option<EvalPoses>,
}

impl TransferSet {
    /// A set named `name` training on `train`, with nothing to evaluate yet.
    pub fn new(name: impl Into<String>, train: PoseSet) -> Self {
        Self {
            name: name.into(),
            train,
            eval: None,
            held_out: Vec::new(),
            out_of_distribution: None,
        }
    }

    /// Evaluates on `eval`, every pose held out of training.
    pub fn with_eval(self, eval: EvalPoses) -> Result<Self> {
        let held_out = vec![true; eval.len()];
        self.with_eval_marked(eval, held_out)
    }

    /// Evaluates on `eval`, pose `i` held out of training where `held_out[i]` and a training
    /// pose otherwise.
    pub fn with_eval_marked(mut self, eval: EvalPoses, held_out: Vec<bool>) -> Result<Self> {
        if held_out.len() != eval.len() {
            return Err(DataError::InvalidArgument {
                name: "held_out",
                message: format!(
                    "{} marks for {} evaluation poses of {}; mark every pose",
                    held_out.len(),
                    eval.len(),
                    self.name
                ),
            });
        }
        self.check_mesh(eval.source(), "evaluation source")?;
        self.eval = Some(eval);
        self.held_out = held_out;
        Ok(self)
    }

    /// Also evaluates on `poses` from another distribution.
    pub fn with_out_of_distribution(mut self, poses: EvalPoses) -> Result<Self> {
        self.check_mesh(poses.source(), "out-of-distribution source")?;
        self.out_of_distribution = Some(poses);
        Ok(self)
    }

    /// Fails unless `set` is of the training template's mesh (vertex count and faces).
    fn check_mesh(&self, set: &PoseSet, what: &str) -> Result<()> {
        self.train
            .template()
            .check_same_connectivity(set.template())
            .map_err(|e| DataError::Inconsistent {
                set: self.name.clone(),
                message: format!(
                    "the {what} {} is not the training template's mesh: {e}",
                    set.name()
                ),
            })
    }

    /// The set's name (`body`, `horse-elephant`, ...).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The source template and its training poses.
    pub fn train(&self) -> &PoseSet {
        &self.train
    }

    /// Every evaluated pose, held out and seen, in sequence order.
    pub fn eval(&self) -> Option<&EvalPoses> {
        self.eval.as_ref()
    }

    /// Per evaluated pose: whether it is held out of training.
    pub fn held_out_marks(&self) -> &[bool] {
        &self.held_out
    }

    /// The held-out evaluation poses (`None` when there are none).
    pub fn held_out(&self) -> Result<Option<EvalPoses>> {
        self.marked(true)
    }

    /// The evaluated training poses (`None` when there are none).
    pub fn seen(&self) -> Result<Option<EvalPoses>> {
        self.marked(false)
    }

    fn marked(&self, held_out: bool) -> Result<Option<EvalPoses>> {
        let Some(eval) = &self.eval else {
            return Ok(None);
        };
        let poses = self.poses_marked(held_out);
        if poses.is_empty() {
            return Ok(None);
        }
        let all: Vec<usize> = (0..eval.targets().len()).collect();
        eval.select(&poses, &all).map(Some)
    }

    /// Indices into the evaluated poses of those marked `held_out`.
    fn poses_marked(&self, held_out: bool) -> Vec<usize> {
        (0..self.held_out.len())
            .filter(|&i| self.held_out[i] == held_out)
            .collect()
    }

    /// The out-of-distribution poses.
    pub fn out_of_distribution(&self) -> Option<&EvalPoses> {
        self.out_of_distribution.as_ref()
    }

    /// The set a training watches: the first `poses` held-out poses on the targets at
    /// `targets` (all when `None`), and the out-of-distribution poses unchanged; the training
    /// poses stay.
    pub fn watched(&self, poses: usize, targets: Option<&[usize]>) -> Result<Self> {
        let mut watched = Self::new(self.name.clone(), self.train.clone());
        let first: Vec<usize> = self.poses_marked(true).into_iter().take(poses).collect();
        if let Some(eval) = self.eval.as_ref().filter(|_| !first.is_empty()) {
            // Only the watched poses and targets are copied, not every held-out pose first.
            let all: Vec<usize> = (0..eval.targets().len()).collect();
            watched = watched.with_eval(eval.select(&first, targets.unwrap_or(&all))?)?;
        }
        watched.out_of_distribution = self.out_of_distribution.clone();
        Ok(watched)
    }

    /// The set with training poses `train` instead (the same template's topology, e.g. more
    /// poses of the same identity).
    pub fn with_train(self, train: PoseSet) -> Result<Self> {
        self.check_mesh(&train, "new training poses")?;
        Ok(Self { train, ..self })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npr_geom::DVec3;
    use npr_geom::primitives::torus;

    fn set(name: &str, minor: f64, poses: usize) -> PoseSet {
        let template = torus(12, 6, 1.0, minor, 0.0, 0).unwrap();
        let posed = (0..poses)
            .map(|i| {
                let lifted = template
                    .positions()
                    .iter()
                    .map(|p| *p + DVec3::Z * (0.1 * i as f64 * p.x))
                    .collect();
                template
                    .with_positions(format!("{name}-{i}"), lifted)
                    .unwrap()
            })
            .collect();
        PoseSet::new(name, template, posed).unwrap()
    }

    #[test]
    fn splits_held_out_and_seen_poses_and_watches_a_subset() {
        let eval =
            EvalPoses::new(set("a", 0.3, 5), vec![set("b", 0.4, 5), set("c", 0.2, 5)]).unwrap();
        let marks = vec![false, true, false, true, true];
        let s = TransferSet::new("a-b", set("a", 0.3, 3))
            .with_eval_marked(eval, marks)
            .unwrap();
        let held = s.held_out().unwrap().unwrap();
        let names: Vec<&str> = held.targets()[1].pose_names().collect();
        assert_eq!(names, ["c-1", "c-3", "c-4"]);
        assert_eq!(s.seen().unwrap().unwrap().len(), 2);
        let watched = s.watched(2, Some(&[1])).unwrap();
        let w = watched.eval().unwrap();
        assert_eq!(w.source().pose_names().collect::<Vec<_>>(), ["a-1", "a-3"]);
        assert_eq!(w.targets().len(), 1);
        assert_eq!(w.targets()[0].name(), "c");
        assert!(watched.held_out_marks().iter().all(|&h| h));
        assert_eq!(watched.train().len(), 3);
    }

    #[test]
    fn refuses_misaligned_references_marks_and_meshes() {
        let err = EvalPoses::new(set("a", 0.3, 3), vec![set("b", 0.4, 2)]).unwrap_err();
        assert!(err.to_string().contains("3 source poses but 2"), "{err}");
        let eval = EvalPoses::new(set("a", 0.3, 3), vec![]).unwrap();
        let err = TransferSet::new("a", set("a", 0.3, 1))
            .with_eval_marked(eval.clone(), vec![true])
            .unwrap_err();
        assert!(err.to_string().contains("1 marks for 3"), "{err}");
        let other = PoseSet::new("d", torus(10, 6, 1.0, 0.3, 0.0, 0).unwrap(), vec![]).unwrap();
        let err = TransferSet::new("d", other)
            .with_eval(eval.clone())
            .unwrap_err();
        assert!(
            err.to_string().contains("not the training template"),
            "{err}"
        );
        let err = eval.select(&[0], &[1]).unwrap_err();
        assert!(err.to_string().contains("target 1 does not exist"), "{err}");
    }
}
