//! Point sampling and spatial queries.

#[cfg(feature = "closest-points")]
mod closest_point;
mod fps;
mod knn;
#[cfg(feature = "closest-points")]
mod opposite_points;

#[cfg(feature = "closest-points")]
pub use closest_point::{ClosestPoint, ClosestPointIndex, closest_on_triangle};
pub use fps::{FpsSample, farthest_point_sampling};
pub use knn::{KnnIndex, Neighbours};
#[cfg(feature = "closest-points")]
pub use opposite_points::{FACING, OppositePoint, THIN_PART, opposite_points};
