//! The body protocol (docs/results.md, "Body benchmark"): each variant trained on the body
//! benchmark's source identity, every test pose transferred to every test identity and
//! compared with the identity in that pose, next to the no-transfer floor; α fitted on the
//! chosen identities.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use npr_data::TransferSet;
use npr_data::anny::benchmark::BenchmarkManifest;
use npr_eval::{ErrorSummary, FlipSummary};
use npr_refine::{FitOptions, Refinement};
use serde::{Deserialize, Serialize};

use super::{PictureRow, ProtocolEvent, RefineSettings, Training, colors, fit_or_reuse, train};
use crate::{EvalReport, EvalSet, PipelineError, PoseModel, Result, RunOptions, Variant};

/// Test poses a training watches (the first ones).
pub const WATCHED_POSES: usize = 16;
/// Test identities a training watches: a close and a wide one (those that exist).
pub const WATCHED_TARGETS: [usize; 2] = [0, 10];
/// Identities drawn with a spread below this are "close", the others "wide".
const CLOSE_BELOW: f64 = 0.1;

/// A body benchmark: the transfer set (test poses held out; training poses on the test
/// identities, when there, seen) and each test identity's spread.
#[derive(Clone, Debug)]
pub struct BodyBenchmark {
    /// Where it came from, as the report names it (the benchmark folder).
    pub label: String,
    /// Training poses of the source; test poses on the source and on every identity.
    pub set: TransferSet,
    /// Per test identity: the standard deviation its parameters were drawn with
    /// (close below 0.1, wide above).
    pub spreads: Vec<f64>,
}

impl BodyBenchmark {
    /// The benchmark folder `dir` (`cargo xtask make-body-benchmark` writes one), with the first
    /// `seen` training poses on the test identities where the benchmark has them (the paper's
    /// protocol rows).
    pub fn open(dir: &Path, seen: usize) -> Result<Self> {
        let manifest = BenchmarkManifest::read(dir)?;
        Ok(Self {
            label: dir.display().to_string(),
            set: manifest.transfer_set(dir, seen, false)?,
            spreads: manifest.test_identities.iter().map(|i| i.spread).collect(),
        })
    }
}

/// What the body protocol runs.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyProtocol {
    /// Training steps of each variant (batch 1).
    pub steps: u64,
    /// Test poses evaluated per identity (the first N; 0: all).
    pub test_poses: usize,
    /// The variants trained, the Jacobian one first when both are.
    pub variants: Vec<Variant>,
    /// The settings of every training.
    pub training: Training,
    /// α's fit on the Jacobian model (`None`: no refined rows).
    pub refine: Option<RefineSettings>,
    /// Identities (indices into the benchmark's) that get an α (`None`: all).
    pub refine_identities: Option<Vec<usize>>,
}

impl Default for BodyProtocol {
    /// The protocol of docs/results.md: 1500 steps per variant, 30 test poses, both variants,
    /// α (200 steps) on every identity.
    fn default() -> Self {
        Self {
            steps: 1500,
            test_poses: 30,
            variants: Variant::ALL.to_vec(),
            training: Training::default(),
            refine: Some(RefineSettings {
                steps: 200,
                lr: None,
                weights: None,
                thick: None,
                seed: 0,
            }),
            refine_identities: None,
        }
    }
}

/// One identity's errors and inverted faces, per method.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IdentityRow {
    /// The identity's name.
    pub name: String,
    /// Its spread.
    pub spread: f64,
    /// The Jacobian variant's errors.
    pub jacobian: ErrorSummary,
    /// The Jacobian variant's inverted faces.
    pub jacobian_flips: FlipSummary,
    /// The Jacobian variant through the identity's α, and the seconds its fit took (`None`:
    /// reused from an earlier run), for the identities refined.
    pub refined: Option<(ErrorSummary, FlipSummary, Option<f64>)>,
    /// The vertex variant's (`None` when it was not trained).
    pub vertex: Option<(ErrorSummary, FlipSummary)>,
    /// The target at rest against the references.
    pub no_transfer: ErrorSummary,
    /// The paper's protocol: the Jacobian variant's errors and inverted faces on the
    /// source's training poses transferred to the identity (`None` without them).
    #[serde(default)]
    pub seen_jacobian: Option<(ErrorSummary, FlipSummary)>,
    /// The vertex variant's, likewise.
    #[serde(default)]
    pub seen_vertex: Option<(ErrorSummary, FlipSummary)>,
    /// The target at rest against the training poses on it.
    #[serde(default)]
    pub seen_no_transfer: Option<ErrorSummary>,
}

