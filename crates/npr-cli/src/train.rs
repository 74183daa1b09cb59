//! `npr train` (and `cargo xtask train-identity`, the same code): trains one identity's pose
//! model from a pose set, with held-out evaluation, checkpoints a killed run resumes from, and
//! a picture of held-out transfers.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use npr_data::{EvalPoses, PoseFileOptions, TransferSet, open_poses};
use npr_nets::{JacobianForm, NetsConfig, SamplingFrame};
use npr_pipeline::{RunOptions, TrainOptions, TrainProgress, Trainer, Variant, describe};

/// Options of `npr train` and `cargo xtask train-identity`.
#[derive(Args, Debug, Clone)]
pub struct TrainArgs {
    /// The source identity's poses: a folder of OBJ files (see --template), a glTF/GLB with
    /// animation clips, or a .poseset(.gz) cache. Default: the embedded body in assets/body
    /// (384 training poses, 128 of the main sampler and 256 of the wide one; 16 held-out poses,
    /// also evaluated on two other body identities, and 16 out-of-distribution poses).
    #[arg(long)]
    pub poses: Option<PathBuf>,
    /// With the embedded default: train on this pose cache instead of its 384 training poses
    /// (the same body template and topology, e.g. the reduced benchmark's 300 training poses,
    /// `target/body-benchmark-reduced/train.poseset`, or a mix of samplers written by `cargo
    /// xtask make-body-poses`), keeping its held-out, test and out-of-distribution sets.
    #[arg(long, conflicts_with = "poses")]
    pub train_poses: Option<PathBuf>,
    /// File name of the template inside an OBJ folder.
    #[arg(long, default_value = "template.obj")]
    pub template: String,
    /// Frames sampled per clip of a glTF source.
    #[arg(long, default_value_t = 30)]
    pub frames_per_clip: usize,
    /// Hold out the last N poses of --poses for evaluation (the embedded default has its own).
    #[arg(long, default_value_t = 0)]
    pub held_out: usize,
    /// `jacobian` (per-face Jacobians + Poisson solve, the main method) or `vertex`.
    #[arg(long, default_value = "jacobian")]
    pub variant: Variant,
    /// Network sizes: `small` (the CPU default: K = 100 keypoints sampled at rest, h at width
    /// 96; trains on a laptop CPU in minutes), `small-posed` (small widths with h at 64, K = 48
    /// sampled on the pose as in the paper: the configuration before 2026-12-16),
    /// `small-authors` (small-posed with the authors' blocks in g and K = 100), `paper` (the
    /// authors' sizes; GPU-scale) or a JSON file holding an npr-nets NetsConfig.
    #[arg(long, default_value = "small")]
    pub config: String,
    /// Where g samples its keypoints and h looks them up: `posed` (the paper's) or `rest` (on
    /// the source template at rest, each keypoint anchored there; npr-nets SamplingFrame).
    #[arg(long)]
    pub sampling: Option<SamplingFrame>,
    /// How h's outputs become Jacobians: `free` (I + O, the authors'; the default) or `polar`
    /// (a rotation times a symmetric stretch, never a reflection: no inside-out limbs, at some
    /// PMD; docs/results.md, "Rotation-times-stretch Jacobians").
    #[arg(long)]
    pub jacobian: Option<JacobianForm>,
    /// Optimizer steps (default 6000).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Poses per step.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Learning rate at the first step.
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    /// Learning rate at the last step (half-cosine decay in between).
    #[arg(long, default_value_t = 1e-4)]
    pub lr_final: f64,
    /// Gaussian jitter of the keypoint anchors during training, in applier length scales (0:
    /// none).
    #[arg(long, default_value_t = 0.0)]
    pub anchor_jitter: f64,
    /// Weight of the per-face Jacobian term added to the vertex loss (Jacobian variant; 0: the
    /// paper's vertex loss alone). Default: 1 for the Jacobian variant, 0 for the vertex one.
    #[arg(long)]
    pub jacobian_loss: Option<f64>,
    /// Decay of an exponential moving average of the weights that evaluations and the saved
    /// model use (0: the last step's weights). Default 0.999, which with its warm-up averages
    /// about the last ninth of a run of up to 9000 steps.
    #[arg(long)]
    pub average_decay: Option<f64>,
    /// Seed of the initialization and the pose order (same seed, same model).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (default `<train folder>/<set>-<variant>`: `npr-train/` under the current
    /// folder for `npr train`, the workspace's `target/train/` for `cargo xtask
    /// train-identity`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Evaluate on the held-out poses every N steps (0: only at the end). One evaluation of the
    /// embedded default (96 decodes with their flip counts) costs about as much as 30 steps.
    #[arg(long, default_value_t = 200)]
    pub eval_every: u64,
    /// Write a checkpoint every N steps (0: only at the end).
    #[arg(long, default_value_t = 100)]
    pub checkpoint_every: u64,
    /// Ignore existing checkpoints in the output folder and start over.
    #[arg(long)]
    pub fresh: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Where the networks run.
    #[command(flatten)]
    pub device: crate::device::DeviceArg,
}

