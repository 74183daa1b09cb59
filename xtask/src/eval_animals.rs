//! `cargo xtask eval-animals`: cat → lion and horse gallop → elephant (Sumner & Popović data in
//! ../shared/data), PMD against the deformation-transfer references, pictures and the
//! elephant's gallop as an animated glTF.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Result, bail};
use candle_core::Device;
use clap::Args;
use npr_data::{DataPaths, PoseSet, sumner};
use npr_eval::{ErrorSummary, FlipCounter, FlipSummary, VertexErrors};
use npr_io::gltf::{MorphExportOptions, write_morph_animation};
use npr_pipeline::{EvalSet, PoseModel, RunOptions, TrainData, Trainer, Variant};
use npr_refine::Refinement;
use npr_render::View;

use crate::eval_body::EvalRunArgs;
use crate::refine::{describe, fit_or_reuse};
use crate::workspace_root;
use npr_cli::pictures::{Row, write_rows};

/// Options of `cargo xtask eval-animals`.
#[derive(Args, Debug)]
pub struct EvalAnimalsArgs {
    /// Training steps per source animal (small configuration, Jacobian variant).
    #[arg(long, default_value_t = 400)]
    steps: u64,
    /// Only these source animals (`cat-lion`, `horse-elephant`; repeatable; default: both).
    #[arg(long = "pair")]
    pairs: Vec<String>,
    #[command(flatten)]
    run: EvalRunArgs,
}

/// A source animal: its poses with the references on the target, and which are trained on.
struct Pair {
    name: &'static str,
    /// Every source pose and, pose-wise, its reference on the target.
    source: PoseSet,
    target: PoseSet,
    /// Source poses trained on besides `source`'s seen ones (the horse's 10 extra poses).
    extra: Vec<npr_geom::TriMesh>,
    seen: fn(usize) -> bool,
    /// Write the transferred sequence as an animated GLB.
    animate: bool,
}

impl Pair {
    fn split(&self, set: &PoseSet, seen: bool) -> npr_data::Result<PoseSet> {
        set.select(
            &(0..set.len())
                .filter(|&i| (self.seen)(i) == seen)
                .collect::<Vec<_>>(),
        )
    }

    /// Training poses, and four held-out poses watched during training.
    fn data(&self) -> Result<TrainData> {
        let mut train = self.split(&self.source, true)?.into_parts().1;
        train.extend(self.extra.iter().cloned());
        let held = self.split(&self.source, false)?;
        let watch: Vec<usize> = (0..held.len().min(4)).collect();
        Ok(TrainData {
            train: PoseSet::new(self.source.name(), self.source.template().clone(), train)?,
            held_out: Some(held.select(&watch)?),
            targets: vec![self.split(&self.target, false)?.select(&watch)?],
            out_of_distribution: None,
        })
    }
}

fn pairs(paths: &DataPaths) -> Result<Vec<Pair>> {
    let cat_lion = sumner::cat_lion(paths)?;
    let gallop = sumner::horse_elephant_gallop(paths)?;
    let horse_poses = sumner::horse_poses(paths)?;
    Ok(vec![
        // Cat: train on poses 1–6, hold out 7–9.
        Pair {
            name: "cat-lion",
            source: cat_lion.source,
            target: cat_lion.target,
            extra: Vec::new(),
            seen: |i| i < 6,
            animate: false,
        },
        // Horse: train on its 10 poses and the even gallop frames, hold out the odd frames.
        Pair {
            name: "horse-elephant",
            source: gallop.source,
            target: gallop.target,
            extra: horse_poses.into_parts().1,
            seen: |i| i % 2 == 0,
            animate: true,
        },
    ])
}

/// Errors of the seen and the held-out poses, their no-transfer floors, the transfers' flipped
/// faces, and every transfer (normalized target frame).
struct Outcome {
    seen: [ErrorSummary; 2],
    held_out: [ErrorSummary; 2],
    flips: [FlipSummary; 2],
    transfers: Vec<npr_geom::TriMesh>,
}

