//! `cargo xtask eval-images`: the paper's image metrics (Tables 1–2 layout) on the animal set of
//! the shared data: FID, KID and ResNet-18 identity accuracy of renders of the poses of each
//! source identity transferred onto every other identity, against renders of that identity's
//! ground-truth variations, all rendered under [`EvalProtocol::v1`]; PMD where the target has
//! pose-wise references (horse ↔ elephant, cat ↔ lion). Rows: no transfer (the target's template
//! at rest), the vertex variant, the Jacobian variant; floors and ceilings: the ground truth
//! against itself split in two (FID/KID) and the classifier's accuracy on held-out poses.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use candle_core::Device;
use clap::Args;
use npr_data::animals::{ANIMAL_NAMES, AnimalIdentity, animal_set};
use npr_data::{DataPaths, EvalPoses, PoseSet, TransferSet};
use npr_eval::{
    ErrorSummary, FeatureStats, Features, Kid, KidOptions, VertexErrors, fid, frechet_distance, kid,
};
use npr_nets::SamplingFrame;
use npr_pipeline::{PoseModel, RunOptions, TargetTemplate, Trainer, Variant};
use npr_render::{EvalProtocol, IdentityFrame, Image, Orientation, write_png};
use npr_vision::classifier::{LabelledImages, Progress, TrainOptions, TrainingData};
use npr_vision::{Classifier, InceptionV3, ResNet18Config, train_classifier};
use serde::Serialize;

use crate::workspace_root;

/// Options of `cargo xtask eval-images`.
#[derive(Args, Debug)]
pub struct EvalImagesArgs {
    /// Identities of the set (repeatable; default: all nine of the animal set).
    #[arg(long = "identity")]
    identities: Vec<String>,
    /// Source identities whose poses are transferred onto every other identity (repeatable;
    /// default: horse, cat, wolf).
    #[arg(long = "source")]
    sources: Vec<String>,
    /// Training steps of each source's pose models (small configuration).
    #[arg(long, default_value_t = 400)]
    steps: u64,
    /// Where g samples its keypoints (`posed`, the paper's and the better one across species,
    /// or `rest`).
    #[arg(long, default_value = "posed")]
    sampling: SamplingFrame,
    /// Frames sampled from each clip of the glTF characters.
    #[arg(long, default_value_t = 40)]
    frames_per_clip: usize,
    /// Source poses transferred per (source, target) pair, evenly spaced over the source's
    /// variations (all of them when it has fewer).
    #[arg(long, default_value_t = 24)]
    poses_per_source: usize,
    /// Epochs of the identity classifier's training.
    #[arg(long, default_value_t = 8)]
    classifier_epochs: usize,
    /// Seed of the trainings and of KID's subsets.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The Inception weights (default: target/inception/, written by `cargo xtask
    /// fetch-inception`).
    #[arg(long)]
    inception: Option<PathBuf>,
    /// Output folder (default target/eval-images).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Retrain the pose models and the classifier instead of reusing finished ones.
    #[arg(long)]
    fresh: bool,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
}

/// Poses `i` with `i % 4 == 3` are the held-out quarter of every identity: the classifier's
/// validation poses and the pose models' watched poses.
fn held_out(i: usize) -> bool {
    i % 4 == 3
}

/// One identity's ground truth under the protocol.
struct GroundTruth {
    name: String,
    frame: IdentityFrame,
    /// Four images per variation, variation-major.
    images: Vec<Image>,
    features: Features,
    /// Mean and covariance of `features`, which every cell onto this identity compares with.
    stats: FeatureStats,
    /// The template at rest: the no-transfer row.
    template_features: Features,
    template_images: Vec<Image>,
}

/// One cell of the table: a method's transfers from one source onto one target.
#[derive(Serialize, Clone)]
struct Cell {
    source: String,
    target: String,
    method: String,
    images: usize,
    fid: f64,
    kid: Kid,
    accuracy: f64,
    /// PMD ×1 (normalized target frame) where the target has pose-wise references.
    pmd: Option<ErrorSummary>,
}

