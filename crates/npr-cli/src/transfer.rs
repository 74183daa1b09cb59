//! `npr transfer`: poses and motion sequences of a model's source identity onto new targets.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use npr_data::{InputKind, PoseFileOptions, input_stem, list_obj_files, open_poses, open_template};
use npr_geom::TriMesh;
use npr_io::gltf::{MorphExportOptions, write_morph_animation};
use npr_io::obj::{read_obj, write_obj};
use npr_io::{MeshFile, open_mesh_file};
use npr_pipeline::{PoseModel, TargetTemplate};
use npr_refine::Refinement;
use npr_render::{Framing, GridOptions, Orientation, Panel, View, render_grid, write_png};

use crate::ensure_dir;

/// Options of `npr transfer`.
#[derive(Args, Debug)]
pub struct TransferArgs {
    /// A model folder written by `npr train` (its `model/` subfolder, or the
    /// training output folder that contains it).
    #[arg(long, short)]
    model: PathBuf,
    /// What to transfer, poses of the model's source template in its own frame: an OBJ file
    /// (one pose), a folder of OBJ files (a motion sequence, in natural name order), a glTF/GLB
    /// with animation clips (each clip a motion sequence), or a .poseset(.gz) cache. Repeatable.
    #[arg(long, short, required = true)]
    source: Vec<PathBuf>,
    /// Target templates (OBJ, glTF/GLB in their rest pose, or a .poseset(.gz)'s template), in
    /// the same canonical frame
    /// as the source (same up and forward axes, a similar rest pose). Repeatable.
    #[arg(long, short, required = true)]
    target: Vec<PathBuf>,
    /// Output folder: `<target>/<sequence>/<pose>.obj` in the target's own frame, and for
    /// sequences of several frames `<target>/<sequence>.glb` (morph-target animation).
    #[arg(long, short, default_value = "target/transfer")]
    out: PathBuf,
    /// Frames sampled per glTF clip (evenly spaced, both ends included).
    #[arg(long, default_value_t = 30)]
    frames_per_clip: usize,
    /// Frame rate of exported animations made from OBJ folders or pose caches (glTF clips keep
    /// their own timing).
    #[arg(long, default_value_t = 24.0)]
    fps: f64,
    /// Also write `<target>/<sequence>.png`: source poses above their transfers.
    #[arg(long)]
    render: bool,
    /// The meshes' up axis for --render: y (glTF's convention) or z.
    #[arg(long, default_value = "y")]
    up: String,
    /// Decode through the per-identity refinement α stored in the model folder for each target
    /// (fit it first with `npr refine`); an α fitted on another mesh is refused.
    #[arg(long)]
    refine: bool,
    /// Where the networks run.
    #[command(flatten)]
    device: crate::device::DeviceArg,
}

/// Poses to transfer together.
struct Sequence {
    name: String,
    frames: Vec<TriMesh>,
    frame_rate: f64,
}

