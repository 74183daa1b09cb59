//! Face Jacobians of poses relative to a template (`J = G · V`, per face).
//!
//! Inputs:
//! - the template's hat-function gradients ([`FaceGradients`], the compact `G  3#F by #V`)
//! - `V  #V by 3` positions of one or more poses sharing the template's face list
//!
//! Output:
//! - `J  #F by 3 by 3` per pose, row-major: `J[f][r][c] = ∂x_r / ∂c`, so row `r` is the gradient
//!   of coordinate `r` of the pose over face `f` of the template. In terms of the interleaved `G`,
//!   `J[f] = (G · V)[3f..3f+3, :]ᵀ`. For the template itself `J[f] = I − n nᵀ`, the projector
//!   onto the face plane.

use rayon::prelude::*;

use super::FaceGradients;
use crate::{GeomError, Result, TriMesh};

/// One face's Jacobian, row-major: `J[r][c] = ∂x_r / ∂c`.
pub type Jacobian = [[f64; 3]; 3];

/// `J  #F by 3 by 3`: the Jacobians of one pose on every face of its template.
#[derive(Clone, Debug, PartialEq)]
pub struct FaceJacobians {
    per_face: Vec<Jacobian>,
}

impl FaceJacobians {
    /// Jacobians of `pose` (which must share the template's face list) on every template face.
    pub fn of_pose(grads: &FaceGradients, pose: &TriMesh) -> Result<Self> {
        if pose.vertex_count() != grads.vertex_count()
            || (!std::sync::Arc::ptr_eq(pose.face_list(), grads.faces())
                && pose.faces() != &grads.faces()[..])
        {
            return Err(GeomError::ConnectivityMismatch {
                template: grads.mesh_name().to_string(),
                pose: pose.name().to_string(),
                detail: format!(
                    "{} vertices and {} faces (template: {} and {}), or a different face list",
                    pose.vertex_count(),
                    pose.face_count(),
                    grads.vertex_count(),
                    grads.face_count()
                ),
            });
        }
        let v = pose.positions();
        let per_face = grads
            .faces()
            .par_iter()
            .zip(grads.per_face().par_iter())
            .with_min_len(4096)
            .map(|(tri, g)| {
                let mut j = [[0.0; 3]; 3];
                for (corner, &vi) in tri.iter().enumerate() {
                    let x = v[vi as usize];
                    for (r, row) in j.iter_mut().enumerate() {
                        for (c, entry) in row.iter_mut().enumerate() {
                            *entry += x[r] * g[corner][c];
                        }
                    }
                }
                j
            })
            .collect();
        Ok(Self { per_face })
    }

    /// Jacobians of a batch of poses, in parallel over poses.
    pub fn of_poses(grads: &FaceGradients, poses: &[TriMesh]) -> Result<Vec<Self>> {
        poses.par_iter().map(|p| Self::of_pose(grads, p)).collect()
    }

    /// Wraps Jacobians computed elsewhere (for example predicted by a network).
    pub fn from_per_face(per_face: Vec<Jacobian>) -> Self {
        Self { per_face }
    }

    /// `#F` Jacobians.
    pub fn per_face(&self) -> &[Jacobian] {
        &self.per_face
    }

    /// Number of faces.
    pub fn face_count(&self) -> usize {
        self.per_face.len()
    }

    /// The Jacobians as `#F · 9` values, face-major, each row-major (no copy).
    pub fn as_flat(&self) -> &[f64] {
        self.per_face.as_flattened().as_flattened()
    }

    /// The Jacobians flattened to `#F · 9` values, face-major, each row-major, as f32 for networks.
    pub fn to_f32_flat(&self) -> Vec<f32> {
        self.per_face
            .iter()
            .flat_map(|j| j.iter().flatten().map(|&x| x as f32))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::{GradLayout, face_normals};
    use glam::{DMat3, DVec3};

    fn tetrahedron() -> TriMesh {
        TriMesh::new(
            "tet",
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::new(0.3, 0.2, 1.0)],
            vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]],
        )
        .unwrap()
    }

    #[test]
    fn template_jacobian_is_tangent_projector() {
        let m = tetrahedron();
        let g = FaceGradients::new(&m).unwrap();
        let j = FaceJacobians::of_pose(&g, &m).unwrap();
        for (jf, n) in j.per_face().iter().zip(face_normals(&m).unwrap()) {
            for r in 0..3 {
                for c in 0..3 {
                    let expect = f64::from(u8::from(r == c)) - n[r] * n[c];
                    assert!((jf[r][c] - expect).abs() < 1e-14);
                }
            }
        }
    }

    #[test]
    fn linear_map_is_recovered_in_plane() {
        let m = tetrahedron();
        let a = DMat3::from_cols_array(&[1.0, 0.2, -0.3, 0.5, 1.5, 0.1, 0.0, -0.4, 0.8]);
        let pose = m
            .with_positions("p", m.positions().iter().map(|&p| a * p).collect())
            .unwrap();
        let g = FaceGradients::new(&m).unwrap();
        let j = FaceJacobians::of_pose(&g, &pose).unwrap();
        let normals = face_normals(&m).unwrap();
        for (jf, n) in j.per_face().iter().zip(normals) {
            // J = A · (I − n nᵀ): the normal direction is not seen by a surface gradient.
            let p = DMat3::IDENTITY - DMat3::from_cols(n * n.x, n * n.y, n * n.z);
            let expect = a * p;
            for (r, row) in jf.iter().enumerate() {
                for (c, &v) in row.iter().enumerate() {
                    assert!((v - expect.col(c)[r]).abs() < 1e-13);
                }
            }
        }
    }

    #[test]
    fn equals_transposed_blocks_of_g_times_v() {
        let m = tetrahedron();
        let g = FaceGradients::new(&m).unwrap();
        let gm = g.matrix(GradLayout::Interleaved);
        let j = FaceJacobians::of_pose(&g, &m).unwrap();
        for (row, vec) in gm.outer_iterator().enumerate() {
            let (f, c) = (row / 3, row % 3);
            for r in 0..3 {
                let gv: f64 = vec.iter().map(|(col, &w)| w * m.positions()[col][r]).sum();
                assert!((gv - j.per_face()[f][r][c]).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn rejects_other_connectivity() {
        let m = tetrahedron();
        let g = FaceGradients::new(&m).unwrap();
        let other = TriMesh::new(
            "o",
            m.positions().to_vec(),
            vec![[0, 1, 2], [0, 1, 3], [1, 2, 3], [2, 0, 3]],
        )
        .unwrap();
        assert!(matches!(
            FaceJacobians::of_pose(&g, &other),
            Err(GeomError::ConnectivityMismatch { .. })
        ));
    }
}
