//! The animal protocol (docs/results.md, "Animals"): a source animal trained on part of its
//! poses, every pose with a reference transferred to the target animal and compared with the
//! deformation-transfer reference, held-out and training poses apart; α when asked.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use npr_data::{DataPaths, EvalPoses, PoseSet, TransferSet, sumner};
use npr_eval::{
    ErrorSummary, FlipCounter, FlipSummary, SelfIntersectionCounter, ThinPartCounter, VertexErrors,
};
use npr_geom::TriMesh;
use npr_refine::{FitOptions, Refinement};

use super::{PictureRow, ProtocolEvent, RefineSettings, Training, colors, fit_or_reuse, train};
use crate::{EvalSet, PipelineError, PoseModel, Result, RunOptions, Variant};

/// Held-out poses a training watches (the first ones).
const WATCHED_POSES: usize = 4;

/// A source animal and its target: the transfer set (one target, whose poses are the source's
/// evaluated poses transferred by deformation transfer) and whether its poses form a sequence
/// worth animating.
#[derive(Clone, Debug)]
pub struct AnimalPair {
    /// Poses trained on; every pose with a reference, marked held out or seen.
    pub set: TransferSet,
    /// The evaluated poses are frames of one motion (written as an animated glTF).
    pub sequence: bool,
}

impl AnimalPair {
    /// The Sumner & Popović pairs of docs/results.md: `cat-lion` (train on cat poses 1–6,
    /// hold out 7–9) and `horse-elephant` (train on the horse's 10 poses and the even gallop
    /// frames, hold out the odd frames; a sequence).
    pub fn sumner(paths: &DataPaths) -> Result<Vec<Self>> {
        let cat_lion = sumner::cat_lion(paths)?;
        let gallop = sumner::horse_elephant_gallop(paths)?;
        let horse_poses = sumner::horse_poses(paths)?;
        Ok(vec![
            Self::split(
                "cat-lion",
                cat_lion.source,
                cat_lion.target,
                Vec::new(),
                |i| i < 6,
                false,
            )?,
            Self::split(
                "horse-elephant",
                gallop.source,
                gallop.target,
                horse_poses.into_parts().1,
                |i| i % 2 == 0,
                true,
            )?,
        ])
    }

    /// The pair `name` training on the poses of `source` where `seen(i)` and on `extra` source
    /// poses without references; every pose of `source` is evaluated against `target`'s.
    pub fn split(
        name: &str,
        source: PoseSet,
        target: PoseSet,
        extra: Vec<TriMesh>,
        seen: fn(usize) -> bool,
        sequence: bool,
    ) -> Result<Self> {
        let seen_poses: Vec<usize> = (0..source.len()).filter(|&i| seen(i)).collect();
        let mut train = source.select(&seen_poses)?.into_parts().1;
        train.extend(extra);
        let train = PoseSet::new(source.name(), source.template().clone(), train)?;
        let held_out = (0..source.len()).map(|i| !seen(i)).collect();
        let set = TransferSet::new(name, train)
            .with_eval_marked(EvalPoses::new(source, vec![target])?, held_out)?;
        Ok(Self { set, sequence })
    }

    /// The pair's name.
    pub fn name(&self) -> &str {
        self.set.name()
    }
}

/// What the animal protocol runs.
#[derive(Clone, Debug, PartialEq)]
pub struct AnimalProtocol {
    /// Training steps (Jacobian variant, batch 1).
    pub steps: u64,
    /// The settings of the training.
    pub training: Training,
    /// α's fit (`None`: no refined rows).
    pub refine: Option<RefineSettings>,
}

impl Default for AnimalProtocol {
    /// The protocol of docs/results.md: 400 steps, α (200 steps).
    fn default() -> Self {
        Self {
            steps: 400,
            training: Training::default(),
            refine: Some(RefineSettings {
                steps: 200,
                lr: None,
                weights: None,
                thick: None,
                seed: 0,
            }),
        }
    }
}

/// Errors of the seen and the held-out poses with their no-transfer floors (`[transfer,
/// floor]`), the transfers' inverted faces (seen, held out), and every transfer (normalized
/// target frame, in the evaluated poses' order).
#[derive(Clone, Debug)]
pub struct AnimalOutcome {
    /// The training poses: transfer and no-transfer errors.
    pub seen: [ErrorSummary; 2],
    /// The held-out poses: transfer and no-transfer errors.
    pub held_out: [ErrorSummary; 2],
    /// Inverted faces of the seen and of the held-out transfers.
    pub flips: [FlipSummary; 2],
    /// Face pairs crossing in the seen and in the held-out poses but not in the target's
    /// template at rest ([`npr_eval::new_self_intersections`]), `[transfers, references]`: an ear pushed
    /// into the head, which no face count sees.
    pub crossings: [[usize; 2]; 2],
    /// Vertices of the target's thin parts whose sheets have passed through each other in the
    /// seen and in the held-out poses ([`npr_eval::ThinPartCounter`]), `[transfers,
    /// references]`: how much of an ear is inside out.
    pub thin_crossed: [[usize; 2]; 2],
    /// Every transfer.
    pub transfers: Vec<TriMesh>,
}