/// Transfers every source sequence to every target.
pub fn run(args: &TransferArgs) -> Result<()> {
    let device = args.device.open()?;
    if !(args.fps.is_finite() && args.fps > 0.0) {
        bail!(
            "--fps {} must be a positive number of frames per second",
            args.fps
        );
    }
    if args.frames_per_clip == 0 {
        bail!("--frames-per-clip must be at least 1");
    }
    let orientation = match args.up.as_str() {
        "y" => Orientation::Y_UP,
        "z" => Orientation::Z_UP,
        other => bail!("--up {other}: use y or z"),
    };
    let model_dir = model_folder(&args.model)?;
    let model = PoseModel::load(&model_dir, &device)
        .with_context(|| format!("loading the model in {}", model_dir.display()))?;
    println!(
        "model {} ({} variant, source {}: {} vertices)",
        model_dir.display(),
        model.variant(),
        model.source().name(),
        model.source().prepared().original().vertex_count()
    );
    let sequences: Vec<Sequence> = args
        .source
        .iter()
        .map(|p| load_sources(p, args))
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .flatten()
        .collect();
    let mut used = std::collections::HashSet::new();
    for path in &args.target {
        let t = Instant::now();
        let template = open_template(path)
            .with_context(|| format!("reading target template {}", path.display()))?;
        let target = TargetTemplate::new(&template, model.variant())
            .with_context(|| format!("preparing target {}", path.display()))?;
        let removed = target.prepared().summary();
        println!(
            "target {}: {} vertices, {} faces after cleaning ({removed}), prepared in {:.2} s",
            path.display(),
            target.prepared().mesh().vertex_count(),
            target.prepared().mesh().face_count(),
            t.elapsed().as_secs_f64()
        );
        let refinement = if args.refine {
            let r = PoseModel::load_refinement(&model_dir, &target, &device)
                .with_context(|| format!("loading the refinement of {}", path.display()))?;
            Some(r.with_context(|| {
                format!(
                    "no refinement stored for {} in {}; fit one with `npr refine --model {} \
                     --target {} --poses <training poses>`",
                    path.display(),
                    PoseModel::refined_dir(&model_dir, target.name()).display(),
                    args.model.display(),
                    path.display()
                )
            })?)
        } else {
            None
        };
        let stem = unique_stem(path, &mut used);
        for seq in &sequences {
            transfer_sequence(
                &model,
                &target,
                refinement.as_ref(),
                seq,
                &args.out.join(&stem),
                args,
                orientation,
            )
            .with_context(|| format!("transferring {} to {}", seq.name, path.display()))?;
        }
    }
    Ok(())
}

fn transfer_sequence(
    model: &PoseModel,
    target: &TargetTemplate,
    refinement: Option<&Refinement>,
    seq: &Sequence,
    dir: &Path,
    args: &TransferArgs,
    orientation: Orientation,
) -> Result<()> {
    let t = Instant::now();
    let results: Vec<TriMesh> = seq
        .frames
        .iter()
        .map(|pose| {
            let mut m = match refinement {
                Some(r) => model.transfer_refined(pose, target, r)?,
                None => model.transfer(pose, target)?,
            };
            m.set_name(pose.name());
            Ok(m)
        })
        .collect::<npr_pipeline::Result<_>>()?;
    let seconds = t.elapsed().as_secs_f64();
    let obj_dir = dir.join(&seq.name);
    ensure_dir(&obj_dir)?;
    for (i, m) in results.iter().enumerate() {
        write_obj(
            obj_dir.join(format!("{}.obj", pose_file_stem(m.name(), i))),
            m,
        )?;
    }
    println!(
        "  {}: {} poses in {:.2} s ({:.0} ms each) -> {}",
        seq.name,
        results.len(),
        seconds,
        seconds * 1e3 / results.len() as f64,
        obj_dir.display()
    );
    if results.len() > 1 {
        let glb = dir.join(format!("{}.glb", seq.name));
        let base = target.prepared().to_own_frame(target.prepared().mesh())?;
        let options = MorphExportOptions {
            name: format!("{} on {}", seq.name, target.name()),
            frame_rate: seq.frame_rate,
            ..MorphExportOptions::default()
        };
        write_morph_animation(&glb, &base, &results, &options)?;
        println!("  animation -> {}", glb.display());
    }
    if args.render {
        let png = dir.join(format!("{}.png", seq.name));
        render_rows(&seq.frames, &results, orientation, &png)?;
        println!("  picture -> {}", png.display());
    }
    Ok(())
}

/// At most eight poses: sources in the first row, transfers in the second.
fn render_rows(
    sources: &[TriMesh],
    results: &[TriMesh],
    orientation: Orientation,
    png: &Path,
) -> Result<()> {
    let step = sources.len().div_ceil(8).max(1);
    let rows = vec![
        panel_row(sources, step, [150, 170, 200], "source"),
        panel_row(results, step, [235, 160, 90], "result"),
    ];
    let mut options = GridOptions {
        framing: Framing::PerPanel,
        orientation,
        ..GridOptions::default()
    };
    options.render.width = 220;
    options.render.height = 260;
    write_png(png, &render_grid(&rows, &options)?)?;
    Ok(())
}

