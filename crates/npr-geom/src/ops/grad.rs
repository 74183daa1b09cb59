//! Per-face gradient operator (libigl `grad`).
//!
//! Inputs:
//! - `V  #V by 3` vertex positions
//! - `F  #F by 3` faces, none degenerate
//!
//! Output:
//! - `G  3#F by #V` sparse: `G · u` is the (constant) gradient of the piecewise-linear field `u`
//!   on every face. Two row layouts:
//!   - [`GradLayout::Blocked`] (libigl): row `d·#F + f` holds component `d` of face `f`'s gradient
//!     (all x rows, then all y rows, then all z rows);
//!   - [`GradLayout::Interleaved`]: row `3f + d`, so the three rows of a face are adjacent and
//!     `G · V` reshapes to `#F` blocks of 3×3 (transposed Jacobians, see [`super::FaceJacobians`]).
//!
//! The gradient of the hat function of corner `i` of face `(v0, v1, v2)` with unit normal `n` and
//! double area `2A` is `n × (v_{i+2} − v_{i+1}) / 2A`: perpendicular to the opposite edge, pointing
//! into the face, of length `1 / height`.

use std::sync::Arc;

use glam::DVec3;
use rayon::prelude::*;
use sprs::CsMat;

use crate::{FaceList, Result, TriMesh};

/// Row layout of the gradient operator; see the module documentation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum GradLayout {
    /// libigl's layout: row `d·#F + f`.
    #[default]
    Blocked,
    /// Per-face layout: row `3f + d`.
    Interleaved,
}

/// The per-face hat-function gradients of a template mesh: the compact form of `G`.
///
/// `grads  #F by 3 by 3`: `grads[f][i]` is the gradient (a 3-vector) of the hat function of
/// corner `i` of face `f`. Everything `G` does is a sum over these, so operators built on it
/// (Jacobians, Poisson right-hand sides) never need the sparse matrix.
#[derive(Clone, Debug)]
pub struct FaceGradients {
    mesh: Arc<str>,
    vertex_count: usize,
    faces: FaceList,
    grads: Vec<[DVec3; 3]>,
}

impl FaceGradients {
    /// Hat-function gradients of every face of `mesh`; fails on a degenerate face.
    pub fn new(mesh: &TriMesh) -> Result<Self> {
        super::reject_degenerate_faces(mesh)?;
        let grads = (0..mesh.face_count())
            .into_par_iter()
            .with_min_len(4096)
            .map(|f| {
                let v = mesh.triangle(f);
                let cross = (v[1] - v[0]).cross(v[2] - v[0]);
                let dbl_area = cross.length();
                let n = cross / dbl_area;
                std::array::from_fn(|i| n.cross(v[(i + 2) % 3] - v[(i + 1) % 3]) / dbl_area)
            })
            .collect();
        Ok(Self {
            mesh: mesh.name().into(),
            vertex_count: mesh.vertex_count(),
            faces: mesh.face_list().clone(),
            grads,
        })
    }

    /// `#F by 3` gradients of the three hat functions of every face.
    pub fn per_face(&self) -> &[[DVec3; 3]] {
        &self.grads
    }

    /// The template's face list.
    pub fn faces(&self) -> &FaceList {
        &self.faces
    }

    /// Label of the template mesh.
    pub fn mesh_name(&self) -> &str {
        &self.mesh
    }

    /// Number of template vertices `#V`.
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Number of faces `#F`.
    pub fn face_count(&self) -> usize {
        self.grads.len()
    }

    /// `G  3#F by #V` as a CSR matrix in the given layout (three entries per row, columns sorted).
    pub fn matrix(&self, layout: GradLayout) -> CsMat<f64> {
        let nf = self.grads.len();
        let mut indptr = Vec::with_capacity(3 * nf + 1);
        let mut indices = Vec::with_capacity(9 * nf);
        let mut data = Vec::with_capacity(9 * nf);
        indptr.push(0);
        let mut push_row = |f: usize, d: usize| {
            let mut entries: [(u32, f64); 3] =
                std::array::from_fn(|i| (self.faces[f][i], self.grads[f][i][d]));
            entries.sort_unstable_by_key(|e| e.0);
            for (col, val) in entries {
                indices.push(col as usize);
                data.push(val);
            }
            indptr.push(indices.len());
        };
        match layout {
            GradLayout::Blocked => (0..3).for_each(|d| (0..nf).for_each(|f| push_row(f, d))),
            GradLayout::Interleaved => (0..nf).for_each(|f| (0..3).for_each(|d| push_row(f, d))),
        }
        CsMat::new((3 * nf, self.vertex_count), indptr, indices, data)
    }
}

/// `G  3#F by #V`, the gradient operator of `mesh` in the given layout.
pub fn grad(mesh: &TriMesh, layout: GradLayout) -> Result<CsMat<f64>> {
    Ok(FaceGradients::new(mesh)?.matrix(layout))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> TriMesh {
        TriMesh::new(
            "tet",
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z],
            vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]],
        )
        .unwrap()
    }

    #[test]
    fn gradient_of_linear_field_on_axis_face() {
        let m = tetrahedron();
        let g = grad(&m, GradLayout::Interleaved).unwrap();
        // u = x: on face 1 (in the xz plane) the gradient is (1, 0, 0).
        let u: Vec<f64> = m.positions().iter().map(|p| p.x).collect();
        let gu: Vec<f64> = g
            .outer_iterator()
            .map(|row| row.iter().map(|(c, &w)| w * u[c]).sum())
            .collect();
        assert!((gu[3] - 1.0).abs() < 1e-15 && gu[4].abs() < 1e-15 && gu[5].abs() < 1e-15);
    }

    #[test]
    fn layouts_are_row_permutations() {
        let m = tetrahedron();
        let b = grad(&m, GradLayout::Blocked).unwrap();
        let i = grad(&m, GradLayout::Interleaved).unwrap();
        let nf = m.face_count();
        for f in 0..nf {
            for d in 0..3 {
                let rb = b.outer_view(d * nf + f).unwrap();
                let ri = i.outer_view(3 * f + d).unwrap();
                assert_eq!(rb.indices(), ri.indices());
                assert_eq!(rb.data(), ri.data());
            }
        }
    }
}