/// A floor/ceiling line of one identity.
#[derive(Serialize)]
struct IdentityBounds {
    name: String,
    variations: usize,
    source: String,
    /// FID and KID between the renders of its even and its odd variations.
    split_fid: f64,
    split_kid: Kid,
    /// The classifier's accuracy on renders of its held-out variations.
    held_out_accuracy: f64,
}

#[derive(Serialize)]
struct Timings {
    ground_truth_renders_s: f64,
    ground_truth_features_s: f64,
    features_per_1000_renders_s: f64,
    classifier_training_s: f64,
    pose_model_training_s: f64,
    transfers_and_metrics_s: f64,
    total_s: f64,
}

pub fn eval_images(args: &EvalImagesArgs) -> Result<()> {
    let start = Instant::now();
    let paths = DataPaths::beside(&crate::workspace_root());
    if !paths.shared_available() {
        bail!(
            "{}: the shared data folder is not there; eval-images needs its meshes (set \
             NPR_SHARED_DATA to its location)",
            paths.shared.display()
        );
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| workspace_root().join("target/eval-images"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let protocol = EvalProtocol::v1();
    std::fs::write(
        out.join("protocol.json"),
        serde_json::to_string_pretty(&protocol)?,
    )?;
    let sources: Vec<String> = if args.sources.is_empty() {
        ["horse", "cat", "wolf"].map(String::from).to_vec()
    } else {
        args.sources.clone()
    };
    let set = animal_set(&paths, &args.identities, args.frames_per_clip)?;
    if let Some(s) = sources
        .iter()
        .find(|s| !set.iter().any(|a| a.poses.name() == s.as_str()))
    {
        bail!(
            "--source {s}: not among the identities evaluated ({}); the set is {}",
            set.iter()
                .map(|a| a.poses.name())
                .collect::<Vec<_>>()
                .join(", "),
            ANIMAL_NAMES.join(", ")
        );
    }
    let inception_dir = args
        .inception
        .clone()
        .unwrap_or_else(|| workspace_root().join("target/inception"));
    let inception = InceptionV3::load(
        &npr_vision::inception::weights::safetensors_path(&inception_dir),
        &Device::Cpu,
    )?;

    // Ground truth: renders, features, the template at rest.
    let t = Instant::now();
    let mut truth = Vec::new();
    for identity in &set {
        let frame = protocol.frame(identity.poses.template(), Orientation::Y_UP)?;
        let mut images = Vec::new();
        for pose in identity.poses.poses() {
            images.extend(protocol.render(pose, &frame)?);
        }
        let template_images = protocol.render(identity.poses.template(), &frame)?;
        truth.push((identity, frame, images, template_images));
    }
    let render_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let mut ground_truth = Vec::new();
    let mut ground_truth_renders = 0;
    for (identity, frame, images, template_images) in truth {
        let name = identity.poses.name().to_owned();
        let features = Features::from_rows(&name, &inception.features(&images)?)?;
        let template_features = Features::from_rows(
            format!("{name} template"),
            &inception.features(&template_images)?,
        )?;
        ground_truth_renders += images.len() + template_images.len();
        ground_truth.push(GroundTruth {
            name,
            frame,
            images,
            stats: FeatureStats::of(&features)?,
            features,
            template_features,
            template_images,
        });
    }
    let feature_seconds = t.elapsed().as_secs_f64();
    println!(
        "ground truth: {ground_truth_renders} renders in {render_seconds:.0} s, features in \
         {feature_seconds:.0} s"
    );
    write_png(
        out.join("ground-truth.png"),
        &contact_sheet(
            &ground_truth
                .iter()
                .map(|g| g.images[..protocol.views.len()].iter().collect())
                .collect::<Vec<_>>(),
        )?,
    )?;

    // The identity classifier, trained on the ground truth's training variations.
    let t = Instant::now();
    let views = protocol.views.len();
    let (mut train, mut validation) = ((Vec::new(), Vec::new()), (Vec::new(), Vec::new()));
    for (label, g) in ground_truth.iter().enumerate() {
        for (k, image) in g.images.iter().enumerate() {
            let split = if held_out(k / views) {
                &mut validation
            } else {
                &mut train
            };
            split.0.push(image.clone());
            split.1.push(label);
        }
    }
    let classes: Vec<String> = ground_truth.iter().map(|g| g.name.clone()).collect();
    let classifier = classifier(
        &out,
        &TrainingData {
            train: LabelledImages {
                images: &train.0,
                labels: &train.1,
            },
            validation: LabelledImages {
                images: &validation.0,
                labels: &validation.1,
            },
            class_names: &classes,
        },
        &TrainOptions {
            epochs: args.classifier_epochs,
            seed: args.seed,
            ..TrainOptions::default()
        },
        &protocol,
        args.fresh,
    )?;
    let classifier_seconds = t.elapsed().as_secs_f64();
    let validation_accuracy = classifier.info().validation_accuracy.unwrap_or(f64::NAN);
    println!(
        "classifier: {} training and {} validation renders, validation accuracy {:.2} %, {classifier_seconds:.0} s",
        train.0.len(),
        validation.0.len(),
        100.0 * validation_accuracy
    );
    drop((train, validation));

    // Floors and ceilings.
    let kid_options = KidOptions {
        seed: args.seed,
        ..KidOptions::default()
    };
    let mut bounds = Vec::new();
    for (label, (g, identity)) in ground_truth.iter().zip(&set).enumerate() {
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
        let held: Vec<usize> = (0..g.images.len())
            .filter(|k| held_out(k / views))
            .collect();
        let held_images: Vec<Image> = held.iter().map(|&k| g.images[k].clone()).collect();
        bounds.push(IdentityBounds {
            name: g.name.clone(),
            variations: n,
            source: identity.source.clone(),
            split_fid: fid(&even, &odd)?,
            split_kid: kid(&even, &odd, &kid_options)?,
            held_out_accuracy: classifier
                .accuracy(&held_images, &vec![label; held_images.len()])?,
        });
    }

    // Transfers.
    let mut cells = Vec::new();
    let mut train_seconds = 0.0;
    let t_transfers = Instant::now();
    let mut sheets = Vec::new();
    for source in &sources {
        let s = set
            .iter()
            .position(|a| a.poses.name() == source.as_str())
            .expect("sources were checked against the set");
        let shown = spaced(set[s].poses.len(), args.poses_per_source);
        for (target_index, g) in ground_truth.iter().enumerate() {
            if target_index == s {
                continue;
            }
            // One template render per view and source pose, as many images as the transfers; the
            // classifier sees each view once (repeats do not change the share it gets right).
            let features = tile(&g.template_features, shown.len())?;
            cells.push(score(
                "no transfer",
                source,
                g,
                target_index,
                &g.template_images,
                &features,
                None,
                &classifier,
                &kid_options,
            )?);
        }
        for variant in [Variant::Vertex, Variant::Jacobian] {
            let t = Instant::now();
            let model = train_source(&set[s], variant, args, &out)?;
            train_seconds += t.elapsed().as_secs_f64();
            let latents = shown
                .iter()
                .map(|&i| model.extract(&set[s].poses.poses()[i]))
                .collect::<npr_pipeline::Result<Vec<_>>>()?;
            let mut sheet_rows = Vec::new();
            for (target_index, (g, target)) in ground_truth.iter().zip(&set).enumerate() {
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
                    images.extend(protocol.render(&posed, &g.frame)?);
                }
                let features = Features::from_rows(
                    format!("{source} → {}", g.name),
                    &inception.features(&images)?,
                )?;
                let method = variant.to_string();
                let cell = score(
                    &method,
                    source,
                    g,
                    target_index,
                    &images,
                    &features,
                    pmd,
                    &classifier,
                    &kid_options,
                )?;
                println!(
                    "{source} → {} ({method}): FID {:.2}, KID {:.2} ×10⁻², accuracy {:.1} %",
                    g.name,
                    cell.fid,
                    cell.kid.mean * 1e2,
                    cell.accuracy * 100.0
                );
                cells.push(cell);
                sheet_rows.push(images[..views].to_vec());
            }
            sheets.push((format!("{source}-{variant}"), sheet_rows));
        }
    }
    let transfer_seconds = t_transfers.elapsed().as_secs_f64() - train_seconds;
    for (name, rows) in &sheets {
        write_png(
            out.join(format!("transfers-{name}.png")),
            &contact_sheet(&rows.iter().map(|r| r.iter().collect()).collect::<Vec<_>>())?,
        )?;
    }
    let timings = Timings {
        ground_truth_renders_s: render_seconds,
        ground_truth_features_s: feature_seconds,
        features_per_1000_renders_s: feature_seconds / ground_truth_renders.max(1) as f64 * 1000.0,
        classifier_training_s: classifier_seconds,
        pose_model_training_s: train_seconds,
        transfers_and_metrics_s: transfer_seconds,
        total_s: start.elapsed().as_secs_f64(),
    };
    let report = report(
        &bounds,
        &cells,
        &timings,
        &protocol,
        args,
        &kid_options,
        validation_accuracy,
    );
    std::fs::write(out.join("report.md"), &report)?;
    std::fs::write(
        out.join("results.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "protocol": protocol,
            "bounds": bounds,
            "cells": cells,
            "timings": timings,
            "kid": kid_options,
        }))?,
    )?;
    println!("{report}\nreport: {}", out.join("report.md").display());
    Ok(())
}

