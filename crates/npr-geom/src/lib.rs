//! # npr-geom
//!
//! The geometry kernel of npr, in f64: triangle meshes whose poses share one face list,
//! validation with precise errors, cleaning that returns the vertex map so every pose of a
//! template is cleaned the same way, unit-cube normalization, libigl-compatible differential
//! operators, farthest point sampling and k-nearest-neighbour queries, and (feature
//! `closest-points`) closest points on a mesh through a BVH. Mesh files are npr-io's.
//!
//! Shape contracts follow libigl's notation: `V  #V by 3` vertex positions, `F  #F by 3` faces,
//! `G  3#F by #V` gradient operator, and so on; each operator documents its layout.
//!
//! ```
//! use npr_geom::{ops::cotmatrix, primitives::torus};
//!
//! // A torus with jittered vertices: 24 × 12 vertices, 576 faces.
//! let mesh = torus(24, 12, 1.0, 0.3, 0.1, 7)?;
//! assert_eq!((mesh.vertex_count(), mesh.face_count()), (288, 576));
//! // L  #V by #V: symmetric, and constants are in its kernel (every row sums to zero).
//! let l = cotmatrix(&mesh)?;
//! assert_eq!(l.shape(), (288, 288));
//! for row in l.outer_iterator() {
//!     assert!(row.data().iter().sum::<f64>().abs() < 1e-9);
//! }
//! # Ok::<(), npr_geom::GeomError>(())
//! ```

mod error;
mod mesh;
mod topology;

pub mod clean;
pub mod normalize;
pub mod ops;
pub mod primitives;
pub mod sampling;
pub mod validate;

pub use clean::{CleanMap, CleanOptions, CleanedMesh, clean};
pub use error::{GeomError, Result};
pub use glam::DVec3;
pub use mesh::{Aabb, FaceList, TriMesh};
pub use normalize::UnitCubeTransform;
pub use validate::{ValidationOptions, ValidationReport, validate};
