//! Normals for shading, tolerant of degenerate faces (the renderer must show broken meshes, so
//! it cannot reject them the way `npr_geom::ops::face_normals` does).

use glam::DVec3;
use npr_geom::TriMesh;
use rayon::prelude::*;

/// `N  #F by 3` unit face normals by the counter-clockwise winding; zero for a degenerate face.
pub(crate) fn face_normals(mesh: &TriMesh) -> Vec<DVec3> {
    (0..mesh.face_count())
        .into_par_iter()
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            (b - a).cross(c - a).normalize_or_zero()
        })
        .collect()
}

/// `N  #V by 3` unit vertex normals, the area-weighted sum of the incident faces' normals
/// (libigl's `PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA`); zero for an isolated vertex.
///
/// Accumulated sequentially in face order, so the result does not depend on the thread count.
pub(crate) fn vertex_normals(mesh: &TriMesh) -> Vec<DVec3> {
    let mut sums = vec![DVec3::ZERO; mesh.vertex_count()];
    for (f, face) in mesh.faces().iter().enumerate() {
        let [a, b, c] = mesh.triangle(f);
        // The cross product's length is twice the area: the weighting comes for free.
        let n = (b - a).cross(c - a);
        for &v in face {
            sums[v as usize] += n;
        }
    }
    sums.into_iter().map(DVec3::normalize_or_zero).collect()
}
