//! Cotangent Laplacian (libigl `cotmatrix`).
//!
//! Inputs:
//! - `V  #V by 3` vertex positions
//! - `F  #F by 3` faces, none degenerate
//!
//! Output:
//! - `L  #V by #V` sparse, symmetric, negative semidefinite (libigl's sign):
//!   `L[i][j] = ½ (cot α_ij + cot β_ij)` for every edge, where α and β are the angles opposite the
//!   edge, and `L[i][i] = −Σ_j L[i][j]`, so rows sum to zero. With the double-area face mass
//!   `M = diag(tile(dblA, 3))`, `Gᵀ M G = −2 L`.
//!
//! The sparsity pattern is built from the vertex adjacency, so assembly is one pass over the faces
//! with a short binary search per entry and no sort of triplets.

use sprs::CsMat;

use super::VertexAdjacency;
use crate::{Result, TriMesh};

/// `L  #V by #V`: the cotangent Laplacian of `mesh` as CSR with sorted rows.
pub fn cotmatrix(mesh: &TriMesh) -> Result<CsMat<f64>> {
    super::reject_degenerate_faces(mesh)?;
    let n = mesh.vertex_count();
    let adjacency = VertexAdjacency::new(mesh.faces(), n);
    // Row i holds its neighbours and i itself, in ascending order.
    let mut indptr = Vec::with_capacity(n + 1);
    let mut indices = Vec::with_capacity(n + adjacency_len(&adjacency));
    indptr.push(0);
    for i in 0..n {
        let row = adjacency.neighbours(i);
        let split = row.partition_point(|&j| (j as usize) < i);
        indices.extend(row[..split].iter().map(|&j| j as usize));
        indices.push(i);
        indices.extend(row[split..].iter().map(|&j| j as usize));
        indptr.push(indices.len());
    }
    let mut data = vec![0.0; indices.len()];
    let slot = |i: usize, j: usize| {
        let row = &indices[indptr[i]..indptr[i + 1]];
        indptr[i]
            + row
                .binary_search(&j)
                .expect("the pattern holds every edge of every face")
    };
    for (f, tri) in mesh.faces().iter().enumerate() {
        let v = mesh.triangle(f);
        let dbl_area = super::triangle_double_area(v[0], v[1], v[2]);
        for corner in 0..3 {
            let (j, k) = ((corner + 1) % 3, (corner + 2) % 3);
            // ½ cot of the angle at `corner` = (e1 · e2) / (2 |e1 × e2|).
            let half_cot = (v[j] - v[corner]).dot(v[k] - v[corner]) / (2.0 * dbl_area);
            let (a, b) = (tri[j] as usize, tri[k] as usize);
            data[slot(a, b)] += half_cot;
            data[slot(b, a)] += half_cot;
            data[slot(a, a)] -= half_cot;
            data[slot(b, b)] -= half_cot;
        }
    }
    Ok(CsMat::new((n, n), indptr, indices, data))
}

fn adjacency_len(a: &VertexAdjacency) -> usize {
    (0..a.vertex_count()).map(|i| a.degree(i)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn right_isosceles_triangle() {
        // Angles: 90° at vertex 0, 45° at 1 and 2; cot 90° = 0, cot 45° = 1.
        let m = TriMesh::new("t", vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]).unwrap();
        let l = cotmatrix(&m).unwrap();
        let at = |i, j| *l.get(i, j).unwrap_or(&0.0);
        assert!((at(1, 2) - 0.0).abs() < 1e-15);
        assert!((at(0, 1) - 0.5).abs() < 1e-15);
        assert!((at(0, 2) - 0.5).abs() < 1e-15);
        assert!((at(0, 0) + 1.0).abs() < 1e-15);
    }
}