/// The network configuration named by `--config`, `--variant`, `--sampling` and `--jacobian`.
pub fn configured_nets(args: &TrainArgs) -> Result<NetsConfig> {
    Ok(args
        .config
        .parse::<NetsConfig>()?
        .with_variant(args.variant)
        .with_choices(args.sampling, args.jacobian))
}

/// How `--poses` and `--train-poses` are read (OBJ template name, glTF frames per clip).
fn pose_options(args: &TrainArgs) -> PoseFileOptions {
    PoseFileOptions {
        obj_template: args.template.clone(),
        frames_per_clip: args.frames_per_clip,
    }
}

/// The training data named by the arguments.
pub fn train_data(args: &TrainArgs) -> Result<TransferSet> {
    let Some(path) = &args.poses else {
        let body = npr_data::embedded::default_body()?;
        return Ok(match &args.train_poses {
            Some(path) => {
                let set = open_poses(path, &pose_options(args))?;
                let vertices = body.train().vertex_count();
                body.with_train(set).with_context(|| {
                    format!(
                        "--train-poses {}: not the embedded body's topology ({vertices} vertices)",
                        path.display()
                    )
                })?
            }
            None => body,
        });
    };
    let set = open_poses(path, &pose_options(args))?;
    if args.held_out >= set.len() {
        bail!(
            "--held-out {} leaves no training pose: {} has {} poses",
            args.held_out,
            path.display(),
            set.len()
        );
    }
    let n = set.len() - args.held_out;
    let data = TransferSet::new(set.name(), set.select(&(0..n).collect::<Vec<_>>())?);
    Ok(if args.held_out > 0 {
        let held_out = set.select(&(n..set.len()).collect::<Vec<_>>())?;
        data.with_eval(EvalPoses::new(held_out, Vec::new())?)?
    } else {
        data
    })
}

/// Runs the training described by `args`, into `args.out` or else
/// `default_root/<set>-<variant>`; returns the output folder.
pub fn train_identity(args: &TrainArgs, default_root: &Path) -> Result<PathBuf> {
    let device = args.device.open()?;
    let start = Instant::now();
    let data = train_data(args)?;
    let options = TrainOptions {
        config: configured_nets(args)?,
        steps: args
            .steps
            .unwrap_or(TrainOptions::small(args.variant).steps),
        batch: args.batch,
        lr: args.lr,
        lr_final: args.lr_final,
        seed: args.seed,
        anchor_jitter: args.anchor_jitter,
        jacobian_loss: args
            .jacobian_loss
            .unwrap_or(TrainOptions::small(args.variant).jacobian_loss),
        average_decay: args
            .average_decay
            .unwrap_or(TrainOptions::small(args.variant).average_decay),
        ..TrainOptions::small(args.variant)
    };
    let out = args.out.clone().unwrap_or_else(|| {
        default_root.join(format!("{}-{}", run_name(args, &data), args.variant))
    });
    println!(
        "training the {} variant on {} ({} poses, {} vertices, {} faces; {} held out, {} targets), \
         {} steps, seed {}, into {}",
        args.variant,
        data.train().name(),
        data.train().len(),
        data.train().vertex_count(),
        data.train().face_count(),
        data.eval().map_or(0, EvalPoses::len),
        data.eval().map_or(0, |e| e.targets().len()),
        options.steps,
        options.seed,
        out.display()
    );
    let mut trainer = Trainer::new(&data, options, &out, args.fresh, &device)?;
    if trainer.resumed_from() > 0 {
        println!("resuming from step {}", trainer.resumed_from());
    }
    let run = RunOptions {
        eval_every: args.eval_every,
        checkpoint_every: args.checkpoint_every,
    };
    let bar = TrainBar::new(&trainer, !args.quiet, true);
    let summary = trainer.run(&run, |event| bar.update(event))?;
    bar.finish();
    println!(
        "done: {} steps ({} this run) in {:.0} s of training, {:.0} s in all",
        summary.steps,
        summary.steps - summary.resumed_from,
        summary.train_seconds,
        start.elapsed().as_secs_f64()
    );
    if let Some(line) = &summary.last {
        println!("{}", describe(line));
        report_eval(line);
    }
    println!("model:       {}", summary.model_dir.display());
    println!("log:         {}", trainer.log_path().display());
    println!("checkpoints: {}", out.join("checkpoints").display());
    if let Some(held_out) = data.held_out()? {
        let picture = out.join("transfer.png");
        crate::pictures::transfer_grid(&*trainer.evaluated_model()?, &held_out, &picture)?;
        println!("pictures:    {}", picture.display());
    }
    Ok(out)
}

