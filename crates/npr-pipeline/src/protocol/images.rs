//! The image protocol (docs/results.md, "Image metrics"; the paper's Tables 1–2 layout): FID,
//! KID and identity-classifier accuracy of renders of each source identity's poses transferred
//! onto every other identity, against renders of that identity's ground-truth variations, all
//! rendered under one [`EvalProtocol`]; PMD where the target has pose-wise references
//! (horse ↔ elephant, cat ↔ lion). Rows: no transfer (the target's template at rest), the
//! vertex variant, the Jacobian variant; floors and ceilings: the ground truth against itself
//! split in two (FID/KID) and the classifier's accuracy on held-out variations.

use std::fmt::Write as _;
use std::ops::ControlFlow;
use std::path::Path;
use std::time::Instant;

use npr_data::animals::AnimalIdentity;
use npr_data::{EvalPoses, PoseSet, TransferSet};
use npr_eval::{
    ErrorSummary, FeatureStats, Features, Kid, KidOptions, VertexErrors, fid, frechet_distance, kid,
};
use npr_render::{EvalProtocol, IdentityFrame, Image, Orientation};
use npr_vision::classifier::{LabelledImages, Progress, TrainOptions, TrainingData};
use npr_vision::{Classifier, InceptionV3, ResNet18Config, train_classifier};
use serde::{Deserialize, Serialize};

use super::{ProtocolEvent, Training, train};
use crate::{PipelineError, PoseModel, Result, RunOptions, TargetTemplate, Variant};

/// The features FID and KID compare: one row per image.
pub trait ImageFeatures {
    /// The features of `images`, named `name`.
    fn features(&self, name: &str, images: &[Image]) -> Result<Features>;
}

/// Inception-v3 pool3 features, the FID's.
impl ImageFeatures for InceptionV3 {
    fn features(&self, name: &str, images: &[Image]) -> Result<Features> {
        Ok(Features::from_rows(
            name,
            &InceptionV3::features(self, images)?,
        )?)
    }
}

/// Variations `i` with `i % 4 == 3` are the held-out quarter of every identity: the
/// classifier's validation poses and the pose models' watched poses.
pub fn held_out(i: usize) -> bool {
    i % 4 == 3
}

/// Whether the target's variations are, pose for pose, the source's poses on the target (the
/// deformation-transfer references of Sumner & Popović).
pub fn pose_wise(source: &str, target: &str) -> bool {
    matches!(
        (source, target),
        ("horse", "elephant") | ("elephant", "horse") | ("cat", "lion") | ("lion", "cat")
    )
}

/// `count` indices evenly spaced over `0..n` (all of them when `n ≤ count`).
pub fn spaced(n: usize, count: usize) -> Vec<usize> {
    if n <= count {
        return (0..n).collect();
    }
    (0..count).map(|k| k * n / count).collect()
}

/// What the image protocol runs.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageProtocol {
    /// How every image is rendered.
    pub render: EvalProtocol,
    /// The identities whose poses are transferred onto every other one.
    pub sources: Vec<String>,
    /// Training steps of each source's pose models (vertex and Jacobian variant).
    pub steps: u64,
    /// The settings of those trainings.
    pub training: Training,
    /// Source poses transferred per (source, target) pair, evenly spaced over the source's
    /// variations.
    pub poses_per_source: usize,
    /// The identity classifier's training.
    pub classifier: TrainOptions,
    /// Width of the classifier's first ResNet-18 layer (64: the standard network).
    pub classifier_width: usize,
    /// KID's subsets.
    pub kid: KidOptions,
}

/// One cell of the table: a method's transfers from one source onto one target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// The source identity.
    pub source: String,
    /// The target identity.
    pub target: String,
    /// `no transfer`, `vertex` or `Jacobian`.
    pub method: String,
    /// Images scored.
    pub images: usize,
    /// FID against the target's ground truth.
    pub fid: f64,
    /// KID against it.
    pub kid: Kid,
    /// Share of the images the classifier labels as the target.
    pub accuracy: f64,
    /// PMD ×1 (normalized target frame) where the target has pose-wise references.
    pub pmd: Option<ErrorSummary>,
}

