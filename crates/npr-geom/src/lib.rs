//! # npr-geom
//!
//! The geometry kernel of npr, in f64: triangle meshes whose poses share one face list,
//! validation with precise errors, cleaning that returns the vertex map so every pose of a
//! template is cleaned the same way, OBJ and glTF I/O (with skinned animation evaluation),
//! unit-cube normalization, libigl-compatible differential operators, farthest point sampling
//! and k-nearest-neighbour queries.
//!
//! Shape contracts follow libigl's notation: `V  #V by 3` vertex positions, `F  #F by 3` faces,
//! `G  3#F by #V` gradient operator, and so on; each operator documents its layout.

mod error;
mod mesh;
mod topology;

pub mod clean;
pub mod io;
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
