//! `cargo xtask eval-animals`: cat → lion and horse gallop → elephant (Sumner & Popović data in
//! ../shared/data), PMD against the deformation-transfer references, pictures and the
//! elephant's gallop as an animated glTF.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Result, bail};
use candle_core::Device;
use clap::Args;
use npr_data::{DataPaths, PoseSet, sumner};
use npr_geom::io::gltf::{MorphExportOptions, write_morph_animation};
use npr_pipeline::{EvalSet, PoseModel, RunOptions, TrainData, TrainOptions, Trainer, Variant};
use npr_render::{Orientation, Panel, View};

use crate::pictures::write_grid;
use crate::workspace_root;

/// Options of `cargo xtask eval-animals`.
#[derive(Args, Debug)]
pub struct EvalAnimalsArgs {
    /// Training steps per source animal (small configuration, Jacobian variant).
    #[arg(long, default_value_t = 400)]
    steps: u64,
    /// Seed of the trainings.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Retrain instead of resuming / reusing finished trainings.
    #[arg(long)]
    fresh: bool,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
}

/// A source animal's split: training poses, held-out poses and their references on the target.
struct Pair {
    name: &'static str,
    data: TrainData,
    /// Training poses on the target (references of the training-pose transfers).
    seen_source: PoseSet,
    seen_target: PoseSet,
    /// Every source pose and its reference, in order (for the animation).
    sequence: Option<(PoseSet, PoseSet)>,
}

fn split(set: &PoseSet, keep: impl Fn(usize) -> bool) -> npr_data::Result<PoseSet> {
    set.select(&(0..set.len()).filter(|&i| keep(i)).collect::<Vec<_>>())
}

fn pairs(paths: &DataPaths) -> Result<Vec<Pair>> {
    let cat_lion = sumner::cat_lion(paths)?;
    // Cat: train on poses 1–6, hold out 7–9.
    let seen = |i: usize| i < 6;
    let cat = Pair {
        name: "cat-lion",
        data: TrainData {
            train: split(&cat_lion.source, seen)?,
            held_out: Some(split(&cat_lion.source, |i| !seen(i))?),
            targets: vec![split(&cat_lion.target, |i| !seen(i))?],
        },
        seen_source: split(&cat_lion.source, seen)?,
        seen_target: split(&cat_lion.target, seen)?,
        sequence: None,
    };
    // Horse: train on its 10 poses and the even gallop frames, hold out the odd frames.
    let gallop = sumner::horse_elephant_gallop(paths)?;
    let poses = sumner::horse_poses(paths)?;
    let even = |i: usize| i % 2 == 0;
    let mut train = poses.poses().to_vec();
    train.extend(split(&gallop.source, even)?.into_parts().1);
    let horse = Pair {
        name: "horse-elephant",
        data: TrainData {
            train: PoseSet::new("horse", gallop.source.template().clone(), train)?,
            held_out: Some(split(&gallop.source, |i| !even(i))?),
            targets: vec![split(&gallop.target, |i| !even(i))?],
        },
        seen_source: split(&gallop.source, even)?,
        seen_target: split(&gallop.target, even)?,
        sequence: Some((gallop.source, gallop.target)),
    };
    Ok(vec![cat, horse])
}