/// A floor/ceiling line of one identity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IdentityBounds {
    /// The identity.
    pub name: String,
    /// Its variations.
    pub variations: usize,
    /// Where they come from.
    pub source: String,
    /// FID between the renders of its even and its odd variations.
    pub split_fid: f64,
    /// KID between them.
    pub split_kid: Kid,
    /// The classifier's accuracy on renders of its held-out variations.
    pub held_out_accuracy: f64,
}

/// Where the protocol's time went, in seconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Rendering the ground truth.
    pub ground_truth_renders_s: f64,
    /// Its features.
    pub ground_truth_features_s: f64,
    /// Features per 1000 renders.
    pub features_per_1000_renders_s: f64,
    /// Training (or loading) the classifier.
    pub classifier_training_s: f64,
    /// Training (or loading) the pose models.
    pub pose_model_training_s: f64,
    /// Transfers, their renders and metrics.
    pub transfers_and_metrics_s: f64,
    /// Everything.
    pub total_s: f64,
}

/// The image protocol's outcome.
#[derive(Debug)]
pub struct ImageReport {
    /// Per identity: floors and ceilings.
    pub bounds: Vec<IdentityBounds>,
    /// Per (source, target, method).
    pub cells: Vec<Cell>,
    /// The times.
    pub timings: Timings,
    /// The classifier's accuracy on the held-out variations of all identities.
    pub validation_accuracy: f64,
    /// The first variation of every identity, one row per identity, one image per view.
    pub ground_truth_sheet: Image,
    /// Per `<source>-<variant>`: the first transferred pose on every target, a row each.
    pub transfer_sheets: Vec<(String, Image)>,
}

/// One identity's ground truth under the protocol.
struct GroundTruth {
    name: String,
    frame: IdentityFrame,
    /// One image per view and variation, variation-major.
    images: Vec<Image>,
    features: Features,
    /// Mean and covariance of `features`, which every cell onto this identity compares with.
    stats: FeatureStats,
    /// The template at rest: the no-transfer row.
    template_features: Features,
    template_images: Vec<Image>,
}

