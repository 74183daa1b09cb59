//! # npr-eval
//!
//! How close a transferred or generated pose is to its reference.
//!
//! - [`pmd`]: the pose mismatch distance as the peer code computes it — both meshes centred on
//!   their own bounding-box centres, then the mean over all vertices and all three coordinates of
//!   the squared difference (a mean squared per-coordinate error, one third of the mean squared
//!   vertex distance). Unit: squared length units of the meshes compared; the paper reports it
//!   ×10⁻³ on unit-cube meshes, so compare in the target's unit-cube frame.
//! - [`VertexErrors`]: PMD plus the mean and maximum vertex distance after the same centring,
//!   and [`ErrorSummary`] to aggregate them over many meshes.
//! - [`flipped_faces`] / [`FlipCounter`]: per-face orientation quality of a pose against its
//!   template — faces inverted relative to their neighbourhood's best rotation (fold-overs; the
//!   primary count) and faces whose normal points against the template's after the best global
//!   rigid alignment — with [`FlipSummary`] to aggregate them.
//!
//! - [`fid`] and [`kid`]: the Fréchet and kernel inception distances between two sets of image
//!   features ([`Features`], e.g. Inception pool3 vectors of renders), for targets without
//!   pose-wise ground truth.
//!
//! Depends on npr-geom and its vector types (glam), and on faer for FID's matrix square root and
//! KID's kernel matrices; the image networks that make the features live in npr-vision.

mod align;
mod error;
mod features;
mod fid;
mod flips;
mod kid;
mod pmd;
mod summary;

pub use error::{EvalError, Result};
pub use features::Features;
pub use fid::{FeatureStats, fid, frechet_distance};
pub use flips::{FlipCounter, FlipCounts, FlipReport, flipped_faces};
pub use kid::{Kid, KidOptions, kid};
pub use pmd::{VertexErrors, bbox_centred, pmd};
pub use summary::{ErrorSummary, FlipSummary};