/// `count` indices evenly spaced over `0..n` (all of them when `n ≤ count`).
fn spaced(n: usize, count: usize) -> Vec<usize> {
    if n <= count {
        return (0..n).collect();
    }
    (0..count).map(|k| k * n / count).collect()
}

/// `features` repeated `times` times (the no-transfer row: one template for every pose).
fn tile(features: &Features, times: usize) -> Result<Features> {
    let rows: Vec<usize> = (0..times).flat_map(|_| 0..features.len()).collect();
    Ok(features.select(features.name(), &rows)?)
}

/// Whether the target's variations are, pose for pose, the source's poses on the target (the
/// deformation-transfer references of Sumner & Popović).
fn pose_wise(source: &str, target: &str) -> bool {
    matches!(
        (source, target),
        ("horse", "elephant") | ("elephant", "horse") | ("cat", "lion") | ("lion", "cat")
    )
}

/// One cell: FID and KID of `features` against the target's ground truth, and the share of
/// `images` the classifier labels as the target.
#[allow(clippy::too_many_arguments)]
fn score(
    method: &str,
    source: &str,
    target: &GroundTruth,
    label: usize,
    images: &[Image],
    features: &Features,
    pmd: Option<ErrorSummary>,
    classifier: &Classifier,
    kid_options: &KidOptions,
) -> Result<Cell> {
    Ok(Cell {
        source: source.to_owned(),
        target: target.name.clone(),
        method: method.to_owned(),
        images: features.len(),
        fid: frechet_distance(&FeatureStats::of(features)?, &target.stats)?,
        kid: kid(features, &target.features, kid_options)?,
        accuracy: classifier.accuracy(images, &vec![label; images.len()])?,
        pmd,
    })
}

