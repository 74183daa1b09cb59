//! Differential and combinatorial operators, one per file, each matching libigl's definition
//! and layout where libigl has the operator.

mod adjacency;
mod cotmatrix;
mod double_area;
mod edges;
mod face_centroids;
mod face_normals;
mod grad;
mod jacobians;
mod massmatrix;

pub use adjacency::VertexAdjacency;
pub use cotmatrix::cotmatrix;
pub use double_area::{
    DEGENERATE_RATIO, double_area, is_degenerate_triangle, triangle_double_area,
};
pub use edges::unique_edges;
pub use face_centroids::face_centroids;
pub use face_normals::face_normals;
pub use grad::{FaceGradients, GradLayout, grad};
pub use jacobians::{FaceJacobians, Jacobian};
pub use massmatrix::{MassKind, massmatrix};

use crate::{GeomError, TriMesh};

/// The first face of `mesh` that is degenerate (see [`is_degenerate_triangle`]), as an error.
///
/// Operators that divide by face areas call this first: a degenerate face would otherwise turn
/// into infinities deep inside a sparse matrix.
pub(crate) fn reject_degenerate_faces(mesh: &TriMesh) -> crate::Result<()> {
    for f in 0..mesh.face_count() {
        let [a, b, c] = mesh.triangle(f);
        if is_degenerate_triangle(a, b, c) {
            return Err(GeomError::ZeroAreaFace {
                mesh: mesh.name().to_string(),
                face: f,
                vertices: mesh.faces()[f],
                double_area: triangle_double_area(a, b, c),
            });
        }
    }
    Ok(())
}
