//! # npr-data
//!
//! The data sets of npr. Everything is a [`PoseSet`]: one template [`TriMesh`](npr_geom::TriMesh)
//! and N posed variations in the template's vertex order, sharing its
//! [`FaceList`](npr_geom::FaceList).
//!
//! - [`TransferSet`]: a source identity's training poses and the poses transfers are measured
//!   on ([`EvalPoses`]: the same poses on target identities as references), the shape of every
//!   data set that trains and evaluates a model
//! - [`PoseSet`] constructors: a folder of OBJs, a glTF animation, generated meshes;
//!   [`open_poses`] and [`open_template`]: the one door for the inputs a user names
//! - [`cache`]: a checksummed little-endian binary cache, written atomically
//! - [`sumner`]: the Sumner & Popović deformation-transfer sets with their pose-wise references
//!   (cat→lion, horse→elephant)
//! - [`lbs`]: rigged meshes with exact linear-blend-skinning ground truth (wolf, cow,
//!   cheburashka)
//! - [`characters`]: the Khronos glTF characters sampled into pose sets
//! - [`animals`]: every identity of the shared data with ground-truth variations, the set of the
//!   image metrics
//! - [`anny`]: the CC0 MakeHuman body (identities, poses, low-resolution topologies, the body
//!   benchmark); [`embedded::default_body`]: its small committed subset under `assets/body/`
//!
//! Shared data is read from [`DataPaths`] and never copied into the repository; archives are
//! unpacked by [`archive`] into a git-ignored cache.
//!
//! ```
//! use npr_data::PoseSet;
//! use npr_geom::{DVec3, primitives::torus};
//!
//! let template = torus(16, 8, 1.0, 0.3, 0.0, 0)?;
//! let lifted: Vec<DVec3> = template.positions().iter().map(|p| *p + DVec3::Z * p.x).collect();
//! let pose = template.with_positions("lifted", lifted)?;
//! let set = PoseSet::new("torus", template, vec![pose])?;
//!
//! // The cache round trip is exact: positions are stored as f64 bit patterns.
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("torus.poseset.gz");
//! set.write_cache_gz(&path)?;
//! let back = PoseSet::read_cache_gz(&path)?;
//! assert_eq!(back.len(), 1);
//! assert_eq!(back.poses()[0].positions(), set.poses()[0].positions());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod cache_gz;
mod error;
mod naming;
mod open;
mod pose_set;
mod transfer_set;

pub mod animals;
pub mod anny;
pub mod archive;
pub mod cache;
pub mod characters;
pub mod embedded;
pub mod lbs;
pub mod paths;
pub mod sumner;

pub use error::{DataError, Result};
pub use naming::{first_number, natural_cmp};
pub use open::{
    InputKind, PoseFileOptions, input_stem, open_poses, open_template, pose_cache_gzip,
};
pub use paths::DataPaths;
pub use pose_set::{PoseSet, list_obj_files};
pub use transfer_set::{EvalPoses, TransferSet};