/// The identity classifier of `out/classifier`: reused when it was trained on these classes
/// under this protocol with these options (and not `fresh`), trained otherwise (resuming from
/// `out/classifier-checkpoint` when a run was interrupted).
fn classifier(
    out: &Path,
    data: &TrainingData<'_>,
    options: &TrainOptions,
    protocol: &EvalProtocol,
    fresh: bool,
) -> Result<Classifier> {
    let dir = out.join("classifier");
    let checkpoint = out.join("classifier-checkpoint");
    if fresh {
        for d in [&dir, &checkpoint] {
            if d.exists() {
                std::fs::remove_dir_all(d).with_context(|| format!("removing {}", d.display()))?;
            }
        }
    } else if dir.join("classifier.json").is_file() {
        let stored = Classifier::load(&dir)?;
        let trained: EvalProtocol = serde_json::from_value(stored.info().protocol.clone())
            .with_context(|| format!("{}: the render protocol it records", dir.display()))?;
        protocol.check_same(&trained, &dir.display().to_string())?;
        if stored.info().class_names == data.class_names && &stored.info().training == options {
            println!("classifier: reusing {}", dir.display());
            return Ok(stored);
        }
    }
    let config = ResNet18Config::new(data.class_names.len());
    let protocol = serde_json::to_value(protocol)?;
    let classifier = train_classifier(data, config, options, protocol, &checkpoint, |p| {
        if let Progress::Epoch(e) = p {
            println!(
                "classifier epoch {}: loss {:.4}, training accuracy {:.1} %, validation {}",
                e.epoch,
                e.loss,
                100.0 * e.train_accuracy,
                e.validation_accuracy
                    .map_or("–".into(), |a| format!("{:.1} %", 100.0 * a))
            );
        }
        std::ops::ControlFlow::Continue(())
    })?;
    classifier.save(&dir)?;
    Ok(classifier)
}

