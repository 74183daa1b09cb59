//! `npr refine`: fits the per-identity refinement α of a model for target templates.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use npr_data::{PoseFileOptions, open_poses, open_template};
use npr_pipeline::{PoseModel, Resume, TargetTemplate};
use npr_refine::FitOptions;

use crate::transfer::model_folder;

/// Options of `npr refine`.
#[derive(Args, Debug)]
pub struct RefineArgs {
    /// A model folder written by `npr train` (its `model/` subfolder, or the
    /// training output folder that contains it). α is stored in its `refined/<target>/`.
    #[arg(long, short)]
    model: PathBuf,
    /// Target templates (OBJ, glTF/GLB in their rest pose, or a .poseset(.gz)'s template).
    /// Repeatable.
    #[arg(long, short, required = true)]
    target: Vec<PathBuf>,
    /// The source identity's training poses, whose latents α is fitted on: a .poseset(.gz)
    /// cache, a folder of OBJ files (with `template.obj`) or a glTF/GLB with animation clips.
    #[arg(long, short)]
    poses: PathBuf,
    /// Optimizer steps (default: 200).
    #[arg(long)]
    steps: Option<u64>,
    /// Adam's learning rate (default: 1e-3).
    #[arg(long)]
    lr: Option<f64>,
    /// Latents per step (default: 2).
    #[arg(long)]
    batch: Option<usize>,
    /// λ_reg, the weight of the latent regularizer (default: 5e-4; the paper prints 5e-2 for
    /// summed terms where ours are means, see docs/results.md).
    #[arg(long)]
    reg: Option<f64>,
    /// λ_thick, the weight of the thickness term: it keeps the two sheets of the target's thin
    /// parts (an ear, a flap) from passing through each other (not in the paper). Default: 1 for
    /// models sampling their keypoints at rest (the default configuration), 0 (the paper's
    /// loss) for posed sampling, where it collapsed the shape.
    #[arg(long)]
    thick: Option<f64>,
    /// Seed of α's initialization and of the batches.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Start over instead of resuming an interrupted fit.
    #[arg(long)]
    fresh: bool,
    /// Steps between checkpoints of the fit (default: 25); a killed fit resumes from the last.
    #[arg(long)]
    checkpoint_every: Option<u64>,
    /// Where the networks run.
    #[command(flatten)]
    device: crate::device::DeviceArg,
}

/// Fits and stores α for every target.
pub fn run(args: &RefineArgs) -> Result<()> {
    let device = args.device.open()?;
    let model_dir = model_folder(&args.model)?;
    let model = PoseModel::load(&model_dir, &device)
        .with_context(|| format!("loading the model in {}", model_dir.display()))?;
    let poses = open_poses(&args.poses, &PoseFileOptions::default())
        .with_context(|| format!("reading the training poses {}", args.poses.display()))?;
    let defaults = FitOptions::for_nets(model.nets().config());
    let mut options = FitOptions {
        steps: args.steps.unwrap_or(defaults.steps),
        lr: args.lr.unwrap_or(defaults.lr),
        batch: args.batch.unwrap_or(defaults.batch),
        seed: args.seed,
        ..defaults
    };
    if let Some(reg) = args.reg {
        options.loss.reg = reg;
    }
    if let Some(thick) = args.thick {
        options.loss.thick = thick;
    }
    println!(
        "model {} ({} variant), {} training poses, {} steps of batch {} at lr {:e}",
        model_dir.display(),
        model.variant(),
        poses.len(),
        options.steps,
        options.batch,
        options.lr
    );
    for path in &args.target {
        let template = open_template(path)
            .with_context(|| format!("reading target template {}", path.display()))?;
        let target = TargetTemplate::new(&template, model.variant())
            .with_context(|| format!("preparing target {}", path.display()))?;
        let bar = ProgressBar::new(options.steps);
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps ({per_sec}, eta {eta}) {msg}",
            )
            .expect("valid template"),
        );
        let t = Instant::now();
        let fitted = model
            .fit_refinement(
                &model_dir,
                poses.poses(),
                &target,
                options,
                Resume::REFINEMENT
                    .fresh(args.fresh)
                    .every(args.checkpoint_every),
                |p| {
                    bar.set_position(p.step);
                    bar.set_message(format!(
                        "lap {:.3e} edge {:.3e} reg {:.3e} thick {:.3e}",
                        p.terms.lap, p.terms.edge, p.terms.reg, p.terms.thick
                    ));
                },
            )
            .with_context(|| format!("refining for {}", path.display()))?;
        bar.finish_and_clear();
        let (first, last) = (fitted.log.first(), fitted.log.last());
        if let (Some(first), Some(last)) = (first, last) {
            println!(
                "target {}: {} vertices, loss {:.4e} -> {:.4e} (lap {:.3e} -> {:.3e}, edge {:.3e} -> {:.3e}) in {:.1} s{} -> {}",
                path.display(),
                target.prepared().mesh().vertex_count(),
                first.terms.total,
                last.terms.total,
                first.terms.lap,
                last.terms.lap,
                first.terms.edge,
                last.terms.edge,
                t.elapsed().as_secs_f64(),
                if fitted.resumed_from > 0 {
                    format!(" (resumed at step {})", fitted.resumed_from)
                } else {
                    String::new()
                },
                PoseModel::refined_dir(&model_dir, target.name()).display()
            );
        }
    }
    Ok(())
}
