//! The generation protocol (docs/results.md, "Pose generation"; paper Sec. 4.5): poses sampled
//! from a model's diffusion model, scored against held-out real poses with the set-to-set
//! metrics of 3D shape generation (COV, MMD, 1-NNA; PMD as the distance) and the edge
//! distortion, on the source template and on every target of the transfer set.
//!
//! Rows per template: the generated poses; the floor (latents drawn from a diagonal Gaussian
//! fitted to the training latents, decoded the same way); on the source, the ceiling (the
//! identity's real training poses); the held-out references against themselves.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use candle_core::{Device, Tensor};
use npr_data::TransferSet;
use npr_diffusion::{LatentDiffusion, SampleOptions};
use npr_eval::{SelfIntersectionCounter, SetScores, edge_distortion, set_scores};
use npr_geom::TriMesh;
use npr_nets::PoseLatent;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::{PictureRow, colors};
use crate::{EvalSet, PipelineError, PoseModel, Result};

/// What the generation protocol runs.
#[derive(Clone, Debug, PartialEq)]
pub struct GenerationProtocol {
    /// Poses generated (and drawn from the Gaussian floor).
    pub count: usize,
    /// The sampler and its seed (the floor's Gaussian draws with the same seed).
    pub sample: SampleOptions,
}

/// Median RMS distance of latents to the nearest training latent, in per-element training
/// standard deviations: how far generated poses are from copies of the training poses.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Memorization {
    /// The generated latents.
    pub generated: f64,
    /// The Gaussian floor's latents.
    pub floor: f64,
    /// The held-out real poses' latents.
    pub held_out: f64,
    /// The training latents, each against the others (leave one out).
    pub training: f64,
}

/// One row of the generation table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GenerationRow {
    /// The template the poses are on.
    pub target: String,
    /// What the poses are (`generated`, `Gaussian floor`, ...).
    pub poses: String,
    /// COV, MMD, 1-NNA against the template's held-out references.
    pub scores: SetScores,
    /// Mean relative edge-length change against the template at rest.
    pub edge_distortion: f64,
    /// Share of the meshes with at least one pair of crossing faces that does not cross in the
    /// template at rest ([`npr_eval::new_self_intersections`]: a limb through the body).
    pub self_intersecting: f64,
    /// Such face pairs per mesh, on average.
    pub crossing_pairs: f64,
}

/// The generation protocol's outcome.
#[derive(Debug)]
pub struct GenerationReport {
    /// Poses generated.
    pub count: usize,
    /// The sampler's seconds.
    pub sample_seconds: f64,
    /// Held-out reference poses per template.
    pub references: usize,
    /// Training poses of the source.
    pub training_poses: usize,
    /// How close the latents are to the training latents.
    pub memorization: Memorization,
    /// The table's rows, the source's first.
    pub rows: Vec<GenerationRow>,
    /// The first 16 generated poses on the source and 8 on each target, 8 per row.
    pub picture: Vec<PictureRow>,
}

