//! `cargo xtask eval-generate`: npr-pipeline's generation protocol
//! ([`npr_pipeline::protocol::generation_protocol`]: generated poses, the Gaussian floor and the
//! training-pose ceiling scored with COV, MMD and 1-NNA against held-out poses) on the embedded
//! body or a Sumner & Popović animal, with the model folder named on the command line
//! (optionally training its diffusion model first); prints the table, writes the picture.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use candle_core::Device;
use clap::Args;
use npr_cli::pictures::write_rows;
use npr_diffusion::{DiffusionConfig, SampleOptions, Sampler, Standardization, TrainOptions};
use npr_pipeline::protocol::AnimalPair;
use npr_pipeline::protocol::{GenerationProtocol, generation_protocol};
use npr_pipeline::{PoseModel, Resume};
use npr_render::View;

/// Options of `cargo xtask eval-generate`.
#[derive(Args, Debug)]
pub struct EvalGenerateArgs {
    /// A model folder trained on the set's source (`xtask train-identity` for the body, the
    /// pair's `model/` of `xtask eval-animals` for an animal), with a diffusion model
    /// (`npr train-diffusion --model M`, or --train).
    #[arg(long)]
    model: PathBuf,
    /// The identity and its references: `body` (the embedded body: its 16 held-out poses, also
    /// on test-00 and test-10) or a Sumner & Popović pair of ../shared/data (`horse-elephant`:
    /// the 24 odd gallop frames held out, also on the elephant's deformation-transfer
    /// references; `cat-lion`: cat poses 7–9, also on the lion).
    #[arg(long, default_value = "body")]
    set: String,
    /// First train the model's diffusion model on the set's training poses, with the defaults
    /// of `npr train-diffusion` (small configuration, 3000 steps, standardization per anchor
    /// when g samples at rest); an interrupted training resumes.
    #[arg(long)]
    train: bool,
    /// Poses generated (and drawn from the Gaussian floor).
    #[arg(long, default_value_t = 300)]
    count: usize,
    /// `ddpm` or `ddim`.
    #[arg(long, default_value = "ddim")]
    sampler: String,
    /// DDIM steps.
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// The bound on the predicted clean sample at every step, in standardized units.
    #[arg(long, default_value_t = npr_diffusion::CLEAN_CLIP)]
    clip: f64,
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
    let set = match args.set.as_str() {
        "body" => npr_data::embedded::default_body()?,
        name => {
            let paths =
                crate::shared_data(&format!("--set {name} needs the Sumner & Popović meshes"))?;
            AnimalPair::sumner(&paths)?
                .into_iter()
                .find(|p| p.name() == name)
                .with_context(|| format!("--set {name}: use body, cat-lion or horse-elephant"))?
                .set
        }
    };
    if args.train {
        // `npr train-diffusion`'s defaults: the small configuration, standardization by auto.
        let mut config = DiffusionConfig::small();
        config.standardization = Standardization::suited(model.samples_at_rest());
        println!(
            "training the diffusion model on {} poses of {} ({} standardization, {} prediction)",
            set.train().len(),
            set.name(),
            config.standardization.name(),
            config.prediction.name()
        );
        let options = TrainOptions {
            config,
            ..TrainOptions::small()
        };
        npr_cli::train_diffusion::train(
            &model,
            &args.model,
            set.train().poses(),
            options,
            Resume::DIFFUSION,
        )?;
    }
    let diffusion = model.load_diffusion(&args.model, &Device::Cpu)?;
    let protocol = GenerationProtocol {
        count: args.count,
        sample: SampleOptions {
            sampler,
            seed: args.seed,
            clip: args.clip,
            ..SampleOptions::default()
        },
    };
    let report = generation_protocol(&model, &args.model, &diffusion, &set, &protocol)?;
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
