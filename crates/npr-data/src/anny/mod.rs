//! The CC0 parametric human body of the anny 0.6.2 wheel (MakeHuman hm08 / MPFB2 assets).
//!
//! - [`fetch`]: download, SHA-256 check and selective unpack into `target/anny/`
//! - [`AnnyModel`]: the base mesh (19158 vertices, of which the `body` group is the first
//!   13380), vertex groups, macro morph targets, the 163-bone default rig and its weights
//! - [`MacroParams`]: MakeHuman's macro blending (gender, age, muscle, weight, height,
//!   proportions, race); [`IdentitySampler`] draws seeded test identities
//! - [`PoseSampler`]: seeded joint rotations in each bone's frame ([`Joints`]), applied by
//!   linear blend skinning: the training distribution within [`MAIN_JOINT_LIMITS`] and an
//!   out-of-distribution one within [`WIDE_JOINT_LIMITS`] ([`SamplerKind`])
//! - [`pose_stats`]: plausibility checks of sampled poses (edge distortion, limbs in the torso)
//! - [`Retopology`]: the low-resolution `topology/notoes*` bodies with every morph target and
//!   skinning weight mapped by closest-point barycentric coordinates
//! - [`benchmark`]: the seeded body benchmark (training poses, test identities, ground truth)
//!
//! Only the CC0 `mpfb2` assets and anny's `topology/notoes*` meshes are used, never SMPL-X.

pub mod benchmark;
pub mod fetch;
mod identity_sampler;
mod limits;
mod macros;
mod manifest;
mod model;
mod pose_sampler;
pub mod pose_stats;
mod retopology;
mod rig;

pub use identity_sampler::{AGE_MIN, CLOSE_SIGMA, IdentitySampler, WIDE_SIGMA};
pub use limits::{JointLimit, MAIN_JOINT_LIMITS, WIDE_JOINT_LIMITS};
pub use macros::{MacroParams, RACES};
pub use model::{AnnyModel, BODY_VERTICES, Target, read_target};
pub use pose_sampler::{AngleDraw, MAX_INSIDE_TORSO, PoseSampler, SamplerKind};
pub use retopology::{
    Alignment, REDUCED_TOPOLOGY, Retopology, TOPOLOGY_SCALE, mean_distance, read_topology_file,
};
pub use rig::{Bone, Joints, Placement, Rig};