/// Runs `protocol` on `identities` with the image features `features` into the folder `out`
/// (the classifier in `out/classifier`, the pose models in `out/models`, reused there unless
/// `protocol.training.fresh`), telling `on_event` what it does.
pub fn image_protocol(
    identities: &[AnimalIdentity],
    features: &dyn ImageFeatures,
    protocol: &ImageProtocol,
    out: &Path,
    mut on_event: impl FnMut(ProtocolEvent<'_>),
) -> Result<ImageReport> {
    let on_event: &mut dyn FnMut(ProtocolEvent<'_>) = &mut on_event;
    let start = Instant::now();
    if let Some(s) = protocol
        .sources
        .iter()
        .find(|s| !identities.iter().any(|a| a.poses.name() == s.as_str()))
    {
        return Err(PipelineError::InvalidArgument {
            name: "sources",
            message: format!(
                "{s}: not among the identities evaluated ({})",
                identities
                    .iter()
                    .map(|a| a.poses.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        });
    }
    let render = &protocol.render;
    let views = render.views.len();

    // Ground truth: renders, features, the template at rest.
    let t = Instant::now();
    let mut truth = Vec::new();
    for identity in identities {
        let frame = render.frame(identity.poses.template(), Orientation::Y_UP)?;
        let mut images = Vec::new();
        for pose in identity.poses.poses() {
            images.extend(render.render(pose, &frame)?);
        }
        let template_images = render.render(identity.poses.template(), &frame)?;
        truth.push((identity, frame, images, template_images));
    }
    let render_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut ground_truth = Vec::new();
    let mut ground_truth_renders = 0;
    for (identity, frame, images, template_images) in truth {
        let name = identity.poses.name().to_owned();
        let all = features.features(&name, &images)?;
        let template_features = features.features(&format!("{name} template"), &template_images)?;
        ground_truth_renders += images.len() + template_images.len();
        ground_truth.push(GroundTruth {
            name,
            frame,
            images,
            stats: FeatureStats::of(&all)?,
            features: all,
            template_features,
            template_images,
        });
    }
    let feature_seconds = t.elapsed().as_secs_f64();
    on_event(ProtocolEvent::Note(&format!(
        "ground truth: {ground_truth_renders} renders in {render_seconds:.0} s, features in \
         {feature_seconds:.0} s"
    )));
    let ground_truth_sheet = contact_sheet(
        &ground_truth
            .iter()
            .map(|g| g.images[..views].iter().collect())
            .collect::<Vec<_>>(),
    )?;

    // The identity classifier, trained on the ground truth's training variations.
    let t = Instant::now();
    let (mut train_split, mut validation) = ((Vec::new(), Vec::new()), (Vec::new(), Vec::new()));
    for (label, g) in ground_truth.iter().enumerate() {
        for (k, image) in g.images.iter().enumerate() {
            let split = if held_out(k / views) {
                &mut validation
            } else {
                &mut train_split
            };
            split.0.push(image.clone());
            split.1.push(label);
        }
    }
    let classes: Vec<String> = ground_truth.iter().map(|g| g.name.clone()).collect();
    let config = ResNet18Config {
        base_width: protocol.classifier_width,
        ..ResNet18Config::new(classes.len())
    };
    let classifier = classifier(
        out,
        &TrainingData {
            train: LabelledImages {
                images: &train_split.0,
                labels: &train_split.1,
            },
            validation: LabelledImages {
                images: &validation.0,
                labels: &validation.1,
            },
            class_names: &classes,
        },
        config,
        protocol,
        on_event,
    )?;
    let classifier_seconds = t.elapsed().as_secs_f64();
    let validation_accuracy = classifier.info().validation_accuracy.unwrap_or(f64::NAN);
    on_event(ProtocolEvent::Note(&format!(
        "classifier: {} training and {} validation renders, validation accuracy {:.2} %, \
         {classifier_seconds:.0} s",
        train_split.0.len(),
        validation.0.len(),
        100.0 * validation_accuracy
    )));
    drop((train_split, validation));

    // Floors and ceilings.
    let mut bounds = Vec::new();
    for (label, (g, identity)) in ground_truth.iter().zip(identities).enumerate() {
        let n = g.features.len() / views;
        let rows = |even: bool| -> Vec<usize> {
            (0..n)
                .filter(|i| (i % 2 == 0) == even)
                .flat_map(|i| i * views..(i + 1) * views)
                .collect()
        };
        let (even, odd) = (
            g.features.select(format!("{} even", g.name), &rows(true))?,
            g.features.select(format!("{} odd", g.name), &rows(false))?,
        );
        let held_images: Vec<Image> = (0..g.images.len())
            .filter(|k| held_out(k / views))
            .map(|k| g.images[k].clone())
            .collect();
        bounds.push(IdentityBounds {
            name: g.name.clone(),
            variations: n,
            source: identity.source.clone(),
            split_fid: fid(&even, &odd)?,
            split_kid: kid(&even, &odd, &protocol.kid)?,
            held_out_accuracy: classifier
                .accuracy(&held_images, &vec![label; held_images.len()])?,
        });
    }

    // Transfers.
    let scorer = Scorer {
        classifier: &classifier,
        kid: &protocol.kid,
    };
    let mut cells = Vec::new();
    let mut train_seconds = 0.0;
    let t_transfers = Instant::now();
    let mut transfer_sheets = Vec::new();
    for source in &protocol.sources {
        let s = identities
            .iter()
            .position(|a| a.poses.name() == source.as_str())
            .expect("sources were checked against the set");
        let shown = spaced(identities[s].poses.len(), protocol.poses_per_source);
        for (target_index, g) in ground_truth.iter().enumerate() {
            if target_index == s {
                continue;
            }
            // One template render per view and source pose, as many images as the transfers;
            // the classifier sees each view once (repeats do not change the share it gets
            // right).
            let tiled = tile(&g.template_features, shown.len())?;
            cells.push(scorer.score(
                "no transfer",
                source,
                g,
                target_index,
                &g.template_images,
                &tiled,
                None,
            )?);
        }
        for variant in [Variant::Vertex, Variant::Jacobian] {
            let t = Instant::now();
            let model = train_source(&identities[s], variant, protocol, out, on_event)?;
            train_seconds += t.elapsed().as_secs_f64();
            let latents = shown
                .iter()
                .map(|&i| model.extract(&identities[s].poses.poses()[i]))
                .collect::<Result<Vec<_>>>()?;
            let mut sheet_rows = Vec::new();
            for (target_index, (g, target)) in ground_truth.iter().zip(identities).enumerate() {
                if target_index == s {
                    continue;
                }
                let template = TargetTemplate::new(target.poses.template(), variant)?;
                let reference = pose_wise(source, &g.name);
                let mut pmd = reference.then(ErrorSummary::default);
                let mut images = Vec::new();
                for (latent, &i) in latents.iter().zip(&shown) {
                    let normalized = model.decode(latent, &template)?;
                    if let Some(summary) = pmd.as_mut() {
                        let truth = template.prepared().prepare_pose(&target.poses.poses()[i])?;
                        summary.push(&VertexErrors::between(&normalized, &truth)?);
                    }
                    let posed = template.prepared().to_own_frame(&normalized)?;
                    images.extend(render.render(&posed, &g.frame)?);
                }
                let transferred = features.features(&format!("{source} → {}", g.name), &images)?;
                let method = variant.to_string();
                let cell =
                    scorer.score(&method, source, g, target_index, &images, &transferred, pmd)?;
                on_event(ProtocolEvent::Note(&format!(
                    "{source} → {} ({method}): FID {:.2}, KID {:.2} ×10⁻², accuracy {:.1} %",
                    g.name,
                    cell.fid,
                    cell.kid.mean * 1e2,
                    cell.accuracy * 100.0
                )));
                cells.push(cell);
                sheet_rows.push(images[..views].to_vec());
            }
            let sheet = contact_sheet(
                &sheet_rows
                    .iter()
                    .map(|r| r.iter().collect())
                    .collect::<Vec<_>>(),
            )?;
            transfer_sheets.push((format!("{source}-{variant}"), sheet));
        }
    }
    let transfer_seconds = t_transfers.elapsed().as_secs_f64() - train_seconds;
    let timings = Timings {
        ground_truth_renders_s: render_seconds,
        ground_truth_features_s: feature_seconds,
        features_per_1000_renders_s: feature_seconds / ground_truth_renders.max(1) as f64 * 1000.0,
        classifier_training_s: classifier_seconds,
        pose_model_training_s: train_seconds,
        transfers_and_metrics_s: transfer_seconds,
        total_s: start.elapsed().as_secs_f64(),
    };
    Ok(ImageReport {
        bounds,
        cells,
        timings,
        validation_accuracy,
        ground_truth_sheet,
        transfer_sheets,
    })
}

/// `features` repeated `times` times (the no-transfer row: one template for every pose).
fn tile(features: &Features, times: usize) -> Result<Features> {
    let rows: Vec<usize> = (0..times).flat_map(|_| 0..features.len()).collect();
    Ok(features.select(features.name(), &rows)?)
}

/// What every cell is scored with.
struct Scorer<'a> {
    classifier: &'a Classifier,
    kid: &'a KidOptions,
}

impl Scorer<'_> {
    /// One cell: FID and KID of `features` against the target's ground truth, and the share
    /// of `images` the classifier labels as the target (`label`).
    #[allow(clippy::too_many_arguments)]
    fn score(
        &self,
        method: &str,
        source: &str,
        target: &GroundTruth,
        label: usize,
        images: &[Image],
        features: &Features,
        pmd: Option<ErrorSummary>,
    ) -> Result<Cell> {
        Ok(Cell {
            source: source.to_owned(),
            target: target.name.clone(),
            method: method.to_owned(),
            images: features.len(),
            fid: frechet_distance(&FeatureStats::of(features)?, &target.stats)?,
            kid: kid(features, &target.features, self.kid)?,
            accuracy: self
                .classifier
                .accuracy(images, &vec![label; images.len()])?,
            pmd,
        })
    }
}

/// The identity classifier of `out/classifier`: reused when it was trained on these classes
/// under this render protocol with these options (and not fresh), trained otherwise (resuming
/// from `out/classifier-checkpoint` when a run was interrupted).
fn classifier(
    out: &Path,
    data: &TrainingData<'_>,
    config: ResNet18Config,
    protocol: &ImageProtocol,
    on_event: &mut dyn FnMut(ProtocolEvent<'_>),
) -> Result<Classifier> {
    let dir = out.join("classifier");
    let checkpoint = out.join("classifier-checkpoint");
    if protocol.training.fresh {
        for d in [&dir, &checkpoint] {
            if d.exists() {
                std::fs::remove_dir_all(d).map_err(|e| PipelineError::Io {
                    path: d.clone(),
                    source: e,
                })?;
            }
        }
    } else if dir.join("classifier.json").is_file() {
        let stored = Classifier::load(&dir)?;
        let trained: EvalProtocol = serde_json::from_value(stored.info().protocol.clone())
            .map_err(|e| PipelineError::InvalidArgument {
                name: "classifier",
                message: format!(
                    "{}: the render protocol it records does not read ({e}); remove the folder \
                     so the classifier is trained again",
                    dir.display()
                ),
            })?;
        protocol
            .render
            .check_same(&trained, &dir.display().to_string())?;
        if stored.info().class_names == data.class_names
            && stored.info().training == protocol.classifier
            && stored.info().config == config
        {
            on_event(ProtocolEvent::Note(&format!(
                "classifier: reusing {}",
                dir.display()
            )));
            return Ok(stored);
        }
    }
    let recorded = serde_json::to_value(&protocol.render).expect("the protocol serializes");
    let classifier = train_classifier(
        data,
        config,
        &protocol.classifier,
        recorded,
        &checkpoint,
        |p| {
            if let Progress::Epoch(e) = p {
                on_event(ProtocolEvent::Note(&format!(
                    "classifier epoch {}: loss {:.4}, training accuracy {:.1} %, validation {}",
                    e.epoch,
                    e.loss,
                    100.0 * e.train_accuracy,
                    e.validation_accuracy
                        .map_or("–".into(), |a| format!("{:.1} %", 100.0 * a))
                )));
            }
            ControlFlow::Continue(())
        },
    )?;
    classifier.save(&dir)?;
    Ok(classifier)
}

/// Trains (or reuses) one source identity's pose model of `variant` on its variations but the
/// held-out quarter, which it watches.
fn train_source(
    identity: &AnimalIdentity,
    variant: Variant,
    protocol: &ImageProtocol,
    out: &Path,
    on_event: &mut dyn FnMut(ProtocolEvent<'_>),
) -> Result<PoseModel> {
    let set = &identity.poses;
    let pick = |held: bool| -> Result<PoseSet> {
        Ok(set.select(
            &(0..set.len())
                .filter(|&i| held_out(i) == held)
                .collect::<Vec<_>>(),
        )?)
    };
    let watched = pick(true)?;
    let watched = watched.select(&(0..watched.len().min(4)).collect::<Vec<_>>())?;
    let data = TransferSet::new(set.name(), pick(false)?)
        .with_eval(EvalPoses::new(watched, Vec::new())?)?;
    let options = protocol.training.options(variant, protocol.steps);
    let dir = out.join("models").join(format!("{}-{variant}", set.name()));
    on_event(ProtocolEvent::Note(&format!(
        "{}: training the {variant} model on {} poses ({} vertices), {} steps",
        set.name(),
        data.train().len(),
        set.vertex_count(),
        protocol.steps
    )));
    let run = RunOptions {
        eval_every: 100,
        checkpoint_every: 100,
    };
    let (_, model) = train(&data, options, &dir, &protocol.training, run, on_event)?;
    Ok(model)
}

/// Rows of equally sized images side by side, 4 pixels apart, on white.
fn contact_sheet(rows: &[Vec<&Image>]) -> Result<Image> {
    let gap = 4;
    let (w, h) = rows
        .iter()
        .flatten()
        .next()
        .map(|i| (i.width(), i.height()))
        .ok_or_else(|| PipelineError::InvalidArgument {
            name: "contact sheet",
            message: "no images to put on a contact sheet".into(),
        })?;
    let columns = rows.iter().map(Vec::len).max().unwrap_or(0);
    let mut sheet = Image::filled(
        gap + columns * (w + gap),
        gap + rows.len() * (h + gap),
        [255, 255, 255, 255],
    )?;
    for (r, row) in rows.iter().enumerate() {
        for (c, image) in row.iter().enumerate() {
            sheet.blit(image, gap + c * (w + gap), gap + r * (h + gap));
        }
    }
    Ok(sheet)
}

impl ImageReport {
    /// The report: a line on the protocol, the floors and ceilings per identity, the methods
    /// averaged over ordered pairs, every pair, and the times.
    pub fn table(&self, protocol: &ImageProtocol) -> String {
        let mut r = String::new();
        let render = &protocol.render;
        let _ = writeln!(
            r,
            "Render protocol v{} ({}×{}, {} views); pose models: small configuration, {} steps, \
             sampling {:?}, seed {}; {} source poses per pair at most; KID: {} subsets of up to \
             {}; classifier: validation accuracy {:.2} % on held-out variations.\n",
            render.version,
            render.size,
            render.size,
            render.views.len(),
            protocol.steps,
            protocol
                .training
                .options(Variant::Jacobian, 0)
                .config
                .extractor
                .sampling,
            protocol.training.seed,
            protocol.poses_per_source,
            protocol.kid.subsets,
            protocol.kid.subset_size,
            100.0 * self.validation_accuracy
        );
        r.push_str("| identity | variations | GT even vs odd FID | KID ×10⁻² | classifier accuracy on held-out GT | source |\n| --- | --- | --- | --- | --- | --- |\n");
        for b in &self.bounds {
            let _ = writeln!(
                r,
                "| {} | {} | {:.2} | {:.2} ± {:.2} | {:.1} % | {} |",
                b.name,
                b.variations,
                b.split_fid,
                b.split_kid.mean * 1e2,
                b.split_kid.std * 1e2,
                100.0 * b.held_out_accuracy,
                b.source
            );
        }
        let mut methods: Vec<&str> = Vec::new();
        for c in &self.cells {
            if !methods.contains(&c.method.as_str()) {
                methods.push(&c.method);
            }
        }
        r.push_str("\nAveraged over ordered (source, target) pairs:\n\n| method | pairs | FID | KID ×10⁻² | accuracy | PMD ×10⁻³ (pose-wise pairs) |\n| --- | --- | --- | --- | --- | --- |\n");
        for m in &methods {
            let of: Vec<&Cell> = self.cells.iter().filter(|c| c.method == *m).collect();
            let n = of.len() as f64;
            let mut pmd = ErrorSummary::default();
            for c in &of {
                if let Some(p) = &c.pmd {
                    pmd.merge(p);
                }
            }
            let _ = writeln!(
                r,
                "| {m} | {} | {:.2} | {:.2} | {:.1} % | {} |",
                of.len(),
                of.iter().map(|c| c.fid).sum::<f64>() / n,
                of.iter().map(|c| c.kid.mean).sum::<f64>() / n * 1e2,
                of.iter().map(|c| c.accuracy).sum::<f64>() / n * 100.0,
                if pmd.count > 0 {
                    format!("{:.4} ({} poses)", pmd.pmd * 1e3, pmd.count)
                } else {
                    "–".into()
                }
            );
        }
        r.push_str("\nPer pair:\n\n| source → target | method | images | FID | KID ×10⁻² | accuracy | PMD ×10⁻³ |\n| --- | --- | --- | --- | --- | --- | --- |\n");
        for c in &self.cells {
            let _ = writeln!(
                r,
                "| {} → {} | {} | {} | {:.2} | {:.2} ± {:.2} | {:.1} % | {} |",
                c.source,
                c.target,
                c.method,
                c.images,
                c.fid,
                c.kid.mean * 1e2,
                c.kid.std * 1e2,
                c.accuracy * 100.0,
                c.pmd
                    .as_ref()
                    .map_or("–".into(), |p| format!("{:.4}", p.pmd * 1e3))
            );
        }
        let t = &self.timings;
        let _ = writeln!(
            r,
            "\nTimes: ground-truth renders {:.0} s, their features {:.0} s ({:.0} s per 1000 \
             renders), classifier training {:.0} s, pose-model training {:.0} s, transfers with \
             renders and metrics {:.0} s, in all {:.0} s.",
            t.ground_truth_renders_s,
            t.ground_truth_features_s,
            t.features_per_1000_renders_s,
            t.classifier_training_s,
            t.pose_model_training_s,
            t.transfers_and_metrics_s,
            t.total_s
        );
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spaced_poses_cover_the_set_evenly() {
        assert_eq!(spaced(5, 24), vec![0, 1, 2, 3, 4]);
        assert_eq!(spaced(58, 4), vec![0, 14, 29, 43]);
        assert_eq!(spaced(120, 24).len(), 24);
    }

    #[test]
    fn pose_wise_references_only_for_deformation_transfer_pairs() {
        assert!(pose_wise("horse", "elephant") && pose_wise("lion", "cat"));
        assert!(!pose_wise("horse", "cat") && !pose_wise("wolf", "cow"));
    }

    #[test]
    fn every_fourth_variation_is_held_out() {
        let held: Vec<usize> = (0..9).filter(|&i| held_out(i)).collect();
        assert_eq!(held, vec![3, 7]);
    }
}
