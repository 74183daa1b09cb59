//! `npr train-diffusion`: trains the cascaded diffusion model of a model's source identity on
//! its training poses.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use npr_data::{PoseFileOptions, open_poses};
use npr_diffusion::{DiffusionConfig, Prediction, Standardization, TrainOptions};
use npr_geom::TriMesh;
use npr_pipeline::{PoseModel, Resume};

use crate::transfer::model_folder;

/// Options of `npr train-diffusion`.
#[derive(Args, Debug)]
pub struct TrainDiffusionArgs {
    /// A model folder written by `npr train` (its `model/` subfolder, or the
    /// training output folder that contains it). The diffusion model goes to its `diffusion/`.
    #[arg(long, short)]
    model: PathBuf,
    /// The source identity's training poses, whose latents the model learns: a .poseset(.gz)
    /// cache, a folder of OBJ files (with `template.obj`) or a glTF/GLB with animation clips.
    /// Default: the embedded body's training poses (assets/body/train.poseset.gz, compiled in).
    #[arg(long, short)]
    poses: Option<PathBuf>,
    /// Sizes: `small` (width 64, 3 blocks; trains on a CPU) or `paper` (SALAD's width 512,
    /// 6 blocks, 4 heads).
    #[arg(long, default_value = "small")]
    config: String,
    /// What the latents are standardized by: `per-anchor` (each token's mean pose subtracted:
    /// the data is the pose alone; needs a model whose g samples at rest), `per-channel` (one
    /// mean per channel: the data is the whole keypoint cloud, template and pose), or `auto`:
    /// per-anchor when the model samples at rest (the embedded default does), else per-channel.
    #[arg(long, default_value = "auto")]
    standardization: String,
    /// What the denoisers predict: `velocity` (v = √ᾱ ε − √(1 − ᾱ) x₀, well conditioned at
    /// every noise level) or `noise` (ε, the paper's Eq. 7–8; on the embedded body its DDPM
    /// samples fall apart, docs/results.md).
    #[arg(long, default_value = "velocity")]
    prediction: String,
    /// Optimizer steps (default: 3000).
    #[arg(long)]
    steps: Option<u64>,
    /// Latents per step (default: 16).
    #[arg(long)]
    batch: Option<usize>,
    /// Adam's learning rate at the start (default: the paper's 1e-3), decaying by a half cosine
    /// to 1e-5.
    #[arg(long)]
    lr: Option<f64>,
    /// Seed of the initialization, batches, timesteps and noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Start over instead of resuming an interrupted run.
    #[arg(long)]
    fresh: bool,
    /// Steps between checkpoints (default: 100); a killed run resumes from the last.
    #[arg(long)]
    checkpoint_every: Option<u64>,
    /// Where the networks run.
    #[command(flatten)]
    device: crate::device::DeviceArg,
}

/// Trains and stores the diffusion model.
pub fn run(args: &TrainDiffusionArgs) -> Result<()> {
    let device = args.device.open()?;
    let model_dir = model_folder(&args.model)?;
    let model = PoseModel::load(&model_dir, &device)
        .with_context(|| format!("loading the model in {}", model_dir.display()))?;
    let poses = match &args.poses {
        Some(path) => open_poses(path, &PoseFileOptions::default())
            .with_context(|| format!("reading the training poses {}", path.display()))?,
        None => npr_data::embedded::default_body()?.train().clone(),
    };
    let mut config = match args.config.as_str() {
        "small" => DiffusionConfig::small(),
        "paper" => DiffusionConfig::paper(),
        other => anyhow::bail!("--config {other}: use small or paper"),
    };
    config.standardization = match args.standardization.as_str() {
        "auto" => Standardization::suited(model.samples_at_rest()),
        name => Standardization::from_name(name).with_context(|| {
            format!("--standardization {name}: use auto, per-anchor or per-channel")
        })?,
    };
    config.prediction = Prediction::from_name(&args.prediction)
        .with_context(|| format!("--prediction {}: use noise or velocity", args.prediction))?;
    let defaults = TrainOptions::small();
    let options = TrainOptions {
        config,
        steps: args.steps.unwrap_or(defaults.steps),
        batch: args.batch.unwrap_or(defaults.batch),
        lr: args.lr.unwrap_or(defaults.lr),
        seed: args.seed,
        ..defaults
    };
    println!(
        "model {} ({} variant), {} training poses from {}, {} steps of batch {} at lr {:e}, \
         latents standardized {}, predicting {}",
        model_dir.display(),
        model.variant(),
        poses.len(),
        args.poses
            .as_ref()
            .map_or("the embedded body".into(), |p| p.display().to_string()),
        options.steps,
        options.batch,
        options.lr,
        options.config.standardization.name(),
        options.config.prediction.name()
    );
    train(
        &model,
        &model_dir,
        poses.poses(),
        options,
        Resume::DIFFUSION
            .fresh(args.fresh)
            .every(args.checkpoint_every),
    )
}

/// Trains `model`'s diffusion model on `poses` (stored in `model_dir/diffusion/`) with a
/// progress bar, then prints the time and the mean losses of the first and last 100 steps.
pub fn train(
    model: &PoseModel,
    model_dir: &Path,
    poses: &[TriMesh],
    options: TrainOptions,
    resume: Resume,
) -> Result<()> {
    if poses.len() < npr_diffusion::FEW_LATENTS {
        eprintln!(
            "warning: {} training poses; below {} a diffusion model learns little more than the \
             poses themselves and its samples can fall between them (collapsed or torn shapes); \
             give it more poses of the identity if you have them",
            poses.len(),
            npr_diffusion::FEW_LATENTS
        );
    }
    let t = Instant::now();
    let bar = ProgressBar::new(options.steps);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps ({per_sec}, eta {eta}) {msg}",
        )
        .expect("valid template"),
    );
    let trained = model
        .train_diffusion(model_dir, poses, options, resume, |l| {
            bar.set_position(l.step);
            bar.set_message(format!(
                "keypoints {:.4} features {:.4}",
                l.keypoints, l.features
            ));
        })
        .context("training the diffusion model")?;
    bar.finish_and_clear();
    let window = |from: usize, to: usize| {
        let lines = &trained.log[from.min(to)..to];
        let n = lines.len().max(1) as f32;
        (
            lines.iter().map(|l| l.keypoints).sum::<f32>() / n,
            lines.iter().map(|l| l.features).sum::<f32>() / n,
        )
    };
    let n = trained.log.len();
    let (first, last) = (window(0, n.min(100)), window(n.saturating_sub(100), n));
    println!(
        "done in {:.0} s{}: mean loss of the first / last 100 steps: keypoints {:.4} -> {:.4}, \
         features {:.4} -> {:.4}; model in {}",
        t.elapsed().as_secs_f64(),
        if trained.resumed_from > 0 {
            format!(" (resumed at step {})", trained.resumed_from)
        } else {
            String::new()
        },
        first.0,
        last.0,
        first.1,
        last.1,
        PoseModel::diffusion_dir(model_dir).display()
    );
    Ok(())
}
