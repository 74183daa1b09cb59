//! Lumped vertex mass matrix (libigl `massmatrix`).
//!
//! Inputs:
//! - `V  #V by 3` vertex positions
//! - `F  #F by 3` faces, none degenerate
//! - the kind of lumping
//!
//! Output:
//! - `M  #V` the diagonal of the mass matrix (areas, not double areas)
//!
//! [`MassKind::Barycentric`] gives each corner a third of its face's area. [`MassKind::Voronoi`]
//! is libigl's mixed Voronoi area (Meyer et al. 2003): the circumcentric split of each face, except
//! that an obtuse face gives half its area to the obtuse corner and a quarter to each other corner.

use glam::DVec3;

use crate::{Result, TriMesh};

/// How face areas are lumped onto vertices.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum MassKind {
    /// A third of the area of each incident face (libigl `MASSMATRIX_TYPE_BARYCENTRIC`).
    #[default]
    Barycentric,
    /// Mixed Voronoi area (libigl `MASSMATRIX_TYPE_VORONOI`, its default).
    Voronoi,
}

/// `M  #V`: the diagonal of the lumped mass matrix; fails on a degenerate face.
pub fn massmatrix(mesh: &TriMesh, kind: MassKind) -> Result<Vec<f64>> {
    super::reject_degenerate_faces(mesh)?;
    let mut mass = vec![0.0; mesh.vertex_count()];
    for (f, tri) in mesh.faces().iter().enumerate() {
        let corner_areas = match kind {
            MassKind::Barycentric => {
                let [a, b, c] = mesh.triangle(f);
                [super::triangle_double_area(a, b, c) / 6.0; 3]
            }
            MassKind::Voronoi => voronoi_corner_areas(mesh.triangle(f)),
        };
        for (&v, area) in tri.iter().zip(corner_areas) {
            mass[v as usize] += area;
        }
    }
    Ok(mass)
}

/// Mixed Voronoi areas of the three corners of a triangle.
fn voronoi_corner_areas(v: [DVec3; 3]) -> [f64; 3] {
    // l[i]: length of the edge opposite corner i; cos[i]: cosine of the angle at corner i.
    let l: [f64; 3] = std::array::from_fn(|i| (v[(i + 1) % 3] - v[(i + 2) % 3]).length());
    let cos: [f64; 3] = std::array::from_fn(|i| {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        (l[j] * l[j] + l[k] * l[k] - l[i] * l[i]) / (2.0 * l[j] * l[k])
    });
    let dbl_area = super::triangle_double_area(v[0], v[1], v[2]);
    if let Some(obtuse) = (0..3).find(|&i| cos[i] < 0.0) {
        return std::array::from_fn(|i| if i == obtuse { 0.25 } else { 0.125 } * dbl_area);
    }
    // Barycentric coordinates of the circumcentre are proportional to l_i cos_i; partial[i] is the
    // area of the sub-triangle (circumcentre, v_j, v_k) and each corner gets half of its two
    // neighbouring sub-triangles.
    let weights: [f64; 3] = std::array::from_fn(|i| l[i] * cos[i]);
    let total: f64 = weights.iter().sum();
    let partial: [f64; 3] = std::array::from_fn(|i| weights[i] / total * dbl_area * 0.5);
    std::array::from_fn(|i| 0.5 * (partial[(i + 1) % 3] + partial[(i + 2) % 3]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masses_sum_to_total_area() {
        let m = TriMesh::new(
            "quad",
            vec![
                DVec3::ZERO,
                DVec3::X,
                DVec3::new(1.0, 1.0, 0.0),
                DVec3::new(-0.5, 0.8, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let total: f64 = super::super::double_area(&m).iter().sum::<f64>() / 2.0;
        for kind in [MassKind::Barycentric, MassKind::Voronoi] {
            let s: f64 = massmatrix(&m, kind).unwrap().iter().sum();
            assert!((s - total).abs() < 1e-14, "{kind:?}");
        }
    }

    #[test]
    fn equilateral_voronoi_equals_barycentric() {
        let v = [
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.5, 3f64.sqrt() / 2.0, 0.0),
        ];
        let a = voronoi_corner_areas(v);
        let third = super::super::triangle_double_area(v[0], v[1], v[2]) / 6.0;
        for x in a {
            assert!((x - third).abs() < 1e-15);
        }
    }
}