/// Runs `protocol` with the model in `model_dir` (its training latents cached there) and its
/// diffusion model on `set`: generated from `set`'s training poses' distribution, scored
/// against `set`'s held-out poses.
pub fn generation_protocol(
    model: &PoseModel,
    model_dir: &Path,
    diffusion: &LatentDiffusion,
    set: &TransferSet,
    protocol: &GenerationProtocol,
) -> Result<GenerationReport> {
    let held_out = set
        .held_out()?
        .ok_or_else(|| PipelineError::InvalidArgument {
            name: "transfer set",
            message: format!(
                "{} has no held-out poses to score generated poses against",
                set.name()
            ),
        })?;
    if set.train().is_empty() || protocol.count == 0 {
        return Err(PipelineError::InvalidArgument {
            name: "generation",
            message: format!(
                "{} training poses of {} and {} poses to generate; both must be at least 1",
                set.train().len(),
                set.name(),
                protocol.count
            ),
        });
    }
    let training = model.training_latents(model_dir, set.train().poses())?;
    let eval = EvalSet::new(model, &held_out, None)?;
    let t = Instant::now();
    let generated = model.generate(diffusion, protocol.count, &protocol.sample, |_| {})?;
    let sample_seconds = t.elapsed().as_secs_f64();
    let training_rows: Vec<Vec<f32>> = training.iter().map(flat).collect::<Result<_>>()?;
    let (mean, spread) = element_mean_std(&training_rows);
    let floor = gaussian_floor(
        &training,
        &mean,
        &spread,
        protocol.count,
        protocol.sample.seed,
        model,
    )?;
    // The distances' unit: the training spread, kept off zero for elements that never vary.
    let std: Vec<f32> = spread.iter().map(|s| s.max(1e-6)).collect();
    let held_out_rows: Vec<Vec<f32>> = eval
        .source_poses()
        .iter()
        .map(|p| flat(&model.extract_prepared(p)?))
        .collect::<Result<_>>()?;
    let rows_of = |l: &[PoseLatent]| l.iter().map(flat).collect::<Result<Vec<_>>>();
    let memorization = Memorization {
        generated: nearest_training_distance(&rows_of(&generated)?, &training_rows, &std, false),
        floor: nearest_training_distance(&rows_of(&floor)?, &training_rows, &std, false),
        held_out: nearest_training_distance(&held_out_rows, &training_rows, &std, false),
        training: nearest_training_distance(&training_rows, &training_rows, &std, true),
    };

    let source = model.source();
    let train_prepared: Vec<TriMesh> = set
        .train()
        .poses()
        .iter()
        .map(|p| source.prepared().prepare_pose(p))
        .collect::<Result<_>>()?;
    let mut templates = vec![(
        source.clone(),
        eval.source_poses().to_vec(),
        Some(train_prepared),
    )];
    for t in eval.targets() {
        templates.push((t.target().clone(), t.references().to_vec(), None));
    }
    let mut rows = Vec::new();
    let mut picture = Vec::new();
    for (target, references, ceiling) in &templates {
        let decode = |latents: &[PoseLatent]| -> Result<Vec<TriMesh>> {
            latents.iter().map(|l| model.decode(l, target)).collect()
        };
        let rest = target.prepared().mesh();
        let counter = SelfIntersectionCounter::new(rest);
        let mut sets = vec![
            ("generated", decode(&generated)?),
            ("Gaussian floor", decode(&floor)?),
        ];
        if let Some(c) = ceiling {
            sets.push(("training poses (ceiling)", c.clone()));
        }
        sets.push(("held-out references", references.clone()));
        for (what, meshes) in &sets {
            let crossings: Vec<usize> = meshes
                .iter()
                .map(|m| Ok(counter.count(m)?.pairs))
                .collect::<Result<_>>()?;
            let n = meshes.len().max(1) as f64;
            rows.push(GenerationRow {
                target: target.name().to_owned(),
                poses: (*what).to_owned(),
                scores: set_scores(meshes, references)?,
                edge_distortion: edge_distortion(meshes, rest),
                self_intersecting: crossings.iter().filter(|&&c| c > 0).count() as f64 / n,
                crossing_pairs: crossings.iter().sum::<usize>() as f64 / n,
            });
        }
        let shown = if ceiling.is_some() { 16 } else { 8 };
        let generated_meshes = &sets[0].1;
        for chunk in generated_meshes[..shown.min(generated_meshes.len())].chunks(8) {
            picture.push(
                chunk
                    .iter()
                    .enumerate()
                    .map(|(i, m)| (m.clone(), format!("{} {i}", target.name()), colors::RESULT))
                    .collect(),
            );
        }
    }
    Ok(GenerationReport {
        count: protocol.count,
        sample_seconds,
        references: eval.source_poses().len(),
        training_poses: set.train().len(),
        memorization,
        rows,
        picture,
    })
}