/// Every `step`-th mesh as a captioned panel.
pub(crate) fn panel_row<'a>(
    meshes: &'a [TriMesh],
    step: usize,
    color: [u8; 3],
    what: &str,
) -> Vec<Panel<'a>> {
    meshes
        .iter()
        .enumerate()
        .step_by(step)
        .map(|(i, m)| {
            Panel::new(m, View::Front)
                .with_color(color)
                .with_label(format!("{what} {i}"))
        })
        .collect()
}

/// `dir/model` when `dir` is a training output folder, else `dir`.
pub(crate) fn model_folder(dir: &Path) -> Result<PathBuf> {
    if dir.join("model.json").is_file() {
        return Ok(dir.to_path_buf());
    }
    if dir.join("model").join("model.json").is_file() {
        return Ok(dir.join("model"));
    }
    bail!(
        "{}: not a model folder (no model.json in it or in its `model/` subfolder); train one \
         with `npr train --out {}`",
        dir.display(),
        dir.display()
    )
}

fn load_sources(path: &Path, args: &TransferArgs) -> Result<Vec<Sequence>> {
    let stem = file_stem(path);
    let one_sequence = |frames| {
        Ok(vec![Sequence {
            name: stem.clone(),
            frames,
            frame_rate: args.fps,
        }])
    };
    match InputKind::of(path)? {
        InputKind::ObjFolder => {
            let files = list_obj_files(path, |_| true)?;
            if files.is_empty() {
                bail!("{}: no .obj files to transfer", path.display());
            }
            let frames = files.iter().map(read_obj).collect::<Result<Vec<_>, _>>()?;
            one_sequence(frames)
        }
        InputKind::PoseCache { .. } => one_sequence(
            open_poses(path, &PoseFileOptions::default())?
                .into_parts()
                .1,
        ),
        InputKind::Mesh(_) => match open_mesh_file(path)? {
            MeshFile::Obj(mesh) => one_sequence(vec![mesh]),
            MeshFile::Gltf(asset) => {
                let clips = asset.clips();
                if clips.is_empty() {
                    return one_sequence(vec![asset.rest_mesh()?]);
                }
                clips
                    .iter()
                    .map(|clip| {
                        let frames = asset.sample_clip(clip.index, args.frames_per_clip)?;
                        let frame_rate = if clip.duration > 0.0 && frames.len() > 1 {
                            (frames.len() - 1) as f64 / clip.duration
                        } else {
                            args.fps
                        };
                        Ok(Sequence {
                            name: format!("{stem}-{}", sanitize(&clip.name)),
                            frames,
                            frame_rate,
                        })
                    })
                    .collect()
            }
        },
    }
}

/// The target's file stem, prefixed with its folder's name (then numbered) when another target
/// already took it (`horse/rest.obj` and `elephant/rest.obj`).
fn unique_stem(path: &Path, used: &mut std::collections::HashSet<String>) -> String {
    let stem = file_stem(path);
    let parent = path
        .parent()
        .and_then(|p| p.file_name())
        .map(|p| sanitize(&p.to_string_lossy()));
    let mut candidates = vec![stem.clone()];
    candidates.extend(parent.map(|p| format!("{p}-{stem}")));
    let chosen = candidates
        .into_iter()
        .chain((2..).map(|i| format!("{stem}-{i}")))
        .find(|c| !used.contains(c))
        .expect("an unused name exists");
    used.insert(chosen.clone());
    chosen
}

fn file_stem(path: &Path) -> String {
    sanitize(&input_stem(path))
}

/// A pose's file stem from its mesh name (a path, or `file#clip=…@t=…` for glTF frames).
fn pose_file_stem(name: &str, index: usize) -> String {
    let base = Path::new(name.split('#').next().unwrap_or(name))
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    if name.contains('#') || base.is_empty() {
        format!("frame-{index:04}")
    } else {
        sanitize(&base)
    }
}

fn sanitize(s: &str) -> String {
    npr_pipeline::safe_file_name(s)
}