/// The body protocol's figures (`results.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyResults {
    /// The benchmark's label.
    pub benchmark: String,
    /// Vertices of every mesh.
    pub vertices: usize,
    /// Faces of every mesh.
    pub faces: usize,
    /// Training steps per variant.
    pub steps: u64,
    /// Test poses per identity.
    pub test_poses: usize,
    /// Training poses per identity of the paper's protocol rows (0: none).
    #[serde(default)]
    pub seen_poses: usize,
    /// Training seconds of the Jacobian and the vertex variant (0 when not trained here).
    pub train_seconds: [f64; 2],
    /// Evaluation seconds, likewise.
    pub eval_seconds: [f64; 2],
    /// Per test identity.
    pub identities: Vec<IdentityRow>,
    /// The fit of every α (`None`: no refinement).
    pub refine: Option<FitOptions>,
}

/// The body protocol's outcome: the figures and what the picture shows.
#[derive(Debug)]
pub struct BodyReport {
    /// The figures.
    pub results: BodyResults,
    models: Vec<(PoseModel, EvalSet)>,
    /// Per model: the training poses on the identities (the paper's protocol), when there.
    seen_sets: Vec<EvalSet>,
    alphas: Vec<Option<Refinement>>,
}

/// Runs `protocol` on `bench` into the folder `out` (one model folder per variant, reused or
/// resumed there unless `protocol.training.fresh`), telling `on_event` what it does.
pub fn body_protocol(
    bench: &BodyBenchmark,
    protocol: &BodyProtocol,
    out: &Path,
    mut on_event: impl FnMut(ProtocolEvent<'_>),
) -> Result<BodyReport> {
    let on_event: &mut dyn FnMut(ProtocolEvent<'_>) = &mut on_event;
    let invalid = |name, message: String| PipelineError::InvalidArgument { name, message };
    // Poses are picked by index from the evaluated set: nothing is copied out of it.
    let marks = bench.set.held_out_marks();
    let held: Vec<usize> = (0..marks.len()).filter(|&i| marks[i]).collect();
    let seen: Vec<usize> = (0..marks.len()).filter(|&i| !marks[i]).collect();
    let eval = bench
        .set
        .eval()
        .filter(|_| !held.is_empty())
        .ok_or_else(|| {
            invalid(
                "benchmark",
                format!("{} has no test poses to evaluate", bench.label),
            )
        })?;
    let identities = eval.targets().len();
    if bench.spreads.len() != identities {
        return Err(invalid(
            "spreads",
            format!(
                "{} spreads for {identities} test identities of {}; give one per identity",
                bench.spreads.len(),
                bench.label
            ),
        ));
    }
    if let Some(&bad) = protocol
        .refine_identities
        .iter()
        .flatten()
        .find(|&&i| i >= identities)
    {
        return Err(invalid(
            "refine identities",
            format!(
                "{bad}: the benchmark has {identities} identities (0 to {})",
                identities.saturating_sub(1)
            ),
        ));
    }
    if protocol.variants.first() != Some(&Variant::Jacobian) {
        return Err(invalid(
            "variants",
            "the Jacobian variant comes first (its rows are the table's reference)".into(),
        ));
    }
    let poses = if protocol.test_poses == 0 {
        held.len()
    } else {
        protocol.test_poses.min(held.len())
    };
    let picked = &held[..poses];
    let watched_targets: Vec<usize> = WATCHED_TARGETS
        .into_iter()
        .filter(|&t| t < identities)
        .collect();
    let data = bench.set.watched(WATCHED_POSES, Some(&watched_targets))?;

    let mut models = Vec::new();
    let (mut train_seconds, mut eval_seconds) = ([0.0; 2], [0.0; 2]);
    let mut reports: Vec<EvalReport> = Vec::new();
    let mut seen_reports: Vec<EvalReport> = Vec::new();
    let mut seen_sets = Vec::new();
    let mut refined: Option<(EvalReport, Vec<Option<f64>>)> = None;
    let mut fit_options = None;
    let mut alphas: Vec<Option<Refinement>> = Vec::new();
    for (k, &variant) in protocol.variants.iter().enumerate() {
        let options = protocol.training.options(variant, protocol.steps);
        let dir = out.join(variant.name());
        on_event(ProtocolEvent::Note(&format!(
            "training the {variant} variant, {} steps -> {}",
            protocol.steps,
            dir.display()
        )));
        let run = RunOptions {
            eval_every: 250,
            checkpoint_every: 100,
        };
        let (summary, model) = train(&data, options, &dir, &protocol.training, run, on_event)?;
        train_seconds[k] = summary.train_seconds;
        let t = Instant::now();
        let set = EvalSet::new(&model, eval, Some(picked))?;
        on_event(ProtocolEvent::CountStarted {
            total: poses as u64,
        });
        let mut done = 0;
        let report = set.evaluate(&model, || {
            done += 1;
            on_event(ProtocolEvent::Counted { done })
        })?;
        on_event(ProtocolEvent::Finished);
        eval_seconds[k] = t.elapsed().as_secs_f64();
        on_event(ProtocolEvent::Note(&format!(
            "{variant}: transfer {}; no transfer {} ({:.0} s)",
            report.transfer(),
            report.no_transfer(),
            eval_seconds[k]
        )));
        reports.push(report);
        if !seen.is_empty() {
            let seen_set = EvalSet::new(&model, eval, Some(&seen))?;
            let report = seen_set.evaluate(&model, || {})?;
            seen_sets.push(seen_set);
            on_event(ProtocolEvent::Note(&format!(
                "{variant} on {} training poses: transfer {}; no transfer {}",
                seen.len(),
                report.transfer(),
                report.no_transfer()
            )));
            seen_reports.push(report);
        }
        if variant == Variant::Jacobian
            && let Some(settings) = &protocol.refine
        {
            let options = settings.fit_options(model.nets().config());
            fit_options = Some(options);
            let mut fitted = Vec::new();
            let mut seconds = Vec::new();
            for (i, t) in set.targets().iter().enumerate() {
                let chosen = protocol
                    .refine_identities
                    .as_ref()
                    .is_none_or(|chosen| chosen.contains(&i));
                if chosen {
                    let (alpha, s) = fit_or_reuse(
                        &model,
                        &summary.model_dir,
                        data.train().poses(),
                        t.target(),
                        options,
                        protocol.training.fresh,
                        on_event,
                    )?;
                    fitted.push(Some(alpha));
                    seconds.push(s);
                } else {
                    fitted.push(None);
                    seconds.push(None);
                }
            }
            let refs: Vec<_> = fitted.iter().map(Option::as_ref).collect();
            let report = set.evaluate_refined(&model, &refs, || {})?;
            on_event(ProtocolEvent::Note(&format!(
                "Jacobian + α: transfer {}",
                report.transfer()
            )));
            refined = Some((report, seconds));
            alphas = fitted;
        }
        models.push((model, set));
    }
    let identities: Vec<IdentityRow> = bench
        .spreads
        .iter()
        .enumerate()
        .map(|(i, &spread)| IdentityRow {
            name: reports[0].targets[i].name.clone(),
            spread,
            jacobian: reports[0].targets[i].transfer,
            jacobian_flips: reports[0].targets[i].flips.clone(),
            refined: refined.as_ref().and_then(|(report, seconds)| {
                let t = &report.targets[i];
                alphas
                    .get(i)
                    .is_some_and(Option::is_some)
                    .then(|| (t.transfer, t.flips.clone(), seconds[i]))
            }),
            vertex: reports
                .get(1)
                .map(|r| (r.targets[i].transfer, r.targets[i].flips.clone())),
            no_transfer: reports[0].targets[i].no_transfer,
            seen_jacobian: seen_reports
                .first()
                .map(|r| (r.targets[i].transfer, r.targets[i].flips.clone())),
            seen_vertex: seen_reports
                .get(1)
                .map(|r| (r.targets[i].transfer, r.targets[i].flips.clone())),
            seen_no_transfer: seen_reports.first().map(|r| r.targets[i].no_transfer),
        })
        .collect();
    let results = BodyResults {
        benchmark: bench.label.clone(),
        vertices: data.train().vertex_count(),
        faces: data.train().face_count(),
        steps: protocol.steps,
        test_poses: poses,
        seen_poses: seen.len(),
        train_seconds,
        eval_seconds,
        identities,
        refine: fit_options,
    };
    Ok(BodyReport {
        results,
        models,
        seen_sets,
        alphas,
    })
}

impl BodyResults {
    /// The markdown table: PMD, distances and inverted faces per method, over close, wide and
    /// all identities; with refinement, the Jacobian variant with and without α over the
    /// refined ones; then a line on sizes, steps and times.
    pub fn table(&self) -> String {
        type Keep = fn(&IdentityRow) -> bool;
        let groups: [Keep; 3] = [
            |i| i.spread < CLOSE_BELOW,
            |i| i.spread >= CLOSE_BELOW,
            |_| true,
        ];
        let mut s = String::new();
        let _ = writeln!(
            s,
            "| method | identities | PMD ×10⁻³ close | PMD ×10⁻³ wide | PMD ×10⁻³ all | mean dist ×10⁻² all | max dist ×10⁻² all | inverted faces per pose |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
        );
        type Pick = fn(&IdentityRow) -> Option<(&ErrorSummary, Option<&FlipSummary>)>;
        let mut methods: Vec<(&str, bool, Pick)> = vec![
            ("Jacobian (ours, small)", false, |i| {
                Some((&i.jacobian, Some(&i.jacobian_flips)))
            }),
            ("vertex (Sec. 3.2, small)", false, |i| {
                i.vertex.as_ref().map(|(e, f)| (e, Some(f)))
            }),
            ("no transfer (target at rest)", false, |i| {
                Some((&i.no_transfer, None))
            }),
            ("Jacobian, training poses (paper's protocol)", false, |i| {
                i.seen_jacobian.as_ref().map(|(e, f)| (e, Some(f)))
            }),
            ("vertex, training poses (paper's protocol)", false, |i| {
                i.seen_vertex.as_ref().map(|(e, f)| (e, Some(f)))
            }),
            ("no transfer, training poses", false, |i| {
                i.seen_no_transfer.as_ref().map(|e| (e, None))
            }),
        ];
        if self.identities.iter().any(|i| i.refined.is_some()) {
            methods.push(("Jacobian (ours, small)", true, |i| {
                i.refined
                    .as_ref()
                    .map(|_| (&i.jacobian, Some(&i.jacobian_flips)))
            }));
            methods.push(("Jacobian + α (Sec. 3.4)", true, |i| {
                i.refined.as_ref().map(|(e, f, _)| (e, Some(f)))
            }));
        }
        for (name, subset, pick) in methods {
            let mut counts = [0usize; 2];
            let sums: Vec<(ErrorSummary, FlipSummary)> = groups
                .iter()
                .enumerate()
                .map(|(g, keep)| {
                    let mut sum = (ErrorSummary::default(), FlipSummary::default());
                    for (e, f) in self.identities.iter().filter(|i| keep(i)).filter_map(pick) {
                        sum.0.merge(e);
                        if let Some(f) = f {
                            sum.1.merge(f);
                        }
                        if g < 2 {
                            counts[g] += 1;
                        }
                    }
                    sum
                })
                .collect();
            if counts[0] + counts[1] == 0 {
                continue;
            }
            let pmd = |g: usize| {
                if counts[g] == 0 {
                    "–".to_owned()
                } else {
                    format!("{:.4}", sums[g].0.pmd * 1e3)
                }
            };
            let who = if subset {
                format!("{} close + {} wide refined", counts[0], counts[1])
            } else {
                format!("{} close + {} wide", counts[0], counts[1])
            };
            let (all, flips) = &sums[2];
            let per_pose = if flips.meshes == 0 {
                "–".to_owned()
            } else {
                format!("{:.2}", flips.total.inverted as f64 / flips.meshes as f64)
            };
            let _ = writeln!(
                s,
                "| {name} | {who} | {} | {} | {:.4} | {:.4} | {:.4} | {per_pose} |",
                pmd(0),
                pmd(1),
                all.pmd * 1e3,
                all.mean_distance * 1e2,
                all.max_distance * 1e2
            );
        }
        let close = self
            .identities
            .iter()
            .filter(|i| i.spread < CLOSE_BELOW)
            .count();
        let _ = writeln!(
            s,
            "\n{} identities ({close} close, {} wide) × {} test poses each{}, {} vertices / {} \
             faces; {} steps per variant (train {:.0} s / {:.0} s, evaluation {:.0} s / {:.0} s).",
            self.identities.len(),
            self.identities.len() - close,
            self.test_poses,
            if self.seen_poses > 0 {
                format!(" (and {} training poses)", self.seen_poses)
            } else {
                String::new()
            },
            self.vertices,
            self.faces,
            self.steps,
            self.train_seconds[0],
            self.train_seconds[1],
            self.eval_seconds[0],
            self.eval_seconds[1]
        );
        if let Some(o) = &self.refine {
            let fits: Vec<f64> = self
                .identities
                .iter()
                .filter_map(|i| i.refined.as_ref().and_then(|(_, _, s)| *s))
                .collect();
            let timing = if fits.is_empty() {
                "reused from an earlier run".to_owned()
            } else {
                format!(
                    "{} fitted here, {:.0} s each on average",
                    fits.len(),
                    fits.iter().sum::<f64>() / fits.len() as f64
                )
            };
            let _ = writeln!(s, "α: {o}; {timing}.");
        }
        s
    }
}

impl BodyReport {
    /// The trained models (Jacobian first) with the evaluation set each was measured on.
    pub fn models(&self) -> &[(PoseModel, EvalSet)] {
        &self.models
    }

    /// Per test identity: its α (`None` where none was fitted).
    pub fn alphas(&self) -> &[Option<Refinement>] {
        &self.alphas
    }

    /// The picture's rows: two close and two wide identities (refined ones when there are);
    /// per test pose 0 and 1: source, reference, Jacobian, Jacobian + α where the identity has
    /// one, vertex where trained.
    pub fn picture_rows(&self) -> Result<Vec<PictureRow>> {
        let sets: Vec<&EvalSet> = self.models.iter().map(|(_, set)| set).collect();
        self.rows_of(&sets)
    }

    /// The same rows for training poses 0 and 1 (the paper's protocol; `None` without them).
    pub fn seen_picture_rows(&self) -> Option<Result<Vec<PictureRow>>> {
        (!self.seen_sets.is_empty())
            .then(|| self.rows_of(&self.seen_sets.iter().collect::<Vec<_>>()))
    }

    /// Rows of the picture of `sets` (one per model, in the models' order).
    fn rows_of(&self, sets: &[&EvalSet]) -> Result<Vec<PictureRow>> {
        let jac = &self.models[0].0;
        let jac_set = sets[0];
        let spreads: Vec<f64> = self.results.identities.iter().map(|i| i.spread).collect();
        let n = jac_set.targets().len();
        let refined = |i: usize| self.alphas.get(i).is_some_and(Option::is_some);
        let pick = |close: bool| -> Vec<usize> {
            let of_kind = (0..n).filter(|&i| (spreads[i] < CLOSE_BELOW) == close);
            let preferred: Vec<usize> = of_kind.clone().filter(|&i| refined(i)).take(2).collect();
            if preferred.is_empty() {
                of_kind.take(2).collect()
            } else {
                preferred
            }
        };
        let shown: Vec<usize> = pick(true).into_iter().chain(pick(false)).collect();
        let poses: Vec<usize> = (0..jac_set.source_poses().len().min(2)).collect();
        let mut rows: Vec<PictureRow> = Vec::new();
        for &t in &shown {
            let mut row = Vec::new();
            let target = jac_set.targets()[t].target();
            for &p in &poses {
                let source = &jac_set.source_poses()[p];
                let latent = jac.extract_prepared(source)?;
                let name = target.name().to_owned();
                row.push((source.clone(), format!("source pose {p}"), colors::SOURCE));
                row.push((
                    jac_set.targets()[t].references()[p].clone(),
                    format!("{name} reference"),
                    colors::REFERENCE,
                ));
                row.push((
                    jac.decode(&latent, target)?,
                    "Jacobian".to_owned(),
                    colors::RESULT,
                ));
                if let Some(Some(alpha)) = self.alphas.get(t) {
                    let refined = jac.decode(&jac.refine(&latent, alpha)?, target)?;
                    row.push((refined, "Jacobian + alpha".to_owned(), colors::REFINED));
                }
                if let (Some((vert, _)), Some(vert_set)) = (self.models.get(1), sets.get(1)) {
                    let vs = &vert_set.source_poses()[p];
                    let b =
                        vert.decode(&vert.extract_prepared(vs)?, vert_set.targets()[t].target())?;
                    row.push((b, "vertex".to_owned(), colors::VERTEX));
                }
            }
            rows.push(row);
        }
        Ok(rows)
    }
}