/// Trains (or reuses) one source identity's pose model of `variant` on its variations but the
/// held-out quarter, which it watches.
fn train_source(
    identity: &AnimalIdentity,
    variant: Variant,
    args: &EvalImagesArgs,
    out: &Path,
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
    let mut options = npr_pipeline::TrainOptions {
        steps: args.steps,
        seed: args.seed,
        ..npr_pipeline::TrainOptions::small(variant)
    };
    options.config.extractor.sampling = args.sampling;
    let dir = out.join("models").join(format!("{}-{variant}", set.name()));
    println!(
        "{}: training the {variant} model on {} poses ({} vertices), {} steps",
        set.name(),
        data.train().len(),
        set.vertex_count(),
        args.steps
    );
    let mut trainer = Trainer::new(&data, options, &dir, args.fresh, &Device::Cpu)?;
    let bar = npr_cli::train::TrainBar::new(&trainer, !args.quiet, false);
    let summary = trainer.run(
        &RunOptions {
            eval_every: 100,
            checkpoint_every: 100,
        },
        |event| bar.update(event),
    )?;
    bar.finish();
    Ok(PoseModel::load(&summary.model_dir, &Device::Cpu)?)
}

/// Rows of equally sized images side by side, 4 pixels apart, on white.
fn contact_sheet(rows: &[Vec<&Image>]) -> Result<Image> {
    let gap = 4;
    let (w, h) = rows
        .iter()
        .flatten()
        .next()
        .map(|i| (i.width(), i.height()))
        .context("no images to put on a contact sheet")?;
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

fn report(
    bounds: &[IdentityBounds],
    cells: &[Cell],
    timings: &Timings,
    protocol: &EvalProtocol,
    args: &EvalImagesArgs,
    kid_options: &KidOptions,
    validation_accuracy: f64,
) -> String {
    let mut r = String::new();
    let _ = writeln!(
        r,
        "Render protocol v{} ({}×{}, {} views); pose models: small configuration, {} steps, \
         sampling {:?}, seed {}; {} source poses per pair at most; KID: {} subsets of up to {}; \
         classifier: validation accuracy {:.2} % on held-out variations.\n",
        protocol.version,
        protocol.size,
        protocol.size,
        protocol.views.len(),
        args.steps,
        args.sampling,
        args.seed,
        args.poses_per_source,
        kid_options.subsets,
        kid_options.subset_size,
        100.0 * validation_accuracy
    );
    r.push_str("| identity | variations | GT even vs odd FID | KID ×10⁻² | classifier accuracy on held-out GT | source |\n| --- | --- | --- | --- | --- | --- |\n");
    for b in bounds {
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
    let methods: Vec<&str> = {
        let mut m: Vec<&str> = Vec::new();
        for c in cells {
            if !m.contains(&c.method.as_str()) {
                m.push(&c.method);
            }
        }
        m
    };
    r.push_str("\nAveraged over ordered (source, target) pairs:\n\n| method | pairs | FID | KID ×10⁻² | accuracy | PMD ×10⁻³ (pose-wise pairs) |\n| --- | --- | --- | --- | --- | --- |\n");
    for m in &methods {
        let of: Vec<&Cell> = cells.iter().filter(|c| c.method == *m).collect();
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
    for c in cells {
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
    let _ = writeln!(
        r,
        "\nTimes: ground-truth renders {:.0} s, their features {:.0} s ({:.0} s per 1000 renders), \
         classifier training {:.0} s, pose-model training {:.0} s, transfers with renders and \
         metrics {:.0} s, in all {:.0} s.",
        timings.ground_truth_renders_s,
        timings.ground_truth_features_s,
        timings.features_per_1000_renders_s,
        timings.classifier_training_s,
        timings.pose_model_training_s,
        timings.transfers_and_metrics_s,
        timings.total_s
    );
    r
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
