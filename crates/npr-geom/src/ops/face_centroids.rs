//! Centroid of every face (libigl `barycenter`).
//!
//! Inputs:
//! - `V  #V by 3` vertex positions
//! - `F  #F by 3` faces
//!
//! Output:
//! - `C  #F by 3` the mean of each face's three corners

use glam::DVec3;

use crate::TriMesh;

/// `C  #F by 3` face centroids.
pub fn face_centroids(mesh: &TriMesh) -> Vec<DVec3> {
    (0..mesh.face_count())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            (a + b + c) / 3.0
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_of_corners() {
        let m = TriMesh::new(
            "t",
            vec![DVec3::ZERO, DVec3::X * 3.0, DVec3::Y * 3.0],
            vec![[0, 1, 2]],
        )
        .unwrap();
        assert_eq!(face_centroids(&m), vec![DVec3::new(1.0, 1.0, 0.0)]);
    }
}
