//! The evaluation protocols behind docs/results.md, as library code a test runs on a tiny set
//! (`tests/protocols.rs`):
//!
//! - [`body_protocol`]: both variants trained on one body identity, transferred to the
//!   benchmark's test identities (unseen test poses, and training poses: the paper's protocol),
//!   next to the no-transfer floor, with α on chosen identities;
//! - [`animal_protocol`]: one Sumner & Popović pair, held-out and training poses against the
//!   deformation-transfer references, with α;
//! - [`generation_protocol`]: poses sampled from a model's diffusion model, scored with COV, MMD
//!   and 1-NNA against held-out poses beside a Gaussian floor and the training-pose ceiling;
//! - [`image_protocol`]: FID, KID and the identity classifier's accuracy on renders of
//!   transfers between animal identities.
//!
//! Those that train reuse or resume finished trainings, fits and classifiers in their output
//! folder; each returns a typed report that renders its markdown table and its picture rows. The
//! protocols print nothing: they tell a [`ProtocolEvent`] callback what they do, and the drivers
//! (`cargo xtask eval-body`, `eval-animals`, `eval-generate`, `eval-images`) turn the events into
//! lines and bars.

mod animals;
mod body;
mod generation;
mod images;
mod refine;

use npr_geom::TriMesh;
use npr_nets::{DeviceChoice, JacobianForm, NetsConfig, SamplingFrame};

pub use animals::{
    AnimalOutcome, AnimalPair, AnimalProtocol, AnimalReport, animal_protocol, animal_table,
};
pub use body::{
    BodyBenchmark, BodyProtocol, BodyReport, BodyResults, IdentityRow, WATCHED_POSES,
    WATCHED_TARGETS, body_protocol,
};
pub use generation::{
    GenerationProtocol, GenerationReport, GenerationRow, Memorization, generation_protocol,
};
pub use images::{
    Cell, GeneratedPoses, IdentityBounds, ImageFeatures, ImageProtocol, ImageReport, Timings,
    held_out, image_protocol, pose_wise, spaced,
};
pub use refine::{RefineSettings, fit_or_reuse};

use std::path::Path;

use npr_data::TransferSet;

use crate::{
    PoseModel, Result, RunOptions, TrainOptions, TrainProgress, TrainSummary, Trainer, Variant,
};

/// A row of captioned, coloured meshes for a picture grid (mesh, caption, sRGB colour).
pub type PictureRow = Vec<(TriMesh, String, [u8; 3])>;

/// Colours of the picture rows: source poses grey-blue, references green, transfers orange,
/// refined transfers pink, the vertex variant red.
pub mod colors {
    /// A source pose.
    pub const SOURCE: [u8; 3] = [150, 170, 200];
    /// A reference pose.
    pub const REFERENCE: [u8; 3] = [140, 190, 140];
    /// A transfer (or reconstruction).
    pub const RESULT: [u8; 3] = [235, 160, 90];
    /// A transfer through α.
    pub const REFINED: [u8; 3] = [235, 130, 170];
    /// A transfer of the vertex variant.
    pub const VERTEX: [u8; 3] = [220, 120, 120];
}

/// What a protocol is doing, for the driver's lines and bars.
#[derive(Clone, Copy, Debug)]
pub enum ProtocolEvent<'a> {
    /// A line for the reader: a stage begins or a result is in.
    Note(&'a str),
    /// A training starts at `step` of `steps` (0 when fresh; a resumed or finished one later).
    TrainingStarted {
        /// Steps already done.
        step: u64,
        /// Steps configured.
        steps: u64,
    },
    /// The running training's progress.
    Training(TrainProgress<'a>),
    /// Work of `total` units starts (poses evaluated, α steps).
    CountStarted {
        /// Units to do.
        total: u64,
    },
    /// `done` units of the running count are done.
    Counted {
        /// Units done.
        done: u64,
    },
    /// The running training or count ended.
    Finished,
}

/// How the protocols train: the settings both share (the step counts are each protocol's).
#[derive(Clone, Debug, PartialEq)]
pub struct Training {
    /// Seed of every training.
    pub seed: u64,
    /// Where g samples its keypoints (`None`: the configuration's).
    pub sampling: Option<SamplingFrame>,
    /// How h's outputs become Jacobians (`None`: the configuration's).
    pub jacobian: Option<JacobianForm>,
    /// Gaussian jitter of the keypoint anchors during training, in applier length scales.
    pub anchor_jitter: f64,
    /// Weight of the per-face Jacobian term of the Jacobian variant's training (`None`:
    /// [`TrainOptions::small`]'s; the vertex variant always trains without it).
    pub jacobian_loss: Option<f64>,
    /// Decay of the moving average of the weights that evaluations and the saved models use
    /// (`None`: [`TrainOptions::small`]'s).
    pub average_decay: Option<f64>,
    /// The networks (`None`: [`TrainOptions::small`]'s); the variant is set per training.
    pub nets: Option<NetsConfig>,
    /// Retrain and refit from scratch instead of resuming or reusing what the output folder
    /// holds.
    pub fresh: bool,
    /// Where the networks train and run.
    pub device: DeviceChoice,
}

impl Default for Training {
    fn default() -> Self {
        Self {
            seed: 0,
            sampling: None,
            jacobian: None,
            anchor_jitter: 0.0,
            jacobian_loss: None,
            average_decay: None,
            nets: None,
            fresh: false,
            device: DeviceChoice::Cpu,
        }
    }
}

impl Training {
    /// The options of a `steps`-step training of `variant`.
    pub fn options(&self, variant: Variant, steps: u64) -> TrainOptions {
        let small = TrainOptions::small(variant);
        TrainOptions {
            config: self
                .nets
                .map_or(small.config, |n| n.with_variant(variant))
                .with_choices(self.sampling, self.jacobian),
            steps,
            seed: self.seed,
            anchor_jitter: self.anchor_jitter,
            jacobian_loss: match variant {
                Variant::Jacobian => self.jacobian_loss.unwrap_or(small.jacobian_loss),
                Variant::Vertex => 0.0,
            },
            average_decay: self.average_decay.unwrap_or(small.average_decay),
            ..small
        }
    }
}

/// Trains (resumes, or reuses when finished) a model on `data` into `dir`, telling `on_event`;
/// returns the run's summary and the model loaded from the folder it wrote.
fn train(
    data: &TransferSet,
    options: TrainOptions,
    dir: &Path,
    training: &Training,
    run: RunOptions,
    on_event: &mut dyn FnMut(ProtocolEvent<'_>),
) -> Result<(TrainSummary, PoseModel)> {
    let steps = options.steps;
    let device = training.device.open()?;
    let mut trainer = Trainer::new(data, options, dir, training.fresh, &device)?;
    on_event(ProtocolEvent::TrainingStarted {
        step: trainer.step(),
        steps,
    });
    let summary = trainer.run(&run, |event| on_event(ProtocolEvent::Training(event)))?;
    on_event(ProtocolEvent::Finished);
    let model = PoseModel::load(&summary.model_dir, &device)?;
    Ok((summary, model))
}
