//! Unit normal of every face (libigl `per_face_normals`).
//!
//! Inputs:
//! - `V  #V by 3` vertex positions
//! - `F  #F by 3` faces, counter-clockwise seen from the side the normal points to
//!
//! Output:
//! - `N  #F by 3` unit normals, `normalize((v1 − v0) × (v2 − v0))`

use glam::DVec3;

use crate::{Result, TriMesh};

/// `N  #F by 3` unit face normals; fails on a degenerate face, whose normal is undefined.
pub fn face_normals(mesh: &TriMesh) -> Result<Vec<DVec3>> {
    super::reject_degenerate_faces(mesh)?;
    Ok((0..mesh.face_count())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            (b - a).cross(c - a).normalize()
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ccw_in_xy_plane_points_up() {
        let m = TriMesh::new("t", vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]).unwrap();
        assert_eq!(face_normals(&m).unwrap(), vec![DVec3::Z]);
        let flat = TriMesh::new(
            "flat",
            vec![DVec3::ZERO, DVec3::X, DVec3::X * 2.0],
            vec![[0, 1, 2]],
        )
        .unwrap();
        assert!(face_normals(&flat).is_err());
    }
}
