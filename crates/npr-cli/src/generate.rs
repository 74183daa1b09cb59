//! `npr generate`: new poses sampled from a model's diffusion model, put on target templates.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use npr_data::{input_stem, open_template};
use npr_diffusion::{SampleOptions, Sampler, Stage};
use npr_geom::TriMesh;
use npr_io::gltf::{MorphExportOptions, write_morph_animation};
use npr_io::obj::write_obj;
use npr_pipeline::{PoseModel, TargetTemplate, safe_file_name};
use npr_render::{Framing, GridOptions, Orientation, render_grid, write_png};

use crate::ensure_dir;
use crate::transfer::{model_folder, panel_row};

/// Options of `npr generate`.
#[derive(Args, Debug)]
pub struct GenerateArgs {
    /// A model folder with a trained diffusion model (`npr train-diffusion`).
    #[arg(long, short)]
    model: PathBuf,
    /// How many poses to generate.
    #[arg(long, short = 'n', default_value_t = 16)]
    count: usize,
    /// Target templates (OBJ, glTF/GLB in their rest pose, or a .poseset(.gz)'s template) the
    /// generated poses are put on. Repeatable.
    #[arg(long, short, required = true)]
    target: Vec<PathBuf>,
    /// Seed of the sampler: the same seed gives the same poses.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// `ddpm` (ancestral, all 1000 steps) or `ddim` (deterministic, --steps steps).
    #[arg(long, default_value = "ddpm")]
    sampler: String,
    /// Steps of the DDIM sampler.
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// Output folder: `<target>/generated-NNNN.obj` in the target's own frame and
    /// `<target>/generated.png`.
    #[arg(long, short, default_value = "target/generate")]
    out: PathBuf,
    /// Also write `<target>/generated.glb`: the poses one after another as a morph animation.
    #[arg(long)]
    glb: bool,
    /// The meshes' up axis for the picture: y (glTF's convention) or z.
    #[arg(long, default_value = "y")]
    up: String,
    /// Where the networks run.
    #[command(flatten)]
    device: crate::device::DeviceArg,
}

/// Samples the poses once and writes them on every target.
pub fn run(args: &GenerateArgs) -> Result<()> {
    let device = args.device.open()?;
    let sampler = match args.sampler.as_str() {
        "ddpm" => Sampler::Ddpm,
        "ddim" => Sampler::Ddim { steps: args.steps },
        other => bail!("--sampler {other}: use ddpm or ddim"),
    };
    let orientation = match args.up.as_str() {
        "y" => Orientation::Y_UP,
        "z" => Orientation::Z_UP,
        other => bail!("--up {other}: use y or z"),
    };
    if args.count == 0 {
        bail!("--count must be at least 1");
    }
    let model_dir = model_folder(&args.model)?;
    let model = PoseModel::load(&model_dir, &device)
        .with_context(|| format!("loading the model in {}", model_dir.display()))?;
    let diffusion = model.load_diffusion(&model_dir, &device).with_context(|| {
        format!(
            "loading the diffusion model of {}; train it with `npr train-diffusion --model {}`",
            model_dir.display(),
            args.model.display()
        )
    })?;
    let options = SampleOptions {
        sampler,
        seed: args.seed,
        ..SampleOptions::default()
    };
    let t = Instant::now();
    let bar = ProgressBar::new(args.count as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} poses {msg}",
        )
        .expect("valid template"),
    );
    let latents = model
        .generate(&diffusion, args.count, &options, |p| {
            bar.set_position(p.done as u64);
            let stage = match p.stage {
                Stage::Keypoints => "keypoints",
                Stage::Features => "features",
            };
            bar.set_message(format!("{stage} step {}/{}", p.step, p.steps));
        })
        .context("sampling")?;
    bar.finish_and_clear();
    println!(
        "{} latents sampled ({:?}, seed {}) in {:.1} s",
        latents.len(),
        sampler,
        args.seed,
        t.elapsed().as_secs_f64()
    );
    for path in &args.target {
        let template = open_template(path)
            .with_context(|| format!("reading target template {}", path.display()))?;
        let target = TargetTemplate::new(&template, model.variant())
            .with_context(|| format!("preparing target {}", path.display()))?;
        let t = Instant::now();
        let meshes = latents
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let mut m = target.prepared().to_own_frame(&model.decode(l, &target)?)?;
                m.set_name(format!("generated-{i:04}"));
                Ok(m)
            })
            .collect::<npr_pipeline::Result<Vec<TriMesh>>>()?;
        let dir = args.out.join(safe_file_name(&input_stem(path)));
        ensure_dir(&dir)?;
        for m in &meshes {
            write_obj(dir.join(format!("{}.obj", m.name())), m)?;
        }
        let png = dir.join("generated.png");
        let step = meshes.len().div_ceil(16).max(1);
        let picked: Vec<TriMesh> = meshes.iter().step_by(step).cloned().collect();
        let rows: Vec<_> = picked
            .chunks(8)
            .map(|row| panel_row(row, 1, [235, 160, 90], "pose"))
            .collect();
        let mut grid = GridOptions {
            framing: Framing::PerPanel,
            orientation,
            ..GridOptions::default()
        };
        grid.render.width = 200;
        grid.render.height = 240;
        write_png(&png, &render_grid(&rows, &grid)?)?;
        println!(
            "target {}: {} poses decoded in {:.1} s -> {} (picture {})",
            path.display(),
            meshes.len(),
            t.elapsed().as_secs_f64(),
            dir.display(),
            png.display()
        );
        if args.glb {
            let glb = dir.join("generated.glb");
            let base = target.prepared().to_own_frame(target.prepared().mesh())?;
            let export = MorphExportOptions {
                name: format!("generated poses on {}", target.name()),
                frame_rate: 2.0,
                ..MorphExportOptions::default()
            };
            write_morph_animation(&glb, &base, &meshes, &export)?;
            println!("  animation -> {}", glb.display());
        }
    }
    Ok(())
}
