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
//! - [`self_intersections`]: face pairs of one mesh that share no vertex and cross (a limb
//!   through the torso, an ear folded into the head), which no per-face count sees, and
//!   [`new_self_intersections`], those of a pose that its template at rest does not have.
//! - [`ThinPartCounter`]: the vertices of a template's thin parts (ears, flaps) whose two
//!   sheets a pose has pushed through each other, a count of how much of a thin part is inside
//!   out, where the crossing pairs only mark the intersection curves.
//! - [`set_scores`] ([`SetScores`]: COV, MMD, 1-NNA) of generated meshes against references,
//!   PMD as the distance, and [`edge_distortion`] of meshes against their template.
//! - [`fid`] and [`kid`]: the Fréchet and kernel inception distances between two sets of image
//!   features ([`Features`], e.g. Inception pool3 vectors of renders), for targets without
//!   pose-wise ground truth.
//!
//! Depends on npr-geom and its vector types (glam), and on faer for FID's matrix square root and
//! KID's kernel matrices; the image networks that make the features live in npr-vision.
//!
//! ```
//! use npr_eval::pmd;
//! use npr_geom::{DVec3, primitives::torus};
//!
//! let reference = torus(16, 8, 1.0, 0.3, 0.0, 0)?;
//! // PMD compares bounding-box-centred vertices: a translation costs nothing, a 1 %
//! // stretch along x does.
//! let moved: Vec<DVec3> = reference.positions().iter().map(|p| *p + DVec3::splat(5.0)).collect();
//! assert!(pmd(&reference.with_positions("moved", moved)?, &reference)? < 1e-20);
//! let stretched: Vec<DVec3> =
//!     reference.positions().iter().map(|p| DVec3::new(1.01 * p.x, p.y, p.z)).collect();
//! let e = pmd(&reference.with_positions("stretched", stretched)?, &reference)?;
//! assert!(e > 0.0 && e < 1e-4);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod align;
mod error;
mod features;
mod fid;
mod flips;
mod kid;
mod pmd;
mod self_intersections;
mod set_scores;
mod summary;
mod thin_parts;

pub use error::{EvalError, Result};
pub use features::Features;
pub use fid::{FeatureStats, fid, frechet_distance};
pub use flips::{FlipCounter, FlipCounts, FlipReport, flipped_faces};
pub use kid::{Kid, KidOptions, kid};
pub use pmd::{VertexErrors, bbox_centred, pmd};
pub use self_intersections::{
    SelfIntersectionCounter, SelfIntersections, new_self_intersections, self_intersections,
    triangles_intersect,
};
pub use set_scores::{SetScores, edge_distortion, set_scores};
pub use summary::{ErrorSummary, FlipSummary};
pub use thin_parts::ThinPartCounter;