/// `body` for the embedded default, else the pose set's name.
fn run_name(args: &TrainArgs, data: &TransferSet) -> String {
    match &args.poses {
        None => npr_data::embedded::BODY_SET.into(),
        Some(_) => data.train().name().into(),
    }
}

fn report_eval(line: &npr_pipeline::LogLine) {
    let sets = [
        ("held-out", &line.eval),
        ("out-of-distribution", &line.out_of_distribution),
    ];
    for (what, eval) in sets {
        let Some(eval) = eval else { continue };
        println!(
            "PMD (×10⁻³, unit-cube frames) on {} {what} poses: reconstruction {:.4}, inverted \
             faces {:.3} %",
            eval.reconstruction.count,
            eval.reconstruction.pmd * 1e3,
            eval.reconstruction_flips.total.inverted_fraction() * 1e2
        );
        for t in &eval.targets {
            println!(
                "  → {:<12} transfer {:.4}  (no transfer {:.4}; mean vertex distance {:.4} vs \
                 {:.4} ×10⁻²; inverted faces {:.3} %; new crossing face pairs {:.1} per pose)",
                t.name,
                t.transfer.pmd * 1e3,
                t.no_transfer.pmd * 1e3,
                t.transfer.mean_distance * 1e2,
                t.no_transfer.mean_distance * 1e2,
                t.flips.total.inverted_fraction() * 1e2,
                t.crossings as f64 / t.transfer.count.max(1) as f64
            );
        }
    }
}

/// The progress of a [`Trainer`] run on stderr: an indicatif bar (steps, rate, ETA, the last
/// loss), with each evaluation's [`describe`] line printed above it.
#[derive(Debug)]
pub struct TrainBar {
    bar: ProgressBar,
    lines: bool,
}

impl TrainBar {
    /// A bar at the trainer's current step; `bar: false` hides it (evaluation lines are then
    /// printed plainly), `lines: false` prints no evaluation lines.
    pub fn new(trainer: &Trainer, bar: bool, lines: bool) -> Self {
        Self::at(trainer.step(), trainer.options().steps, bar, lines)
    }

    /// A bar at `step` of `steps` (a training announced by
    /// [`ProtocolEvent::TrainingStarted`](npr_pipeline::protocol::ProtocolEvent)).
    pub fn at(step: u64, steps: u64, bar: bool, lines: bool) -> Self {
        let bar = if bar {
            ProgressBar::new(steps)
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps ({per_sec}, eta {eta}) {msg}",
            )
            .expect("valid template"),
        );
        bar.set_position(step);
        bar.reset_eta();
        Self { bar, lines }
    }

    /// Shows `event`: the callback of [`Trainer::run`].
    pub fn update(&self, event: TrainProgress<'_>) {
        match event {
            TrainProgress::Step { step, loss, .. } => {
                self.bar.set_position(step);
                self.bar.set_message(format!("loss {loss:.3e}"));
            }
            TrainProgress::Evaluating { .. } => self.bar.set_message("evaluating"),
            TrainProgress::Logged(line) if self.lines => {
                // A hidden bar swallows println.
                if self.bar.is_hidden() {
                    eprintln!("{}", describe(line));
                } else {
                    self.bar.println(describe(line));
                }
            }
            TrainProgress::Logged(_) => {}
        }
    }

    /// Clears the bar.
    pub fn finish(self) {
        self.bar.finish_and_clear();
    }
}
