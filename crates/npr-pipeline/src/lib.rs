//! # npr-pipeline
//!
//! The crates tied into what a user runs:
//!
//! - [`PreparedMesh`]: a template cleaned and normalized to the unit cube, with the way back to
//!   its own frame; [`TargetTemplate`]: a target prepared for one [`Variant`] (applier queries,
//!   prefactorized Poisson solver).
//! - [`PoseModel`]: trained networks with their source template; extracts pose latents from
//!   source poses and decodes them on any target; saved as a model folder.
//! - [`Trainer`]: per-identity training (Eq. 2 / Eq. 4 losses, the latter with a per-face
//!   Jacobian term by default; Adam with a cosine schedule,
//!   seeded pose order), held-out evaluation, a JSON-lines log and atomic checkpoints from
//!   which a killed run resumes with exactly the result of an uninterrupted one.
//! - [`EvalSet`]: PMD of reconstructions and transfers against references, next to the
//!   no-transfer floor.
//! - [`protocol`]: the evaluation protocols behind docs/results.md ([`protocol::body_protocol`]
//!   and [`protocol::animal_protocol`] on a [`TransferSet`](npr_data::TransferSet),
//!   [`protocol::generation_protocol`], [`protocol::image_protocol`]), each returning a typed
//!   report with its markdown table and picture rows.
//! - Refinement (npr-refine, Sec. 3.4): [`PoseModel::fit_refinement`] fits α for one target and
//!   stores it in the model folder under [`REFINED_DIR`]`/<target>/`;
//!   [`PoseModel::load_refinement`] and [`PoseModel::transfer_refined`] use it, refusing an α
//!   fitted on another mesh.
//! - Generation (npr-diffusion, Sec. 3.5): [`PoseModel::train_diffusion`] trains the cascaded
//!   diffusion model on the training poses' latents (cached) into [`DIFFUSION_DIR`];
//!   [`PoseModel::generate`] samples latents that [`PoseModel::decode`] puts on any target.
//!
//! ```
//! use candle_core::Device;
//! use npr_geom::primitives::torus;
//! use npr_nets::{NetsConfig, PoseNets};
//! use npr_pipeline::{PoseModel, TargetTemplate, Variant};
//!
//! // A source identity and a target of another shape and tessellation.
//! let source = torus(24, 12, 1.0, 0.3, 0.05, 1)?;
//! let target = torus(20, 10, 1.0, 0.4, 0.0, 2)?;
//! let nets = PoseNets::new(NetsConfig::small().with_variant(Variant::Jacobian), 0, &Device::Cpu)?;
//! let model = PoseModel::new(nets, &source)?;
//! let on_target = TargetTemplate::new(&target, model.variant())?;
//! // Untrained, h predicts the identity Jacobian on every face, so the Poisson solve gives the
//! // target template back, in the target's own frame, whatever the source pose.
//! let moved = model.transfer(&source, &on_target)?;
//! assert_eq!(moved.face_count(), target.face_count());
//! let worst = moved
//!     .positions()
//!     .iter()
//!     .zip(target.positions())
//!     .map(|(a, b)| a.distance(*b))
//!     .fold(0.0, f64::max);
//! assert!(worst < 1e-4, "{worst}");
//! // A model folder round trip keeps the transfer bit for bit.
//! let dir = tempfile::tempdir()?;
//! model.save(&dir.path().join("model"))?;
//! let loaded = PoseModel::load(&dir.path().join("model"), &Device::Cpu)?;
//! assert_eq!(loaded.transfer(&source, &on_target)?.positions(), moved.positions());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod error;
mod eval;
mod generate;
mod model;
mod prepared;
pub mod protocol;
mod refined;
mod resume;
mod target;
mod train;

pub use error::{PipelineError, Result};
pub use eval::{EvalReport, EvalSet, EvalTarget, TargetReport};
pub use generate::DIFFUSION_DIR;
pub use model::{MODEL_FORMAT, PoseModel, measured_config};
pub use npr_nets::Variant;
pub use npr_nets::{Adam, AdamConfig};
pub use prepared::PreparedMesh;
pub use refined::{REFINED_DIR, safe_file_name};
pub use resume::Resume;
pub use target::TargetTemplate;
pub use train::{
    LogLine, RunOptions, STATE_FORMAT, TrainOptions, TrainProgress, TrainSummary, Trainer, describe,
};