pub fn eval_animals(args: &EvalAnimalsArgs) -> Result<()> {
    let paths = DataPaths::workspace_default();
    if !paths.shared_available() {
        bail!(
            "{}: the shared data folder is not there; eval-animals needs the Sumner & Popović \
             meshes (set NPR_SHARED_DATA to its location)",
            paths.shared.display()
        );
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| workspace_root().join("target/eval-animals"));
    let mut report = String::from(
        "| transfer | poses | PMD ×10⁻³ | no transfer PMD ×10⁻³ | mean dist ×10⁻² | max dist ×10⁻² |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    for pair in pairs(&paths)? {
        let dir = out.join(pair.name);
        let options = TrainOptions {
            steps: args.steps,
            seed: args.seed,
            ..TrainOptions::small(Variant::Jacobian)
        };
        println!(
            "{}: training on {} poses ({} vertices, {} faces), {} steps",
            pair.name,
            pair.data.train.len(),
            pair.data.train.vertex_count(),
            pair.data.train.face_count(),
            args.steps
        );
        let mut trainer = Trainer::new(&pair.data, options, &dir, args.fresh, &Device::Cpu)?;
        let summary = trainer.run(&RunOptions {
            eval_every: 100,
            checkpoint_every: 50,
            progress: !args.quiet,
            verbose: true,
        })?;
        let model = PoseModel::load(&summary.model_dir, &Device::Cpu)?;
        let held_out = pair
            .data
            .held_out
            .as_ref()
            .expect("every pair holds out poses");
        let t = Instant::now();
        let unseen = EvalSet::new(&model, held_out, &pair.data.targets, None)?;
        let seen = EvalSet::new(
            &model,
            &pair.seen_source,
            std::slice::from_ref(&pair.seen_target),
            None,
        )?;
        for (what, set) in [("held-out", &unseen), ("training", &seen)] {
            let r = set.evaluate(&model, || {})?;
            let (tr, floor) = (r.transfer(), r.no_transfer());
            let _ = writeln!(
                report,
                "| {} | {} {what} | {:.4} | {:.4} | {:.4} | {:.4} |",
                pair.name,
                tr.count,
                tr.pmd * 1e3,
                floor.pmd * 1e3,
                tr.mean_distance * 1e2,
                tr.max_distance * 1e2
            );
        }
        println!(
            "{}: trained {:.0} s, evaluated in {:.0} s",
            pair.name,
            summary.train_seconds,
            t.elapsed().as_secs_f64()
        );
        picture(&model, &unseen, &dir.join("held-out.png"))?;
        if let Some((source, target)) = &pair.sequence {
            animation(&model, &unseen, source, target, &dir)?;
        }
    }
    std::fs::create_dir_all(&out)?;
    std::fs::write(out.join("report.md"), &report)?;
    println!("{report}\nreport: {}", out.join("report.md").display());
    Ok(())
}

/// Held-out poses: source, reference, transfer, side view.
fn picture(model: &PoseModel, set: &EvalSet, path: &Path) -> Result<()> {
    let t = &set.targets()[0];
    let mut meshes = Vec::new();
    for (i, pose) in set.source_poses().iter().enumerate().take(4) {
        let result = model.decode(&model.extract_prepared(pose)?, t.target())?;
        meshes.push(vec![
            (pose.clone(), format!("source {i}"), [150, 170, 200]),
            (
                t.references()[i].clone(),
                "reference".to_owned(),
                [140, 190, 140],
            ),
            (result, "transfer".to_owned(), [235, 160, 90]),
        ]);
    }
    let rows: Vec<Vec<Panel<'_>>> = meshes
        .iter()
        .map(|row| {
            row.iter()
                .map(|(m, l, c)| {
                    Panel::new(m, View::Left)
                        .with_color(*c)
                        .with_label(l.clone())
                })
                .collect()
        })
        .collect();
    write_grid(&rows, Orientation::Y_UP, path)?;
    println!("picture: {}", path.display());
    Ok(())
}

/// The whole source sequence transferred, as an animated GLB in the target's own frame.
fn animation(
    model: &PoseModel,
    set: &EvalSet,
    source: &PoseSet,
    target: &PoseSet,
    dir: &Path,
) -> Result<()> {
    let t = set.targets()[0].target();
    let frames = source
        .poses()
        .iter()
        .map(|p| model.transfer(p, t))
        .collect::<npr_pipeline::Result<Vec<_>>>()?;
    let base = t.prepared().to_own_frame(t.prepared().mesh())?;
    let path = dir.join(format!("{}-gallop.glb", target.name()));
    let options = MorphExportOptions {
        name: format!("{} gallop", target.name()),
        frame_rate: 24.0,
        ..MorphExportOptions::default()
    };
    write_morph_animation(&path, &base, &frames, &options)?;
    println!("animation: {}", path.display());
    Ok(())
}
