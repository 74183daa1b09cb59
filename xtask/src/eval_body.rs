//! `cargo xtask eval-body`: both variants trained on the default body identity and evaluated on
//! the 40 test identities of the body benchmark, next to the no-transfer floor.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use npr_cli::pictures::write_rows;
use npr_cli::protocol::ProtocolBars;
use npr_nets::{JacobianForm, NetsConfig, SamplingFrame};
use npr_pipeline::Variant;
use npr_pipeline::protocol::{BodyBenchmark, BodyProtocol, Training, body_protocol};
use npr_render::View;

use crate::workspace_root;

/// Options of `cargo xtask eval-body`.
#[derive(Args, Debug)]
pub struct EvalBodyArgs {
    /// The benchmark folder (`cargo xtask make-body-benchmark --reduced` writes
    /// target/body-benchmark-reduced, the default).
    #[arg(long)]
    benchmark: Option<PathBuf>,
    /// Training steps of each variant (batch 1; sizes from --config).
    #[arg(long, default_value_t = 1500)]
    steps: u64,
    /// Test poses evaluated per identity (the first N of the 300; 0: all), and as many training
    /// poses (the paper's protocol rows, when the benchmark has the identities in them).
    #[arg(long, default_value_t = 30)]
    test_poses: usize,
    /// Identities (indices into the benchmark's 40) that get an α fitted and a refined row,
    /// comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    refine_identities: Vec<usize>,
    /// Train and evaluate the Jacobian variant only (no vertex rows).
    #[arg(long)]
    jacobian_only: bool,
    #[command(flatten)]
    run: EvalRunArgs,
}

/// Options shared by the evaluation drivers.
#[derive(Args, Debug)]
pub struct EvalRunArgs {
    /// Seed of the trainings.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (default target/eval-body or target/eval-animals).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Retrain from scratch instead of resuming / reusing finished trainings.
    #[arg(long)]
    pub fresh: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
    /// Where g samples its keypoints and h looks them up (`posed` or `rest`; default: the
    /// small configuration's).
    #[arg(long)]
    pub sampling: Option<SamplingFrame>,
    /// How h's outputs become Jacobians: `free` or `polar` (default: the configuration's).
    #[arg(long)]
    pub jacobian: Option<JacobianForm>,
    /// Gaussian jitter of the keypoint anchors during training, in applier length scales.
    #[arg(long, default_value_t = 0.0)]
    pub anchor_jitter: f64,
    /// Weight of the per-face Jacobian term added to the Jacobian variant's vertex loss (0: the
    /// paper's vertex loss alone; default: `TrainOptions::JACOBIAN_LOSS`, 1). The vertex variant
    /// always trains without it.
    #[arg(long)]
    pub jacobian_loss: Option<f64>,
    /// Decay of the moving average of the weights that evaluations and the saved models use (0:
    /// the last step's weights; default: `TrainOptions::AVERAGE_DECAY`, 0.999).
    #[arg(long)]
    pub average_decay: Option<f64>,
    /// Network sizes, as `train-identity --config` names them (`small`, `small-posed`,
    /// `small-authors`, `paper` or a NetsConfig JSON file such as the ablations in
    /// assets/configs); each variant's training takes them with its own variant. Default: the
    /// small configuration.
    #[arg(long)]
    pub config: Option<NetsConfig>,
    #[command(flatten)]
    pub refine: crate::refine::RefineArgs,
    #[command(flatten)]
    pub device: npr_cli::device::DeviceArg,
}

impl EvalRunArgs {
    /// The protocols' training settings.
    pub fn training(&self) -> Training {
        Training {
            seed: self.seed,
            sampling: self.sampling,
            jacobian: self.jacobian,
            anchor_jitter: self.anchor_jitter,
            jacobian_loss: self.jacobian_loss,
            average_decay: self.average_decay,
            nets: self.config,
            fresh: self.fresh,
            device: self.device.device,
        }
    }
}

pub fn eval_body(args: &EvalBodyArgs) -> Result<()> {
    let root = workspace_root();
    let dir = args
        .benchmark
        .clone()
        .unwrap_or_else(|| root.join("target/body-benchmark-reduced"));
    let out = args
        .run
        .out
        .clone()
        .unwrap_or_else(|| root.join("target/eval-body"));
    let t = Instant::now();
    let seen = if args.test_poses == 0 {
        usize::MAX
    } else {
        args.test_poses
    };
    let bench = BodyBenchmark::open(&dir, seen)?;
    // Counted from the marks: the protocol copies the held-out poses out itself.
    let identities = bench
        .set
        .eval()
        .context("the benchmark has no test poses")?
        .targets()
        .len();
    let test_poses = bench.set.held_out_marks().iter().filter(|&&h| h).count();
    println!(
        "body benchmark {}: {} train poses, {} identities × {} of {} test poses, {} vertices \
         (loaded in {:.1} s)",
        dir.display(),
        bench.set.train().len(),
        identities,
        if args.test_poses == 0 {
            test_poses
        } else {
            args.test_poses.min(test_poses)
        },
        test_poses,
        bench.set.train().vertex_count(),
        t.elapsed().as_secs_f64()
    );
    let protocol = BodyProtocol {
        steps: args.steps,
        test_poses: args.test_poses,
        variants: if args.jacobian_only {
            vec![Variant::Jacobian]
        } else {
            Variant::ALL.to_vec()
        },
        training: args.run.training(),
        refine: args.run.refine.settings(),
        refine_identities: (!args.refine_identities.is_empty())
            .then(|| args.refine_identities.clone()),
    };
    let mut bars = ProtocolBars::new(args.run.quiet);
    let report = body_protocol(&bench, &protocol, &out, |event| bars.update(event))?;
    std::fs::create_dir_all(&out)?;
    let json = out.join("results.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report.results)?)?;
    let md = out.join("report.md");
    let table = report.results.table();
    std::fs::write(&md, &table)?;
    let grid = out.join("grid.png");
    write_rows(&report.picture_rows()?, View::Front, &grid)?;
    if let Some(rows) = report.seen_picture_rows() {
        let seen_grid = out.join("grid-training-poses.png");
        write_rows(&rows?, View::Front, &seen_grid)?;
        println!("training-pose grid: {}", seen_grid.display());
    }
    println!("{table}");
    println!(
        "results: {}\nreport:  {}\ngrid:    {}",
        json.display(),
        md.display(),
        grid.display()
    );
    Ok(())
}