impl GenerationReport {
    /// The memorization line and the markdown table of COV, MMD, 1-NNA, edge distortion and
    /// self-intersections.
    pub fn table(&self) -> String {
        let m = &self.memorization;
        let mut s = format!(
            "memorization: median RMS distance to the nearest training latent (training standard \
             deviations): generated {:.3}, Gaussian floor {:.3}, held-out real poses {:.3}, \
             training poses (leave-one-out) {:.3}\n\n",
            m.generated, m.floor, m.held_out, m.training
        );
        s.push_str(
            "| target | poses | COV (%) | MMD (PMD ×10⁻³) | 1-NNA (%) | edge distortion (%) | \
             self-intersecting meshes (%) | new crossing face pairs per mesh |\n\
             | --- | --- | --- | --- | --- | --- | --- | --- |\n",
        );
        for r in &self.rows {
            let _ = writeln!(
                s,
                "| {} | {} | {:.1} | {:.3} | {:.1} | {:.2} | {:.1} | {:.1} |",
                r.target,
                r.poses,
                r.scores.coverage * 100.0,
                r.scores.mmd * 1e3,
                r.scores.nna * 100.0,
                r.edge_distortion * 100.0,
                r.self_intersecting * 100.0,
                r.crossing_pairs
            );
        }
        s
    }
}

/// Keypoints and features of a latent as one flat row.
fn flat(l: &PoseLatent) -> Result<Vec<f32>> {
    let row = Tensor::cat(&[l.keypoints(), l.features()], 1)?;
    Ok(row.flatten_all()?.to_vec1::<f32>()?)
}

/// Per element: the mean and the (population) standard deviation over `rows`.
fn element_mean_std(rows: &[Vec<f32>]) -> (Vec<f32>, Vec<f32>) {
    let n = rows.len() as f32;
    let mean: Vec<f32> = (0..rows[0].len())
        .map(|i| rows.iter().map(|r| r[i]).sum::<f32>() / n)
        .collect();
    let std = (0..rows[0].len())
        .map(|i| (rows.iter().map(|r| (r[i] - mean[i]).powi(2)).sum::<f32>() / n).sqrt())
        .collect();
    (mean, std)
}

/// Median over `latents` of the RMS distance (in per-element training standard deviations) to
/// the nearest training latent, skipping an exact copy of itself when `leave_one_out`.
fn nearest_training_distance(
    latents: &[Vec<f32>],
    training: &[Vec<f32>],
    std: &[f32],
    leave_one_out: bool,
) -> f64 {
    let mut d: Vec<f64> = latents
        .iter()
        .map(|l| {
            training
                .iter()
                .map(|t| {
                    let s: f64 = l
                        .iter()
                        .zip(t)
                        .zip(std)
                        .map(|((a, b), s)| f64::from((a - b) / s).powi(2))
                        .sum();
                    (s / l.len() as f64).sqrt()
                })
                .filter(|d| !(leave_one_out && *d == 0.0))
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
}

/// Latents from the diagonal Gaussian `mean`, `std` fitted to the `training` latents (every
/// keypoint coordinate and feature, flattened as [`flat`] does), with their anchors.
fn gaussian_floor(
    training: &[PoseLatent],
    mean: &[f32],
    std: &[f32],
    count: usize,
    seed: u64,
    model: &PoseModel,
) -> Result<Vec<PoseLatent>> {
    let (k, d) = training[0].features().dims2()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let v: Vec<f32> = mean
                .iter()
                .zip(std)
                .map(|(m, s)| {
                    let z: f32 = StandardNormal.sample(&mut rng);
                    m + s * z
                })
                .collect();
            let t = Tensor::from_vec(v, (k, 3 + d), &Device::Cpu)?;
            let latent = PoseLatent::from_keypoints(
                t.narrow(1, 0, 3)?.contiguous()?,
                t.narrow(1, 3, d)?.contiguous()?,
                model.nets().extractor(),
            )?;
            Ok(latent.with_anchors_of(training[0].separate_anchors())?)
        })
        .collect()
}
