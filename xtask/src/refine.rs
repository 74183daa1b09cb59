//! The refinement α (npr-refine, paper Sec. 3.4) in the evaluation drivers: options shared by
//! `eval-body` and `eval-animals`, and fitting α once per target (reused when the model folder
//! already holds one fitted with the same options).

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use candle_core::Device;
use clap::Args;
use npr_geom::TriMesh;
use npr_pipeline::{PipelineError, PoseModel, TargetTemplate};
use npr_refine::{FitOptions, RefineError, Refinement};

/// How the drivers fit α (defaults: [`FitOptions::for_nets`], the paper's loss weights).
#[derive(Args, Debug, Clone)]
pub struct RefineArgs {
    /// Steps of each target's α fit; 0: no refined rows.
    #[arg(long, default_value_t = 200)]
    pub refine_steps: u64,
    /// Adam's learning rate of the α fits (default: 1e-4).
    #[arg(long)]
    pub refine_lr: Option<f64>,
    /// λ_lap, λ_edge and λ_reg of the α fits, comma-separated (default: the paper's 1,1,5e-2).
    #[arg(long, value_parser = parse_weights)]
    pub refine_weights: Option<[f64; 3]>,
}

fn parse_weights(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{s}: {e}; expected three numbers like 1,1,5e-2"))?;
    parts
        .try_into()
        .map_err(|_| format!("{s}: expected three weights λ_lap,λ_edge,λ_reg like 1,1,5e-2"))
}

impl RefineArgs {
    /// The fit for a model of these networks, or `None` when refinement is off.
    pub fn fit_options(&self, model: &PoseModel) -> Option<FitOptions> {
        if self.refine_steps == 0 {
            return None;
        }
        let mut options = FitOptions::for_nets(model.nets().config());
        options.steps = self.refine_steps;
        if let Some(lr) = self.refine_lr {
            options.lr = lr;
        }
        if let Some([lap, edge, reg]) = self.refine_weights {
            options.loss.lap = lap;
            options.loss.edge = edge;
            options.loss.reg = reg;
        }
        Some(options)
    }
}

/// `options` as the drivers' reports state them: steps, batch, learning rate, loss weights.
pub fn describe(options: &FitOptions) -> String {
    format!(
        "{} steps of batch {} at lr {:e}, λ_lap {} λ_edge {} λ_reg {}",
        options.steps,
        options.batch,
        options.lr,
        options.loss.lap,
        options.loss.edge,
        options.loss.reg
    )
}

/// α for `target`: the one stored in `model_dir` when it was fitted with `options` (and not
/// `fresh`), otherwise a fit on the latents of `poses` (stored there), resuming an interrupted
/// fit with the same options unless `fresh`. Returns α and the seconds the fit took (`None`
/// when reused).
pub fn fit_or_reuse(
    model: &PoseModel,
    model_dir: &Path,
    poses: &[TriMesh],
    target: &TargetTemplate,
    options: FitOptions,
    fresh: bool,
    quiet: bool,
) -> Result<(Refinement, Option<f64>)> {
    if !fresh
        && let Some(stored) = PoseModel::load_refinement(model_dir, target, &Device::Cpu)?
        && PoseModel::refinement_options(model_dir, target.name())? == options
    {
        return Ok((stored, None));
    }
    let t = Instant::now();
    let bar = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(options.steps)
    };
    let fit = |fresh| {
        let resume = npr_pipeline::Resume::REFINEMENT.fresh(fresh);
        model.fit_refinement(model_dir, poses, target, options, resume, |p| {
            bar.set_position(p.step)
        })
    };
    let fitted = match fit(fresh) {
        // A checkpoint of a fit with other options (an earlier run of another sweep point).
        Err(PipelineError::Refine(RefineError::ResumeMismatch { field, .. })) => {
            println!(
                "α for {}: the interrupted fit there had other {field}; starting over",
                target.name()
            );
            fit(true)
        }
        other => other,
    }
    .with_context(|| format!("fitting α for {}", target.name()))?;
    bar.finish_and_clear();
    let seconds = t.elapsed().as_secs_f64();
    if let (Some(first), Some(last)) = (fitted.log.first(), fitted.log.last()) {
        println!(
            "α for {}: {} steps in {seconds:.0} s, lap {:.3e} -> {:.3e}, edge {:.3e} -> {:.3e}, reg -> {:.3e}",
            target.name(),
            options.steps,
            first.terms.lap,
            last.terms.lap,
            first.terms.edge,
            last.terms.edge,
            last.terms.reg
        );
    }
    Ok((fitted.refinement, Some(seconds)))
}
