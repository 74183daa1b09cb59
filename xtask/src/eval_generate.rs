//! `cargo xtask eval-generate`: npr-pipeline's generation protocol
//! ([`npr_pipeline::protocol::generation_protocol`]: generated poses, the Gaussian floor and the
//! training-pose ceiling scored with COV, MMD and 1-NNA against held-out poses) on the embedded
//! body, with the model folder named on the command line; prints the table, writes the picture.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use candle_core::Device;
use clap::Args;
use npr_cli::pictures::write_rows;
use npr_diffusion::{SampleOptions, Sampler};
use npr_pipeline::PoseModel;
use npr_pipeline::protocol::{GenerationProtocol, generation_protocol};
use npr_render::View;

/// Options of `cargo xtask eval-generate`.
#[derive(Args, Debug)]
pub struct EvalGenerateArgs {
    /// A model folder trained on the embedded body, with a diffusion model
    /// (`npr train-diffusion --model M`).
    #[arg(long)]
    model: PathBuf,
    /// Poses generated (and drawn from the Gaussian floor).
    #[arg(long, default_value_t = 300)]
    count: usize,
    /// `ddpm` or `ddim`.
    #[arg(long, default_value = "ddim")]
    sampler: String,
    /// DDIM steps.
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// Seed of the sampler and of the floor's Gaussian.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder: `generated.png` (the first 16 poses on the source, 8 on each target).
    #[arg(long, default_value = "target/eval-generate")]
    out: PathBuf,
}

/// Runs the evaluation and prints its tables.
pub fn eval_generate(args: &EvalGenerateArgs) -> Result<()> {
    let sampler = match args.sampler.as_str() {
        "ddpm" => Sampler::Ddpm,
        "ddim" => Sampler::Ddim { steps: args.steps },
        other => bail!("--sampler {other}: use ddpm or ddim"),
    };
    let start = Instant::now();
    let model = PoseModel::load(&args.model, &Device::Cpu)
        .with_context(|| format!("loading {}", args.model.display()))?;
    let diffusion = model.load_diffusion(&args.model, &Device::Cpu)?;
    let body = npr_data::embedded::default_body()?;
    let protocol = GenerationProtocol {
        count: args.count,
        sample: SampleOptions {
            sampler,
            seed: args.seed,
            ..SampleOptions::default()
        },
    };
    let report = generation_protocol(&model, &args.model, &diffusion, &body, &protocol)?;
    println!(
        "{} poses sampled with {sampler:?} (seed {}) in {:.1} s; references: {} held-out poses; \
         ceiling: the {} training poses",
        report.count, args.seed, report.sample_seconds, report.references, report.training_poses
    );
    println!("{}", report.table());
    std::fs::create_dir_all(&args.out)?;
    let png = args.out.join("generated.png");
    write_rows(&report.picture, View::Front, &png)?;
    println!(
        "picture: {}; {:.0} s in all",
        png.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