/// Every source pose of `set` on its target, through α when `refinement` is given.
fn transfer_all(
    model: &PoseModel,
    set: &EvalSet,
    seen: fn(usize) -> bool,
    refinement: Option<&Refinement>,
) -> Result<Outcome> {
    let t = &set.targets()[0];
    let counter = FlipCounter::new(t.target().prepared().mesh());
    let mut out = Outcome {
        seen: Default::default(),
        held_out: Default::default(),
        flips: Default::default(),
        transfers: Vec::new(),
    };
    for (i, pose) in set.source_poses().iter().enumerate() {
        let latent = model.extract_prepared(pose)?;
        let latent = match refinement {
            Some(r) => model.refine(&latent, r)?,
            None => latent,
        };
        let result = model.decode(&latent, t.target())?;
        let reference = &t.references()[i];
        let (group, flips) = if seen(i) {
            (&mut out.seen, &mut out.flips[0])
        } else {
            (&mut out.held_out, &mut out.flips[1])
        };
        flips.push(&counter.report(&result)?);
        group[0].push(&VertexErrors::between(&result, reference)?);
        group[1].push(&VertexErrors::between(
            t.target().prepared().mesh(),
            reference,
        )?);
        out.transfers.push(result);
    }
    Ok(out)
}

pub fn eval_animals(args: &EvalAnimalsArgs) -> Result<()> {
    let paths = DataPaths::beside(&crate::workspace_root());
    if !paths.shared_available() {
        bail!(
            "{}: the shared data folder is not there; eval-animals needs the Sumner & Popović \
             meshes (set NPR_SHARED_DATA to its location)",
            paths.shared.display()
        );
    }
    let out = args
        .run
        .out
        .clone()
        .unwrap_or_else(|| workspace_root().join("target/eval-animals"));
    let mut report = String::from(
        "| transfer | poses | PMD ×10⁻³ | no transfer PMD ×10⁻³ | mean dist ×10⁻² | max dist ×10⁻² | inverted faces (per pose) |\n| --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let mut fit_times = String::from("\n");
    let all = pairs(&paths)?;
    if let Some(unknown) = args
        .pairs
        .iter()
        .find(|name| !all.iter().any(|p| p.name == name.as_str()))
    {
        bail!("--pair {unknown}: expected one of cat-lion, horse-elephant");
    }
    for pair in all
        .into_iter()
        .filter(|p| args.pairs.is_empty() || args.pairs.iter().any(|n| n == p.name))
    {
        let dir = out.join(pair.name);
        let options = args.run.train_options(Variant::Jacobian, args.steps);
        let data = pair.data()?;
        println!(
            "{}: training on {} poses ({} vertices, {} faces), {} steps",
            pair.name,
            data.train.len(),
            data.train.vertex_count(),
            data.train.face_count(),
            args.steps
        );
        let mut trainer = Trainer::new(&data, options, &dir, args.run.fresh, &Device::Cpu)?;
        let bar = npr_cli::train::TrainBar::new(&trainer, !args.run.quiet, true);
        let summary = trainer.run(
            &RunOptions {
                eval_every: 50,
                checkpoint_every: 50,
            },
            |event| bar.update(event),
        )?;
        bar.finish();
        let model = PoseModel::load(&summary.model_dir, &Device::Cpu)?;
        let t = Instant::now();
        let set = EvalSet::new(
            &model,
            &pair.source,
            std::slice::from_ref(&pair.target),
            None,
        )?;
        let outcome = transfer_all(&model, &set, pair.seen, None)?;
        println!(
            "{}: trained {:.0} s, {} transfers in {:.0} s",
            pair.name,
            summary.train_seconds,
            outcome.transfers.len(),
            t.elapsed().as_secs_f64()
        );
        let refined = match args.run.refine.fit_options(&model) {
            Some(options) => {
                let (refinement, seconds) = fit_or_reuse(
                    &model,
                    &summary.model_dir,
                    data.train.poses(),
                    set.targets()[0].target(),
                    options,
                    args.run.fresh,
                    args.run.quiet,
                )?;
                let _ = writeln!(
                    fit_times,
                    "{}: α {}: {}",
                    pair.name,
                    describe(&options),
                    seconds.map_or("reused".into(), |s| format!("fitted in {s:.0} s"))
                );
                Some(transfer_all(&model, &set, pair.seen, Some(&refinement))?)
            }
            None => None,
        };
        for (method, o) in [("", Some(&outcome)), (" + α", refined.as_ref())] {
            let Some(o) = o else { continue };
            for (what, [tr, floor], flips) in [
                ("held-out", &o.held_out, &o.flips[1]),
                ("training", &o.seen, &o.flips[0]),
            ] {
                let _ = writeln!(
                    report,
                    "| {}{method} | {} {what} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} % ({:.1}) |",
                    pair.name,
                    tr.count,
                    tr.pmd * 1e3,
                    floor.pmd * 1e3,
                    tr.mean_distance * 1e2,
                    tr.max_distance * 1e2,
                    flips.total.inverted_fraction() * 100.0,
                    flips.total.inverted as f64 / tr.count as f64
                );
            }
        }
        picture(
            &set,
            &outcome,
            refined.as_ref(),
            pair.seen,
            &dir.join("held-out.png"),
        )?;
        if pair.animate {
            animation(
                &set,
                refined.as_ref().unwrap_or(&outcome),
                &pair.target,
                &dir,
            )?;
        }
    }
    report.push_str(&fit_times);
    std::fs::create_dir_all(&out)?;
    std::fs::write(out.join("report.md"), &report)?;
    println!("{report}\nreport: {}", out.join("report.md").display());
    Ok(())
}

/// Up to four held-out poses: source, reference, transfer and, when there is one, the transfer
/// through α.
fn picture(
    set: &EvalSet,
    outcome: &Outcome,
    refined: Option<&Outcome>,
    seen: fn(usize) -> bool,
    path: &Path,
) -> Result<()> {
    let t = &set.targets()[0];
    let rows: Vec<Row> = (0..set.source_poses().len())
        .filter(|&i| !seen(i))
        .take(4)
        .map(|i| {
            let mut row = vec![
                (
                    set.source_poses()[i].clone(),
                    format!("source {i}"),
                    [150, 170, 200],
                ),
                (
                    t.references()[i].clone(),
                    "reference".into(),
                    [140, 190, 140],
                ),
                (
                    outcome.transfers[i].clone(),
                    "transfer".into(),
                    [235, 160, 90],
                ),
            ];
            if let Some(r) = refined {
                row.push((
                    r.transfers[i].clone(),
                    "transfer + alpha".into(),
                    [235, 130, 170],
                ));
            }
            row
        })
        .collect();
    write_rows(&rows, View::Left, path)?;
    println!("picture: {}", path.display());
    Ok(())
}

/// Every transfer as an animated GLB in the target's own frame.
fn animation(set: &EvalSet, outcome: &Outcome, target: &PoseSet, dir: &Path) -> Result<()> {
    let prepared = set.targets()[0].target().prepared();
    let frames = outcome
        .transfers
        .iter()
        .map(|m| prepared.to_own_frame(m))
        .collect::<npr_pipeline::Result<Vec<_>>>()?;
    let base = prepared.to_own_frame(prepared.mesh())?;
    let path = dir.join(format!("{}.glb", target.name()));
    let options = MorphExportOptions {
        name: target.name().to_owned(),
        frame_rate: 24.0,
        ..MorphExportOptions::default()
    };
    write_morph_animation(&path, &base, &frames, &options)?;
    println!("animation: {}", path.display());
    Ok(())
}