/// The animal protocol's outcome on one pair.
#[derive(Debug)]
pub struct AnimalReport {
    name: String,
    held_out: Vec<bool>,
    set: EvalSet,
    /// Seconds the training took (all runs together).
    pub train_seconds: f64,
    /// The transfers.
    pub outcome: AnimalOutcome,
    /// The transfers through α, when fitted.
    pub refined: Option<AnimalOutcome>,
    /// α's fit and the seconds it took (`None`: reused), when fitted.
    pub fit: Option<(FitOptions, Option<f64>)>,
}

/// Runs `protocol` on `pair` into the folder `out` (the model folder, reused or resumed there
/// unless `protocol.training.fresh`), telling `on_event` what it does.
pub fn animal_protocol(
    pair: &AnimalPair,
    protocol: &AnimalProtocol,
    out: &Path,
    mut on_event: impl FnMut(ProtocolEvent<'_>),
) -> Result<AnimalReport> {
    let on_event: &mut dyn FnMut(ProtocolEvent<'_>) = &mut on_event;
    let set = &pair.set;
    let eval = set.eval().ok_or_else(|| PipelineError::InvalidArgument {
        name: "animal pair",
        message: format!("{} has no poses with references", set.name()),
    })?;
    let options = protocol.training.options(Variant::Jacobian, protocol.steps);
    let data = set.watched(WATCHED_POSES, None)?;
    on_event(ProtocolEvent::Note(&format!(
        "{}: training on {} poses ({} vertices, {} faces), {} steps",
        set.name(),
        data.train().len(),
        data.train().vertex_count(),
        data.train().face_count(),
        protocol.steps
    )));
    let run = RunOptions {
        eval_every: 50,
        checkpoint_every: 50,
    };
    let (summary, model) = train(&data, options, out, &protocol.training, run, on_event)?;
    let t = Instant::now();
    let eval_set = EvalSet::new(&model, eval, None)?;
    let held_out = set.held_out_marks().to_vec();
    let outcome = transfer_all(&model, &eval_set, &held_out, None)?;
    on_event(ProtocolEvent::Note(&format!(
        "{}: trained {:.0} s, {} transfers in {:.0} s",
        set.name(),
        summary.train_seconds,
        outcome.transfers.len(),
        t.elapsed().as_secs_f64()
    )));
    let (refined, fit) = match &protocol.refine {
        Some(settings) => {
            let options = settings.fit_options(model.nets().config());
            let (refinement, seconds) = fit_or_reuse(
                &model,
                &summary.model_dir,
                set.train().poses(),
                eval_set.targets()[0].target(),
                options,
                protocol.training.fresh,
                on_event,
            )?;
            let refined = transfer_all(&model, &eval_set, &held_out, Some(&refinement))?;
            (Some(refined), Some((options, seconds)))
        }
        None => (None, None),
    };
    Ok(AnimalReport {
        name: set.name().to_owned(),
        held_out,
        set: eval_set,
        train_seconds: summary.train_seconds,
        outcome,
        refined,
        fit,
    })
}

/// Every source pose of `set` on its target, through α when `refinement` is given.
fn transfer_all(
    model: &PoseModel,
    set: &EvalSet,
    held_out: &[bool],
    refinement: Option<&Refinement>,
) -> Result<AnimalOutcome> {
    let t = &set.targets()[0];
    let flip_counter = FlipCounter::new(t.target().prepared().mesh());
    let crossing_counter = SelfIntersectionCounter::new(t.target().prepared().mesh());
    let thin_counter = ThinPartCounter::new(t.target().prepared().mesh());
    let mut out = AnimalOutcome {
        seen: Default::default(),
        held_out: Default::default(),
        flips: Default::default(),
        crossings: [[0; 2]; 2],
        thin_crossed: [[0; 2]; 2],
        transfers: Vec::new(),
    };
    for (i, pose) in set.source_poses().iter().enumerate() {
        let latent = model.extract_prepared(pose)?;
        let latent = match refinement {
            Some(r) => model.refine(&latent, r)?,
            None => latent,
        };
        let result = model.decode(&latent, t.target())?;
        let reference = &t.references()[i];
        let k = usize::from(held_out[i]);
        let group = if held_out[i] {
            &mut out.held_out
        } else {
            &mut out.seen
        };
        let (flips, crossings, thin) = (
            &mut out.flips[k],
            &mut out.crossings[k],
            &mut out.thin_crossed[k],
        );
        flips.push(&flip_counter.report(&result)?);
        crossings[0] += crossing_counter.count(&result)?.pairs;
        crossings[1] += crossing_counter.count(reference)?.pairs;
        thin[0] += thin_counter.count(&result)?;
        thin[1] += thin_counter.count(reference)?;
        group[0].push(&VertexErrors::between(&result, reference)?);
        group[1].push(&VertexErrors::between(
            t.target().prepared().mesh(),
            reference,
        )?);
        out.transfers.push(result);
    }
    Ok(out)
}

impl AnimalReport {
    /// The pair's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The pair's rows of the animal table: held-out and training poses, without and with α.
    pub fn table_rows(&self) -> String {
        let mut s = String::new();
        for (method, o) in [("", Some(&self.outcome)), (" + α", self.refined.as_ref())] {
            let Some(o) = o else { continue };
            for (what, [tr, floor], flips, crossings, thin) in [
                (
                    "held-out",
                    &o.held_out,
                    &o.flips[1],
                    o.crossings[1],
                    o.thin_crossed[1],
                ),
                (
                    "training",
                    &o.seen,
                    &o.flips[0],
                    o.crossings[0],
                    o.thin_crossed[0],
                ),
            ] {
                let per_pose = |c: usize| c as f64 / tr.count.max(1) as f64;
                let _ = writeln!(
                    s,
                    "| {}{method} | {} {what} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} % ({}, {:.1} per pose) | {:.1} ({:.1}) | {:.1} ({:.1}) |",
                    self.name,
                    tr.count,
                    tr.pmd * 1e3,
                    floor.pmd * 1e3,
                    tr.mean_distance * 1e2,
                    tr.max_distance * 1e2,
                    flips.total.inverted_fraction() * 100.0,
                    flips.total.inverted,
                    flips.total.inverted as f64 / tr.count as f64,
                    per_pose(crossings[0]),
                    per_pose(crossings[1]),
                    per_pose(thin[0]),
                    per_pose(thin[1])
                );
            }
        }
        s
    }

    /// The line on α's fit (`None` without α).
    pub fn fit_line(&self) -> Option<String> {
        self.fit.as_ref().map(|(options, seconds)| {
            format!(
                "{}: α {options}: {}",
                self.name,
                seconds.map_or("reused".into(), |s| format!("fitted in {s:.0} s"))
            )
        })
    }

    /// The picture's rows: up to four held-out poses, each source, reference, transfer and,
    /// with α, the transfer through α.
    pub fn picture_rows(&self) -> Vec<PictureRow> {
        let t = &self.set.targets()[0];
        (0..self.set.source_poses().len())
            .filter(|&i| self.held_out[i])
            .take(4)
            .map(|i| {
                let mut row = vec![
                    (
                        self.set.source_poses()[i].clone(),
                        format!("source {i}"),
                        colors::SOURCE,
                    ),
                    (
                        t.references()[i].clone(),
                        "reference".into(),
                        colors::REFERENCE,
                    ),
                    (
                        self.outcome.transfers[i].clone(),
                        "transfer".into(),
                        colors::RESULT,
                    ),
                ];
                if let Some(r) = &self.refined {
                    row.push((
                        r.transfers[i].clone(),
                        "transfer + alpha".into(),
                        colors::REFINED,
                    ));
                }
                row
            })
            .collect()
    }

    /// The target at rest and every transfer (through α when fitted) in the target's own
    /// frame: the frames of an animation.
    pub fn frames(&self) -> Result<(TriMesh, Vec<TriMesh>)> {
        let prepared = self.set.targets()[0].target().prepared();
        let outcome = self.refined.as_ref().unwrap_or(&self.outcome);
        let frames = outcome
            .transfers
            .iter()
            .map(|m| prepared.to_own_frame(m))
            .collect::<Result<Vec<_>>>()?;
        Ok((prepared.to_own_frame(prepared.mesh())?, frames))
    }

    /// The target's name.
    pub fn target_name(&self) -> &str {
        self.set.targets()[0].target().name()
    }
}

/// The animal table of `reports`: a header, each pair's rows, then the α fit lines.
pub fn animal_table(reports: &[AnimalReport]) -> String {
    let mut s = String::from(
        "| transfer | poses | PMD ×10⁻³ | no transfer PMD ×10⁻³ | mean dist ×10⁻² | max dist ×10⁻² | inverted faces (count in all poses, per pose) | new crossing face pairs per pose (references) | thin-part vertices crossed per pose (references) |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for r in reports {
        s.push_str(&r.table_rows());
    }
    s.push('\n');
    for line in reports.iter().filter_map(AnimalReport::fit_line) {
        let _ = writeln!(s, "{line}");
    }
    s
}
