//! Point sampling and spatial queries.

mod fps;
mod knn;

pub use fps::{FpsSample, farthest_point_sampling};
pub use knn::{KnnIndex, Neighbours};
