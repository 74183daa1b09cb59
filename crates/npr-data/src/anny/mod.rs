//! The CC0 parametric human body of the anny 0.6.2 wheel (MakeHuman hm08 / MPFB2 assets).
//!
//! - [`fetch`]: download, SHA-256 check and selective unpack into `target/anny/`
//! - [`AnnyModel`]: the base mesh (19158 vertices, of which the `body` group is the first
//!   13380), vertex groups, macro morph targets, the 163-bone default rig and its weights
//! - [`AnnyModel::identity`]: base + Σ αᵢ · targetᵢ over the macro parameters
//! - [`AnnyModel::pose_sampler`]: seeded joint rotations within anatomical limits, applied by
//!   linear blend skinning to the body
//!
//! Only the CC0 `mpfb2` assets and anny's `topology/notoes*` meshes are used, never SMPL-X.

pub mod fetch;
mod model;
mod rig;

pub use model::{AnnyModel, BODY_VERTICES, MacroParams, Target, read_target};
pub use rig::{Bone, JointLimit, MAIN_JOINT_LIMITS, PoseSampler, Rig};
